"""benchmarks/run_all.py: discovery, one subprocess per benchmark, failures reported."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _load_run_all():
    spec = importlib.util.spec_from_file_location("run_all_under_test",
                                                  ROOT / "benchmarks" / "run_all.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


GOOD = '''
def run():
    return {"name": "good", "notes": "a note",
            "results": [{"case": "add", "value": 1.5e-6, "unit": "s", "peer": "numpy",
                         "ratio": 0.5, "target": "<= 1.0x"}]}
'''
BAD = '''
def run():
    raise RuntimeError("boom in the benchmark")
'''


def test_run_all_reports_failures_and_writes_atomically(tmp_path):
    run_all = _load_run_all()
    (tmp_path / "bench_good.py").write_text(GOOD)
    (tmp_path / "bench_bad.py").write_text(BAD)
    (tmp_path / "not_a_bench.py").write_text("raise SystemExit(3)\n")
    out = tmp_path / "docs" / "benchmarks.md"
    assert run_all.main(["--dir", str(tmp_path), "--out", str(out), "--timeout", "60"]) == 0
    text = out.read_text()
    assert "## bad" in text and "**failed**" in text and "boom in the benchmark" in text
    assert "## good" in text
    assert "| add | 1.500e-06 | s | numpy | 0.5 | <= 1.0x |" in text
    assert "not_a_bench" not in text
    assert "logical cores" in text and "numpy" in text
    # no temporary files left behind
    assert sorted(p.name for p in out.parent.iterdir()) == ["benchmarks.md"]
