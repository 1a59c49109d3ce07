"""Periodic and averaged trim of the flight model (issue 6 item 1; SPEC §7)."""

from __future__ import annotations

import math
import pathlib
import re

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.errors import ModelError, TrimError
from ornithopter.linear.periodic_trim import (
    DEFAULT_AIRSPEED,
    AveragedTrim,
    PeriodicTrim,
    averaged_trim,
    trim_map,
)
from ornithopter.rotations import quat_angle, quat_multiply
from ornithopter.sim.flight import N_BASE


@pytest.fixture(scope="module")
def model() -> orn.FlightModel:
    return orn.FlightModel()


@pytest.fixture(scope="module")
def level(model) -> PeriodicTrim:
    return orn.trim(model)


def _fly(model, tr, strokes=1, n=None):
    """An independent flight of ``strokes`` strokes from the trim state through simulate()."""
    n = tr.n_steps if n is None else n
    return orn.simulate(model, strokes * tr.period, controls=dict(tr.controls), x0=tr.state0,
                        dt=tr.period / n, sensors=False)


def _state(log, i, model):
    names = [*model.state_names[:N_BASE], "flap_freq", "crank_phase"]
    return np.array([log[k][i] for k in names])


def test_default_level_trim_is_a_periodic_orbit(model, level):
    assert isinstance(level, PeriodicTrim)
    assert level.airspeed == DEFAULT_AIRSPEED
    assert level.residual.norm < 1e-8
    assert level.residual.vector.shape == (len(level.residual.names),)
    # an independent flight over two strokes returns to the phase-0 state each stroke
    log = _fly(model, level, strokes=2)
    n = level.n_steps
    x0 = _state(log, 0, model)
    for k in (1, 2):
        xk = _state(log, k * n, model)
        np.testing.assert_allclose(xk[7:13], x0[7:13], atol=1e-7)
        assert float(quat_angle(xk[3:7], x0[3:7])) < 1e-7
        assert xk[13] == pytest.approx(x0[13], abs=1e-9)
        assert xk[14] == pytest.approx(k, abs=1e-9)
        assert xk[2] == pytest.approx(x0[2], abs=1e-6)       # level: no altitude change
    # flight condition from the logged airspeed channel (trapezoid over a closed period)
    V = log["airspeed"][: n + 1]
    assert np.trapezoid(V, dx=1.0) / n == pytest.approx(DEFAULT_AIRSPEED, abs=1e-6)
    assert level.mean_airspeed == pytest.approx(DEFAULT_AIRSPEED, abs=1e-8)
    # the period is the drive's steady state: T = 1 / f_cmd(throttle)
    f = model.actuators.drive.frequency_command(level.controls["throttle"])
    assert level.period == pytest.approx(1.0 / f, rel=1e-9)
    assert np.all(log["flap_freq"] == pytest.approx(f, rel=1e-9))
    # symmetric: the lateral states are exactly zero
    for k in ("v", "p", "r", "phi", "psi", "y"):
        assert np.max(np.abs(log[k])) < 1e-12
    assert level.controls["rudder"] == 0.0


def test_orbit_log_and_ideal_imu(model, level):
    o = level.orbit
    assert o.t.size == level.n_steps + 1
    assert o.t[-1] == pytest.approx(level.period)
    np.testing.assert_allclose(level.states[:, 7:13],
                               np.stack([o[k] for k in ("u", "v", "w", "p", "q", "r")], 1),
                               atol=1e-12)
    # the ideal gyro is the body rate; the specific force at the IMU (lever arm r) is
    # a_ref + w_dot x r + w x (w x r) - C_bn g, recomputed here from the logged channels
    imu = next(s for s in model.sensors if hasattr(s, "location"))
    r = np.asarray(imu.location)
    np.testing.assert_allclose(o["gyro_y"], o["q"], atol=1e-12)
    w = np.stack([o["p"], o["q"], o["r"]], 1)
    wd = np.stack([o["pdot"], o["qdot"], o["rdot"]], 1)
    nu = np.stack([o["u"], o["v"], o["w"]], 1)
    a = np.stack([o["udot"], o["vdot"], o["wdot"]], 1) + np.cross(w, nu)
    th, ph = o["theta"], o["phi"]
    g_b = 9.80665 * np.stack([-np.sin(th), np.sin(ph) * np.cos(th), np.cos(ph) * np.cos(th)], 1)
    fs = a + np.cross(wd, r) + np.cross(w, np.cross(w, r)) - g_b
    np.testing.assert_allclose(o["acc_z"], fs[:, 2], atol=1e-9)
    # the stroke mean of the vertical specific force balances gravity in level flight
    # (the mean acceleration over a closed orbit is zero): mean(acc_z) ~ -g cos(theta)
    mean_fz = np.mean(fs[:-1, 2] + g_b[:-1, 2])
    assert abs(mean_fz) < 0.05 * 9.81


