"""The embedded default vehicle reproduces the book's flight figures (SPEC.md section 2).

In the trimmed periodic orbit of level flight (8 m/s, the library's default trim) the
phase-averaged pitch-rate amplitude (gyro q) must be 5.62 rad/s and the heave-acceleration
amplitude (accelerometer z at the file's IMU location) 46.1 m/s^2, each within +-20 %.
The amplitudes are measured here from an independent simulation of the trimmed orbit over
several strokes with the library's stroke-synchronous phase average, not taken from the
calibration script; the script's amplitude function is checked against closed forms.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ornithopter as orn

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "scripts" / "calibrate_default_vehicle.py"
PITCH_RATE = 5.62  # [rad/s] [book]
HEAVE_ACCEL = 46.1  # [m/s^2] [book]
G0 = 9.80665


def _load_script():
    spec = importlib.util.spec_from_file_location("calibrate_default_vehicle", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # dataclasses look their module up
    spec.loader.exec_module(sys.modules[spec.name])
    return sys.modules[spec.name]


@pytest.fixture(scope="module")
def model():
    return orn.FlightModel()


@pytest.fixture(scope="module")
def level(model):
    return orn.trim(model)


@pytest.fixture(scope="module")
def waveforms(model, level):
    """Phase-averaged gyro q and accelerometer z over 4 strokes of the trimmed orbit.

    An independent simulation from the trim state (RK4 on the trim's grid), the ideal IMU
    from the library's sensor model at the file's IMU location, the strokes from the
    crank phase, and the library's ensemble average (orn.data.ensemble.phase_average).
    """
    from ornithopter.data.ensemble import phase_average
    from ornithopter.data.strokes import StrokeTable
    from ornithopter.sensors import ImuSpec, specific_force

    k = 4
    T = level.period
    log = orn.simulate(model, k * T, controls=dict(level.controls), x0=level.state0,
                       dt=T / level.n_steps, sensors=False)
    q = np.stack([log[f"q{i}"] for i in range(4)], axis=1)
    nu = np.stack([log[c] for c in ("u", "v", "w")], axis=1)
    w = np.stack([log[c] for c in ("p", "q", "r")], axis=1)
    nud = np.stack([log[c] for c in ("udot", "vdot", "wdot")], axis=1)
    wd = np.stack([log[c] for c in ("pdot", "qdot", "rdot")], axis=1)
    imu = next(s for s in model.sensors if isinstance(s, ImuSpec))
    acc = specific_force(nud + np.cross(w, nu), w, wd, q, imu.location)
    edges = np.arange(k + 1) * T  # the trim starts at stroke phase 0
    strokes = StrokeTable(t_start=edges, period=np.diff(edges), frequency=1 / np.diff(edges),
                          valid=np.ones(k, bool), method="wing_angle", channel="stroke_phase")
    # the log's own stroke phase agrees with these edges
    d = np.mod(log["stroke_phase"] - log.t / T + 0.5, 1.0) - 0.5  # on the circle
    assert np.abs(d).max() < 1e-6
    both = np.stack([log["q"], acc[:, 2]], axis=1)
    avg = phase_average(log.t, both, strokes, n_phase=level.n_steps)
    return avg, imu


def test_default_trims_in_level_flight_on_the_physical_branch(model, level):
    """Level 8 m/s trim: periodic, thrust-limited frequency in the Slow-Hawk range, lift
    from the wings, the tail pushing down (the CoM is ahead of the wings' force centre)."""
    assert level.residual.norm < 1e-6
    assert level.mean_airspeed == pytest.approx(8.0, rel=1e-6)
    assert abs(level.mean_climb) < 1e-6
    assert 3.0 <= level.frequency <= 6.0
    assert 0.0 < level.controls["throttle"] < 0.95  # control margin left
    assert -0.6 < level.controls["elevator"] < 0.0  # trailing edge up: tail downforce
    o = level.orbit
    weight = model.vehicle.total_mass * G0
    assert -np.mean(o["aero_fz"][:-1]) == pytest.approx(weight, rel=0.05)
    # the wings' sections see a positive mean angle of attack: alpha + incidence (0.1 rad)
    # above the sail's zero-lift angle (-0.05 rad)
    assert np.mean(o["alpha"][:-1]) + 0.1 > -0.05


def test_pitch_rate_amplitude_is_book_figure(waveforms):
    avg, _imu = waveforms
    wave = avg.mean[:, 0]
    amp = 0.5 * (wave.max() - wave.min())
    assert amp == pytest.approx(PITCH_RATE, rel=0.20)
    assert np.max(avg.std[:, 0]) < 1e-6 * amp  # a periodic orbit: all strokes alike


def test_heave_acceleration_amplitude_is_book_figure(waveforms):
    avg, imu = waveforms
    wave = avg.mean[:, 1]
    amp = 0.5 * (wave.max() - wave.min())
    assert amp == pytest.approx(HEAVE_ACCEL, rel=0.20)
    assert np.mean(wave) == pytest.approx(-G0, rel=0.05)  # level flight: lift = weight
    # the IMU sits inside the fuselage (between the nose and the tail servos)
    assert -0.15 <= imu.location[0] <= 0.15 and imu.location[1] == 0.0


def test_trim_orbit_figures_agree_with_the_independent_waveforms(level, waveforms):
    """The trim's own noise-free IMU channels give the same amplitudes."""
    cal = _load_script()
    avg, _ = waveforms
    o = level.orbit
    t = o.t[:-1]
    for ch, col in (("gyro_y", 0), ("acc_z", 1)):
        a = cal.phase_averaged_amplitude(t, o[ch][:-1], level.period, n_phase=level.n_steps,
                                         t0=float(o.t[0]))
        wave = avg.mean[:, col]
        assert a == pytest.approx(0.5 * (wave.max() - wave.min()), rel=1e-5)


# ------------------------------------------------------------------ amplitude definition
@pytest.mark.parametrize("a, b", [(2.0, 0.3), (1.0, 0.6)])
def test_amplitude_of_sinusoid_plus_harmonic_closed_form(a, b):
    """x = a cos(2 pi phi) + b cos(4 pi phi): half the peak-to-peak, in closed form.

    Closed form for x = a cos u + b cos 2u (a, b > 0): max a + b at u = 0; if a >= 4 b the
    minimum is b - a at u = pi, else -b - a^2 / (8 b) at cos u = -a / (4 b).
    """
    cal = _load_script()
    n, period, k = 720, 0.2, 5
    t = np.arange(k * n) * period / n
    u = 2 * np.pi * t / period
    x = 3.0 + a * np.cos(u) + b * np.cos(2 * u)
    lo = b - a if a >= 4 * b else -b - a * a / (8 * b)
    expected = 0.5 * (a + b - lo)
    got = cal.phase_averaged_amplitude(t, x, period, n_phase=n)
    # on a 720-point grid the minimum at cos u = -a/(4b) is sampled to O((pi/n)^2) b
    assert got == pytest.approx(expected, rel=2e-5 if a < 4 * b else 1e-12)


def test_amplitude_is_that_of_the_phase_average_not_of_the_samples():
    """Stroke-to-stroke scatter that averages out over the strokes does not count."""
    cal = _load_script()
    rng = np.random.default_rng(7)
    n, period, k = 64, 0.25, 6
    t = 0.1 + np.arange(k * n) * period / n  # phase 0 at t0 = 0.1 s
    u = 2 * np.pi * (t - 0.1) / period
    scatter = rng.normal(0.0, 1.0, (k, n))
    scatter -= scatter.mean(axis=0)  # zero mean at every phase
    x = 5.0 * np.sin(u) + 1.5 * np.sin(3 * u) + scatter.ravel()
    # 5 sin u + 1.5 sin 3u on the grid (its extremes lie between grid points)
    ug = 2 * np.pi * np.arange(n) / n
    wave = 5.0 * np.sin(ug) + 1.5 * np.sin(3 * ug)
    got = cal.phase_averaged_amplitude(t, x, period, n_phase=n, t0=0.1)
    assert got == pytest.approx(0.5 * (wave.max() - wave.min()), rel=1e-12)
    assert 0.5 * (x.max() - x.min()) > got  # the raw samples would overstate it
    with pytest.raises(ValueError, match="off the stroke-phase grid"):
        cal.phase_averaged_amplitude(t + 0.3 * period / n, x, period, n_phase=n, t0=0.1)
    with pytest.raises(ValueError, match="no samples"):
        cal.phase_averaged_amplitude(t[: n // 2], x[: n // 2], period, n_phase=n, t0=0.1)


# ------------------------------------------------------------------ the script
def test_calibration_check_passes():
    """``--check``: the file is the script's fixed point, all four figures as recorded."""
    out = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True,
                         text=True, timeout=600)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "file is calibrated" in out.stdout


def test_script_flight_figures_meet_the_targets(level):
    """The script's figures of the committed vehicle are within +-20 % of the book's."""
    cal = _load_script()
    fig = cal.flight_figures(orn.load_vehicle(), guess=level)
    assert np.all(np.abs(cal.flight_residuals(fig)) <= 0.20)
    assert fig.pitch_rate == pytest.approx(cal.ACHIEVED_PITCH_RATE, rel=0.03)
    assert fig.heave_accel == pytest.approx(cal.ACHIEVED_HEAVE_ACCEL, rel=0.03)
