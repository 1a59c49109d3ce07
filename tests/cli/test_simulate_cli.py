"""``ornithopter simulate``: writes a readable log; bad input -> one line, exit 2."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

import ornithopter as orn
from ornithopter.cli import main


def test_simulate_writes_log_with_designed_input(tmp_path):
    out = tmp_path / "flight.parquet"
    rc = main(["simulate", "--duration", "2", "--input", "doublet", "--amplitude", "0.1",
               "--start", "0.5", "--seed", "4", "--out", str(out)])
    assert rc == 0
    log = orn.read_log(out)
    assert log.duration == 2.0
    t = log.t
    # the doublet is on the elevator channel, about the baseline
    el = log["elevator"]
    base = el[0]
    assert np.all(np.abs(el[(t > 0.55) & (t < 0.95)] - (base + 0.1)) < 1e-12)
    assert np.all(np.abs(el[(t > 1.05) & (t < 1.45)] - (base - 0.1)) < 1e-12)
    assert np.isfinite(log["gyro_y"]).sum() > 100


def test_simulate_is_reproducible_by_seed(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    for p in (a, b):
        assert main(["simulate", "--duration", "1", "--gust", "dryden", "--seed", "9",
                     "--out", str(p)]) == 0
    assert orn.read_log(a) == orn.read_log(b)


def test_simulate_rotary_gusts_change_the_roll_response(tmp_path):
    """--gust dryden-rotary flies the same translational series plus the air's rotation:
    the roll rate departs from the --gust dryden flight of the same seed, while the
    airspeed at the fuselage origin (the translational wind only) starts out equal."""
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    for p, kind in ((a, "dryden"), (b, "dryden-rotary")):
        assert main(["simulate", "--duration", "1", "--gust", kind, "--seed", "5",
                     "--no-sensors", "--out", str(p)]) == 0
    la, lb = orn.read_log(a), orn.read_log(b)
    assert la["airspeed"][0] == lb["airspeed"][0]
    assert np.max(np.abs(la["p"] - lb["p"])) > 1e-2


def test_simulate_bad_input_one_line_exit_2(tmp_path):
    out = tmp_path / "x.csv"
    cmd = [sys.executable, "-m", "ornithopter.cli", "simulate", "--gust", "typhoon",
           "--out", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.strip().startswith("error:") and len(res.stderr.strip().splitlines()) == 1
    assert not out.exists()
    res = subprocess.run([sys.executable, "-m", "ornithopter.cli", "simulate", "--input",
                          str(tmp_path / "missing.csv"), "--out", str(out)],
                         capture_output=True, text=True)
    assert res.returncode == 2 and "missing.csv" in res.stderr
