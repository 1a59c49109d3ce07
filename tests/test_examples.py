"""Every example script runs (subprocess, MPLBACKEND=Agg) and writes its figure."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCRIPTS = sorted(p for p in EXAMPLES.glob("*.py") if not p.name.startswith("_"))


def test_the_examples_exist() -> None:
    names = {p.stem for p in SCRIPTS}
    assert {"flap_cycle_simulation", "mass_properties", "ensemble_averaging",
            "attitude_estimation", "equation_error", "output_error", "trim_and_floquet",
            "lqr"} <= names


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_example_runs(script: Path, tmp_path: Path) -> None:
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run([sys.executable, str(script), str(tmp_path)], capture_output=True,
                          text=True, env=env, timeout=240, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    figures = list(tmp_path.glob("*.png"))
    assert figures, "the example wrote no figure"
    assert all(f.stat().st_size > 2000 for f in figures)
    assert "wrote" in proc.stdout