def test_multiple_shooting_and_full_problem_agree(model, level):
    ms = orn.trim(model, segments=4, guess=level)
    assert ms.segments == 4 and ms.residual.norm < 1e-8
    np.testing.assert_allclose(ms.u, level.u, atol=1e-7)
    np.testing.assert_allclose(ms.state0, level.state0, atol=1e-6)
    # multiple shooting from the default (averaged) guess converges to the same orbit
    ms2 = orn.trim(model, segments=2)
    np.testing.assert_allclose(ms2.u, level.u, atol=1e-7)
    # the full (lateral unknowns free) problem has the symmetric solution
    full = orn.trim(model, symmetric=False, guess=level)
    assert not full.symmetric
    assert any(n.startswith("periodic:att_x") for n in full.residual.names)
    np.testing.assert_allclose(full.u, level.u, atol=1e-7)
    assert abs(full.state0[8]) < 1e-8 and abs(full.state0[10]) < 1e-8


def test_climbing_trim(model, level):
    gam = 0.03
    tr = orn.trim(model, climb=gam, guess=level)
    log = _fly(model, tr)
    n = tr.n_steps
    dz = log["z"][n] - log["z"][0]
    # independent: horizontal ground speed from the NED position derivative (finite
    # differences of the logged positions, trapezoid mean)
    vx = np.gradient(log["x"], log.t)
    assert dz < 0.0  # climbing (z is down)
    Vh = np.mean(np.hypot(vx, np.gradient(log["y"], log.t))[:n])
    assert math.atan2(-dz / tr.period, Vh) == pytest.approx(gam, abs=2e-4)
    assert tr.mean_climb == pytest.approx(gam, abs=1e-9)
    # more power to climb at the same airspeed
    assert tr.controls["throttle"] > level.controls["throttle"]


def test_turning_trim(model, level):
    rate = 0.3
    tr = orn.trim(model, turn_rate=rate, guess=level)
    assert not tr.symmetric
    log = _fly(model, tr, strokes=2)
    n = tr.n_steps
    x0, x1, x2 = (_state(log, k * n, model) for k in (0, 1, 2))
    # body-frame states periodic, heading advanced by rate * T per stroke
    np.testing.assert_allclose(x1[7:13], x0[7:13], atol=1e-7)
    np.testing.assert_allclose(x2[7:13], x0[7:13], atol=1e-6)
    dpsi = np.unwrap(log["psi"])
    assert dpsi[n] - dpsi[0] == pytest.approx(rate * tr.period, abs=1e-7)
    qz = np.array([math.cos(rate * tr.period / 2), 0, 0, math.sin(rate * tr.period / 2)])
    assert float(quat_angle(x1[3:7], quat_multiply(qz, x0[3:7]))) < 1e-7
    assert tr.turn_rate == pytest.approx(rate, abs=1e-8)
    # a right turn banks right and yaws right
    assert log["phi"][0] > 0.0 and np.mean(log["r"][:n]) > 0.0


def test_frozen_density_trim(model, level):
    md = orn.FlightModel(density=1.1)
    tr = orn.trim(md, guess=level)
    assert tr.residual.norm < 1e-8
    # thinner air: more throttle for the same airspeed
    assert tr.controls["throttle"] > level.controls["throttle"]


