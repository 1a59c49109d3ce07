"""``ornithopter process`` on a simulated flight of the default vehicle (issue 4 item 5)."""

import json
import subprocess
import sys

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.cli import main


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    d = tmp_path_factory.mktemp("process")
    model = orn.FlightModel(orn.load_vehicle())
    # trimmed level flight (the hand-tuned cruise start dives through large attitude
    # changes with the calibrated default vehicle)
    tr = orn.trim(model)
    log = orn.simulate(model, 4.0, x0=tr.state0, seed=1, controls=dict(tr.controls))
    path = d / "flight.parquet"
    orn.write_log(log, path)
    return d, log, path


def test_process_writes_log_tables_and_figures(flight, capsys):
    d, log, path = flight
    out = d / "out"
    assert main(["process", str(path), "--out", str(out)]) == 0
    assert "strokes at" in capsys.readouterr().out
    for name in ("processed.parquet", "strokes.csv", "cycle_means.csv", "summary.json",
                 "phase_averages.png", "spectra.png", "attitude.png"):
        assert (out / name).is_file(), name
    assert not list(out.glob(".*"))  # no temporary files left behind
    summary = json.loads((out / "summary.json").read_text())
    # independent check of the stroke count: tops of the true wing angle (local maxima of
    # the noise-free channel) inside the log
    wa = np.asarray(log["wing_angle"])
    tops = np.flatnonzero((wa[1:-1] > wa[:-2]) & (wa[1:-1] >= wa[2:]))
    assert abs(summary["n_strokes"] - (tops.size - 1)) <= 1
    f_true = np.median(np.asarray(log["flap_freq"]))
    assert summary["flap_frequency_hz"] == pytest.approx(f_true, rel=0.02)
    assert summary["attitude_rms_error_deg"] < 5.0
    processed = orn.read_log(out / "processed.parquet")
    rows = np.isfinite(processed["q0_est"])
    assert np.array_equal(rows, np.isfinite(np.asarray(log["gyro_x"])))
    q = np.column_stack([processed[f"q{i}_est"] for i in range(4)])[rows]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)
    strokes = np.loadtxt(out / "strokes.csv", delimiter=",", skiprows=1, ndmin=2)
    assert strokes.shape == (summary["n_strokes"], 5)
    np.testing.assert_allclose(strokes[:, 3], 1.0 / strokes[:, 2])
    cm = np.genfromtxt(out / "cycle_means.csv", delimiter=",", names=True)
    # a cycle mean of the wing angle is its time average over the stroke (trapezoid check)
    k = 1
    t0, t1 = strokes[k, 0], strokes[k, 1]
    tt = np.linspace(t0, t1, 2001)
    ref = np.trapezoid(np.interp(tt, log.t, log["wing_angle"]), tt) / (t1 - t0)
    assert cm["wing_angle_meas"][k] == pytest.approx(ref, abs=0.01)


def test_no_wing_channel_falls_back_with_a_warning(flight, capsys):
    d, log, _path = flight
    bare = log.drop(["wing_angle", "wing_angle_meas", "wing_angle_left", "wing_angle_right"])
    p = d / "bare.parquet"
    orn.write_log(bare, p)
    assert main(["process", str(p), "--out", str(d / "bare"), "--no-figures"]) == 0
    err = capsys.readouterr().err
    assert "warning: no wing-angle channel" in err
    summary = json.loads((d / "bare" / "summary.json").read_text())
    assert summary["stroke_method"] == "spectral"
    assert summary["flap_frequency_hz"] == pytest.approx(np.median(log["flap_freq"]), rel=0.03)


def test_bad_input_is_one_line_and_exit_2(flight, capsys):
    d, log, _path = flight
    short = log.slice(0.0, 0.45)  # under two strokes
    p = d / "short.parquet"
    orn.write_log(short, p)
    assert main(["process", str(p), "--out", str(d / "short")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error:") and "stroke" in err[-1]
    assert main(["process", str(d / "missing.csv"), "--out", str(d / "m")]) == 2
    assert capsys.readouterr().err.startswith("error:")
    assert main(["process", str(p), "--out", str(d / "x"), "--method", "kalman"]) == 2


def test_subprocess_help_and_error(flight):
    d, _log, _path = flight
    run = [sys.executable, "-m", "ornithopter.cli", "process"]
    h = subprocess.run([*run, "--help"], capture_output=True, text=True, timeout=120)
    assert h.returncode == 0 and "Example" in h.stdout and "--columns" in h.stdout
    bad = d / "bad.csv"
    bad.write_text("t,q\n0,1\n")
    r = subprocess.run([*run, str(bad), "--out", str(d / "b")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith("error:")
    assert "Traceback" not in r.stderr


def test_compatibility_option_recovers_the_seeded_imu_biases(flight):
    # orn.simulate(seed=1) drew the IMU turn-on biases from default_rng(1): the gyro's
    # first, then its white noise, then the accelerometer's (sensors.apply_channel)
    from ornithopter.sensors import ImuSpec, validate_sensors

    d, log, path = flight
    imu = next(s for s in validate_sensors(orn.load_vehicle()) if isinstance(s, ImuSpec))
    rng = np.random.default_rng(1)
    bg = imu.gyro.bias_std * rng.standard_normal(3)
    rng.standard_normal((int(np.count_nonzero(np.isfinite(log["gyro_x"]))), 3))
    ba = imu.accel.bias_std * rng.standard_normal(3)
    out = d / "compat"
    assert main(["process", str(path), "--out", str(out), "--no-figures",
                 "--compatibility"]) == 0
    c = json.loads((out / "compatibility.json").read_text())
    for i, ax in enumerate("xyz"):
        g, a = c[f"gyro_bias_{ax}"], c[f"acc_bias_{ax}"]
        assert abs(g["estimate"] - bg[i]) < 3 * g["std_error"]
        assert abs(a["estimate"] - ba[i]) < 3 * a["std_error"]
        assert g["std_error"] < 1e-3 and a["std_error"] < 0.02
    bare = log.drop(["x", "y", "z"])
    p = d / "norefs.parquet"
    orn.write_log(bare, p)
    assert main(["process", str(p), "--out", str(d / "nr"), "--no-figures",
                 "--compatibility"]) == 2
