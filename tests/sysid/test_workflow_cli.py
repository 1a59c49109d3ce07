"""``ornithopter identify``: tables, plots, atomic outputs, exit codes."""

from __future__ import annotations

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.cli import main
from ornithopter.sim.inputs import Doublet


def _held(sig, period=0.005):
    return lambda t: sig(np.floor(np.asarray(t) / period + 1e-6) * period)


@pytest.fixture(scope="module")
def log_file(tmp_path_factory):
    model = orn.FlightModel()
    x0 = model.initial_state(airspeed=5.0, pitch=0.4, throttle=0.8)
    inputs = {"throttle": lambda t: 0.1 * (t >= 1.0),
              "elevator": _held(Doublet(0.1, 0.3, start=0.5)),
              "rudder": _held(Doublet(0.1, 0.2, start=1.5))}
    log = orn.simulate(model, 3.0, inputs=inputs, controls={"throttle": 0.8, "elevator": -0.25},
                       x0=x0, dt=5e-3, sensors=False)
    path = tmp_path_factory.mktemp("logs") / "flight.parquet"
    orn.write_log(log, path)
    return path


def test_actuator_target(log_file, tmp_path, capsys):
    out = tmp_path / "ident"
    assert main(["identify", str(log_file), "--target", "actuator", "--out", str(out)]) == 0
    text = (out / "actuator.txt").read_text()
    for word in ("gain", "tau", "wn", "zeta", "% Error", "tail_pitch_servo"):
        assert word in text
    assert (out / "actuator_drive.png").stat().st_size > 1000
    assert (out / "actuator_tail_roll_servo.png").exists()
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temp files left
    assert "wrote" in capsys.readouterr().out


def test_tail_simulated_tunnel(tmp_path):
    out = tmp_path / "t"
    assert main(["identify", "simulate", "--target", "tail", "--out", str(out),
                 "--no-plots"]) == 0
    text = (out / "tail.txt").read_text()
    assert "== tail Cm ==" in text and "F to enter" in text
    assert not list(out.glob("*.png"))


def test_wing_target(log_file, tmp_path):
    out = tmp_path / "w"
    assert main(["identify", str(log_file), "--target", "wing", "--out", str(out),
                 "--harmonics", "1"]) == 0
    assert "== wing CZ ==" in (out / "wing.txt").read_text()
    assert (out / "wing_Cm.png").exists()


@pytest.mark.parametrize("args", [
    ["identify", "missing.csv", "--target", "wing"],
    ["identify", "simulate", "--target", "rotor"],
    ["identify", "simulate", "--target", "wing"],
    ["identify", "simulate", "--target", "tail", "--columns", "nope.toml", "--vehicle",
     "nope.toml"],
])
def test_bad_input_exit_2(args, tmp_path, capsys):
    assert main([*args, "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