def test_averaged_trim_means_vanish(model, level):
    av = averaged_trim(model)
    assert isinstance(av, AveragedTrim)
    # independent check: the stroke means through the validated Python RHS on a different
    # (finer, odd) phase grid
    x = np.array(av.state)
    acc = np.zeros(6)
    n = 97
    for k in range(n):
        x[N_BASE + 1] = k / n
        acc += model.rhs(0.0, x, av.u)[7:13] / n
    np.testing.assert_allclose(acc[[0, 2, 4]], 0.0, atol=1e-6)
    assert av.pitch == pytest.approx(av.alpha, abs=1e-12)  # level: gamma = theta - alpha
    # the averaged trim is near the periodic one (same branch; the frozen-state average
    # misses the calibrated default's large oscillations by about 0.16 of throttle)
    assert av.controls["throttle"] == pytest.approx(level.controls["throttle"], abs=0.2)
    assert av.controls["elevator"] == pytest.approx(level.controls["elevator"], abs=0.15)


def test_trim_map_continuation(model, level):
    tm = trim_map(model, [7.75, 8.5], n_steps=64)
    assert tm.failed == ()
    assert tm.airspeeds.tolist() == [7.75, 8.5]
    for tr, V in zip(tm.trims, tm.airspeeds, strict=True):
        assert tr.mean_airspeed == pytest.approx(V, abs=1e-8)
    with pytest.raises(TypeError):
        trim_map(model, [8.0], airpseed=3)


def test_trim_error_carries_residual_and_last_iterate(model):
    with pytest.raises(TrimError) as ei:
        orn.trim(model, airspeed=8.0, max_iter=1)
    err = ei.value
    assert err.residual is not None and err.residual > 1e-9
    assert isinstance(err.last, dict) and "u:throttle" in err.last and "period" in err.last
    # an airspeed beyond the drive's reach has no trim
    with pytest.raises(TrimError):
        orn.trim(model, airspeed=25.0, max_iter=8)


def test_bad_arguments(model):
    with pytest.raises(ModelError):
        orn.trim(model, airspeed=-1.0)
    with pytest.raises(ModelError):
        orn.trim(model, segments=3, n_steps=128)
    with pytest.raises(ModelError):
        orn.trim(model, turn_rate=0.2, symmetric=True)
    with pytest.raises(ModelError):
        orn.trim("not a model")
    with pytest.raises(TypeError):
        orn.trim(model, airpseed=8.0)


def test_failed_single_shooting_is_retried_by_multiple_shooting(tmp_path):
    """A vehicle whose single-shooting solve from the averaged start fails (the default
    with 0.75 rad sail twist: the averaged trim flaps at 4.4 Hz, the orbit at 5.6 Hz) is
    trimmed by the two-segment fallback, and the result is a single-shooting orbit."""
    from ornithopter.linear.periodic_trim import _trim

    text = (pathlib.Path(orn.__file__).parent / "vehicle/data/slowhawk2.toml").read_text()
    text = re.sub(r"^twist_amplitude = [0-9.]+", "twist_amplitude = 0.75", text, flags=re.M)
    path = tmp_path / "twisted.toml"
    path.write_text(text)
    model = orn.FlightModel(orn.load_vehicle(path))
    opts = dict(airspeed=8.0, climb=0.0, turn_rate=0.0, altitude=10.0, symmetric=None,
                n_steps=128, tol=1e-9, max_iter=30, fd_step=1e-7)
    with pytest.raises(TrimError):
        _trim(model, segments=1, guess=None, **opts)
    tr = orn.trim(model)
    assert tr.segments == 1 and tr.residual.norm < 1e-8
    # an independent flight over one stroke returns to the start
    log = orn.simulate(model, tr.period, controls=dict(tr.controls), x0=tr.state0,
                       dt=tr.period / tr.n_steps, sensors=False)
    for ch in ("u", "w", "q", "theta"):
        assert log[ch][-1] == pytest.approx(log[ch][0], abs=1e-6)
