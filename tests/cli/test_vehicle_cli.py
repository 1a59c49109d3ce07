"""``ornithopter vehicle``: summary, plot, bad input (one-line error, exit 2)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ornithopter.cli import main

GOOD = """schema_version = 1
name = "points"
[stroke]
frequency = 4.0
amplitude = 0.5
mean = 0.2
[[bodies]]
name = "fuselage"
mass = 0.3
com = [0.0, 0.0, 0.0]
inertia = [[1e-3, 0, 0], [0, 4e-3, 0], [0, 0, 4.5e-3]]
[[bodies]]
name = "r"
parent = "fuselage"
mass = 0.05
com = [0.0, 0.4, 0.0]
inertia = [[1e-5, 0, 0], [0, 1e-5, 0], [0, 0, 1e-5]]
[bodies.joint]
axis = [-1.0, 0.0, 0.0]
origin = [0.0, 0.0, 0.0]
role = "wing_right"
[[bodies]]
name = "l"
parent = "fuselage"
mass = 0.05
com = [0.0, -0.4, 0.0]
inertia = [[1e-5, 0, 0], [0, 1e-5, 0], [0, 0, 1e-5]]
[bodies.joint]
axis = [1.0, 0.0, 0.0]
origin = [0.0, 0.0, 0.0]
role = "wing_left"
"""


def run(args, capsys):
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_default_summary(capsys):
    code, out, err = run(["vehicle"], capsys)
    assert code == 0, err
    for name in ("fuselage", "wing_right", "wing_left", "tail_link", "tail"):
        assert name in out
    assert "total mass              0.4500 kg" in out
    assert "CoM excursion / stroke" in out and "inertia change / stroke" in out


def test_file_summary_has_closed_form_figures(tmp_path, capsys):
    path = tmp_path / "points.toml"
    path.write_text(GOOD, encoding="utf-8")
    code, out, err = run(["vehicle", str(path)], capsys)
    assert code == 0, err
    # wings as blobs at y = +-0.4 m: the CoM moves along z by 2 m r (sin 0.7 - sin -0.3) / M
    expected = 2 * 0.05 * 0.4 * (np.sin(0.7) - np.sin(-0.3)) / 0.4
    assert f"CoM excursion / stroke  {expected:.4f} m" in out
    assert "total mass              0.4000 kg" in out
    assert str(path) in out


@pytest.mark.parametrize("suffix", [".png", ".svg"])
def test_plot_written_atomically(tmp_path, capsys, suffix):
    out_file = tmp_path / f"veh{suffix}"
    out_file.write_text("old")
    code, out, err = run(["vehicle", "--plot", str(out_file), "--phase", "0.5"], capsys)
    assert code == 0, err
    data = out_file.read_bytes()
    assert data != b"old"
    if suffix == ".png":
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
    else:
        assert b"<svg" in data[:500]
    assert sorted(p.name for p in tmp_path.iterdir()) == [out_file.name]  # no temp left
    assert f"wrote {out_file}" in out


@pytest.mark.parametrize("args, message", [
    (["vehicle", "{missing}"], "not found"),
    (["vehicle", "{bad}"], "bodies[1].mass"),
    (["vehicle", "--plot", "{tmp}/x.jpg"], "unsupported figure format"),
    (["vehicle", "--plot", "{tmp}/no/such/dir/x.png"], "does not exist"),
    (["vehicle", "--phase", "2"], "--phase"),
    (["vehicle", "--bogus"], "No such option"),
])
def test_bad_input_one_line_exit_2(tmp_path, capsys, args, message):
    bad = tmp_path / "bad.toml"
    bad.write_text(GOOD.replace("mass = 0.05", "mass = -0.05", 1), encoding="utf-8")
    keep = tmp_path / "keep.png"
    keep.write_text("old")
    fmt = {"missing": tmp_path / "missing.toml", "bad": bad, "tmp": tmp_path}
    code, _, err = run([a.format(**fmt) for a in args], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], err
    assert "Traceback" not in err
    assert keep.read_text() == "old"
    assert not (tmp_path / "x.jpg").exists()


def test_subprocess_exit_code(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("schema_version = 1\nname = [\n", encoding="utf-8")
    proc = subprocess.run([sys.executable, "-m", "ornithopter.cli", "vehicle", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()]
    assert proc.stderr.startswith("error: ") and str(bad) in proc.stderr
    assert "not valid TOML" in proc.stderr


def test_help_has_example(capsys):
    code, out, _ = run(["vehicle", "--help"], capsys)
    assert code == 0
    assert "Example" in out and "ornithopter vehicle my_vehicle.toml --plot" in out
    assert "--phase" in out and "--plot" in out
