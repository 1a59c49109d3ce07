"""LTP linearization along the periodic trim and its Floquet analysis (issue 6 items 3, 8)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.linear.linearization import (
    OUTPUT_NAMES,
    linearize,
    neutral_directions,
    reduced_state_names,
    retract,
)
from ornithopter.linear.periodic_trim import _ideal_imu
from ornithopter.rotations import quat_conjugate, quat_multiply, quat_to_rotvec
from ornithopter.sim.flight import rk4_k


@pytest.fixture(scope="module")
def frozen():
    model = orn.FlightModel(density=1.2)
    tr = orn.trim(model)
    return model, tr, linearize(model, tr)


def _flow(model, tr, x0, n=None):
    n = tr.n_steps if n is None else n
    X, ok = rk4_k(np.ascontiguousarray(x0), 0.0, tr.period / n, n,
                  np.tile(tr.u, (2 * n + 1, 1)), model.params)
    assert ok
    return X


def _reduce(x, xref):
    """Reduced coordinates of x relative to xref (inverse of retract)."""
    d = np.empty(x.shape[-1] - 1)
    d[0:3] = x[0:3] - xref[0:3]
    d[3:6] = quat_to_rotvec(quat_multiply(quat_conjugate(xref[3:7]), x[3:7]))
    d[6:] = x[7:] - xref[7:]
    return d


def test_layout(frozen):
    model, tr, ltp = frozen
    n = model.n_x - 1
    assert ltp.A.shape == (tr.n_steps, n, n) and ltp.B.shape == (tr.n_steps, n, model.n_u)
    assert ltp.C.shape == (tr.n_steps, len(OUTPUT_NAMES), n)
    assert ltp.independent_variable == "time" and ltp.period == pytest.approx(tr.period)
    assert ltp.state_names == reduced_state_names(model)
    assert ltp.output_names == OUTPUT_NAMES
    # gyro rows select the body rates; airspeed does not depend on attitude
    k = ltp.output_names.index("gyro_y")
    np.testing.assert_allclose(ltp.C[:, k, ltp.state_names.index("q")], 1.0, atol=1e-8)
    k = ltp.output_names.index("airspeed")
    np.testing.assert_allclose(ltp.C[:, k, 3:6], 0.0, atol=1e-8)


def test_a_matches_directional_differences_of_the_rhs(frozen):
    """A(t_k) δ against a one-sided difference of the validated Python RHS (other step)."""
    model, tr, ltp = frozen
    rng = np.random.default_rng(3)
    X = _flow(model, tr, tr.state0)
    for k in (0, 17, 64, 101):
        x = X[k]
        d = rng.normal(size=model.n_x - 1)
        d[3:6] = 0.0  # attitude rows are checked through the flow (below)
        eps = 1e-6
        f0 = model.rhs(k * tr.period / tr.n_steps, x, tr.u)
        f1 = model.rhs(k * tr.period / tr.n_steps, retract(x, eps * d), tr.u)
        fd = np.concatenate([f1[0:3] - f0[0:3], f1[7:] - f0[7:]]) / eps
        lin = ltp.A[k] @ d
        lin = np.concatenate([lin[0:3], lin[6:]])
        np.testing.assert_allclose(lin, fd, rtol=2e-4, atol=2e-4 * np.abs(fd).max())
        du = rng.normal(size=model.n_u) * 0.1
        f2 = model.rhs(k * tr.period / tr.n_steps, x, tr.u + eps * du)
        fdu = np.concatenate([f2[0:3] - f0[0:3], f2[7:] - f0[7:]]) / eps
        lu = ltp.B[k] @ du
        np.testing.assert_allclose(np.concatenate([lu[0:3], lu[6:]]), fdu, rtol=2e-4,
                                   atol=2e-4 * np.abs(fdu).max() + 1e-9)


def test_monodromy_matches_the_nonlinear_flow(frozen):
    """Φ(T, 0) of the LTP model vs central differences of the nonlinear one-stroke map."""
    model, tr, ltp = frozen
    fl = orn.floquet(ltp)
    n = model.n_x - 1
    xe = _flow(model, tr, tr.state0)[-1]
    h = 1e-6
    M = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        xp = _flow(model, tr, retract(tr.state0, e))[-1]
        xm = _flow(model, tr, retract(tr.state0, -e))[-1]
        M[:, j] = (_reduce(xp, xe) - _reduce(xm, xe)) / (2 * h)
    scale = np.abs(M).max()
    # 128 samples of A(t): the calibrated default's orbit (5.5 Hz, pitch acceleration
    # ~180 rad/s^2) makes the crank-phase column (the flow direction) the least resolved
    assert np.abs(fl.monodromy - M).max() < 1e-3 * scale + 1e-4
    # finer LTP grid: closer (convergence with n_t)
    fl2 = orn.floquet(linearize(model, tr, n_t=256))
    assert np.abs(fl2.monodromy - M).max() < 0.5 * np.abs(fl.monodromy - M).max()


def test_small_perturbation_through_the_nonlinear_simulation(frozen):
    model, tr, ltp = frozen
    fl = orn.floquet(ltp)
    rng = np.random.default_rng(11)
    d0 = rng.normal(size=model.n_x - 1) * 1e-5
    X0 = _flow(model, tr, tr.state0)
    X1 = _flow(model, tr, retract(tr.state0, d0))
    n = tr.n_steps
    for k in (n // 4, n // 2, n):
        dx = _reduce(X1[k], X0[k])
        pred = fl.transitions[k] @ d0
        assert np.linalg.norm(dx - pred) < 3e-3 * np.linalg.norm(dx) + 1e-10
    # outputs: C(t) δx(t) vs the ideal IMU of two simulated orbits (sensors.specific_force)
    log0 = orn.simulate(model, tr.period, controls=dict(tr.controls), x0=tr.state0,
                        dt=tr.period / n, sensors=False)
    log1 = orn.simulate(model, tr.period, controls=dict(tr.controls),
                        x0=retract(tr.state0, d0), dt=tr.period / n, sensors=False)
    y0, y1 = _ideal_imu(model, log0), _ideal_imu(model, log1)
    j = OUTPUT_NAMES.index("acc_z")
    for k in (0, n // 3, n // 2):
        pred = ltp.C[k, j] @ (fl.transitions[k] @ d0)
        meas = y1["acc_z"][k] - y0["acc_z"][k]
        assert pred == pytest.approx(meas, rel=2e-3, abs=1e-9)


def test_neutral_multipliers_are_identified(frozen):
    model, tr, _ = frozen
    ltp = linearize(model, tr, n_t=256)  # the phase direction needs the finer grid
    nd = neutral_directions(model, tr, ltp)
    assert set(nd) == {"north", "east", "altitude", "heading", "phase"}
    fl = orn.floquet(ltp, neutral=nd, neutral_tol=1e-4)
    names = {m.name: m for m in fl.neutral}
    assert set(names) == set(nd)
    for m in fl.neutral:
        assert abs(m.multiplier - 1.0) < 1e-4
    assert names["heading"].chain_length == 2       # heading feeds position (Jordan chain)
    assert names["north"].chain_length == 1
    # the calibrated default's level orbit (book's flight figures, issue 6) is mildly
    # unstable: a slow real divergence and a flip (period-doubling) multiplier just
    # outside the unit circle; the stability flag follows the spectral radius
    assert fl.stable == (fl.spectral_radius < 1.0)
    assert fl.spectral_radius < 1.2
    # exactly five multipliers at 1
    assert int(np.sum(np.abs(fl.multipliers - 1.0) < 1e-4)) == 5


def test_isa_density_altitude_not_neutral():
    model = orn.FlightModel()
    tr = orn.trim(model)
    ltp = linearize(model, tr, n_t=256)
    nd = neutral_directions(model, tr, ltp)
    assert "altitude" not in nd
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fl = orn.floquet(ltp, neutral=nd, neutral_tol=1e-4, n_steps=512)
    # four at 1 (north, east, heading, phase); the altitude multiplier (ISA density
    # gradient) is near but measurably off 1
    dev = np.sort(np.abs(fl.multipliers - 1.0))
    assert dev[3] < 1e-6 < dev[4] < 1e-3
    assert len(fl.neutral) == 4


def test_turn_linearization_drops_positions():
    model = orn.FlightModel(density=1.2)
    tr = orn.trim(model, turn_rate=0.3)
    ltp = linearize(model, tr, n_t=512)
    assert "x" not in ltp.state_names and ltp.n_states == model.n_x - 4
    nd = neutral_directions(model, tr, ltp)
    assert set(nd) == {"heading", "phase"}
    fl = orn.floquet(ltp, neutral=nd, neutral_tol=1e-4, n_steps=512)
    assert {m.name for m in fl.neutral} == {"heading", "phase"}


def test_bad_arguments(frozen):
    model, tr, _ = frozen
    with pytest.raises(orn.errors.ModelError):
        linearize(model, "trim")
    with pytest.raises(orn.errors.ModelError):
        linearize(model, tr, n_t=3)
    with pytest.raises(TypeError):
        linearize(model, tr, nt=64)


def test_imu_misalignment_follows_the_sensor_model():
    """The ideal IMU of the trim log and the LTP output map rotate the gyro and
    accelerometer triads exactly as :func:`ornithopter.sensors.apply_channel` does
    (y = C_mis x); a transposed rotation would differ by twice the misalignment."""
    import dataclasses
    from types import SimpleNamespace

    from ornithopter.linear.linearization import _imu, _outputs
    from ornithopter.sensors import ChannelSpec, ImuSpec, apply_channel

    model = orn.FlightModel(density=1.2)
    imu = next(s for s in model.sensors if isinstance(s, ImuSpec))
    mis_g, mis_a = np.array([0.03, -0.05, 0.08]), np.array([-0.06, 0.02, 0.04])
    imu2 = dataclasses.replace(imu, gyro=dataclasses.replace(imu.gyro, misalignment=mis_g),
                               accel=dataclasses.replace(imu.accel, misalignment=mis_a))
    fake = SimpleNamespace(sensors=(imu2,))
    dt = 1e-3
    log = orn.simulate(model, 0.05, dt=dt, sensors=False)
    ideal = _ideal_imu(fake, log)
    ref = _ideal_imu(SimpleNamespace(sensors=(imu,)), log)   # aligned triads
    rng = np.random.default_rng(0)
    t = np.asarray(log.t)
    for name, mis in (("gyro", mis_g), ("acc", mis_a)):
        x = np.column_stack([ref[f"{name}_{a}"] for a in "xyz"])
        spec = ChannelSpec(rate=1.0 / dt, range=1e9, bits=0, misalignment=mis)
        _, y = apply_channel(t, x, spec, rng=rng)
        got = np.column_stack([ideal[f"{name}_{a}"] for a in "xyz"])
        np.testing.assert_allclose(got, y, rtol=1e-9, atol=1e-9 * np.abs(y).max())
        assert np.abs(got - x).max() > 1e-3 * np.abs(x).max()   # the rotation acts
    # the LTP output map uses the same rotation
    from ornithopter.sim.flight import flight_rhs_k
    n = 50
    u0 = np.array([0.8, -0.25, 0.0])[: model.n_u]
    X = _flow(SimpleNamespace(params=model.params),
              SimpleNamespace(n_steps=n, period=n * dt, u=u0), model.initial_state(), n)
    Xd = np.array([flight_rhs_k(0.0, x, u0, model.params) for x in X])
    Y0, Y1 = _outputs(X, Xd, _imu(model)), _outputs(X, Xd, _imu(fake))
    tt = dt * np.arange(n + 1)
    for sl, mis in ((slice(0, 3), mis_g), (slice(3, 6), mis_a)):
        spec = ChannelSpec(rate=1.0 / dt, range=1e9, bits=0, misalignment=mis)
        _, y = apply_channel(tt, Y0[:, sl], spec, rng=rng)
        np.testing.assert_allclose(Y1[:, sl], y, rtol=1e-9, atol=1e-9 * np.abs(y).max())
