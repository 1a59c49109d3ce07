"""Periodic LQR: lifted DARE vs backward Riccati iteration, the LTI limit (python-control
dlqr), stabilisation of an unstable Mathieu plant checked by continuous-time simulation,
LQ costs by periodic Lyapunov vs Riccati, the delayed avionics-rate controller."""

import numpy as np
import pytest
from _control_cases import mathieu_plant, random_plant
from scipy.integrate import solve_ivp

import control
from ornithopter.control import (
    closed_loop_multipliers,
    compare_designs,
    discrete_controller,
    lqr,
    periodic_lq_cost,
    periodic_lqr,
    periodic_riccati_residual,
)
from ornithopter.errors import ModelError
from ornithopter.linear import LinearModel, discretize, floquet
from ornithopter.linear.lifting import PeriodicDiscreteSystem


def test_lti_plant_recovers_dlqr():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 3)) * 0.5 + 0.2 * np.eye(3)
    B = rng.normal(size=(3, 2))
    plant = PeriodicDiscreteSystem.from_lti(LinearModel(A, B, dt=0.02), 5)
    Q, R = np.diag([1.0, 2.0, 0.5]), np.diag([1.0, 3.0])
    Kd, Pd, _ = control.dlqr(A, B, Q, R)
    for method in ("riccati", "lifted"):
        res = periodic_lqr(plant, Q, R, method=method)
        for k in range(5):
            np.testing.assert_allclose(res.gains[k], Kd, rtol=1e-7, atol=1e-9)
            np.testing.assert_allclose(res.P[k], Pd, rtol=1e-7, atol=1e-9)


def test_lifted_and_iterated_riccati_agree_on_ltp():
    plant = discretize(random_plant(), n_samples=8)
    Q, R = np.eye(4), 0.1 * np.eye(2)
    a = periodic_lqr(plant, Q, R, method="riccati")
    b = periodic_lqr(plant, Q, R, method="lifted")
    np.testing.assert_allclose(a.P, b.P, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(a.gains, b.gains, rtol=1e-7, atol=1e-8)
    assert a.residual < 1e-10 and b.residual < 1e-8
    assert a.stable and b.stable
    # the gains vary over the period (a genuinely periodic design)
    assert np.max(np.abs(a.gains - a.gains.mean(axis=0))) > 1e-2
    assert periodic_riccati_residual(plant, a.P * 1.01, Q, R) > 1e-3


def _simulate_zoh(ltp, gains, h, x0, periods):
    """Continuous plant, sampled state feedback u_k = -K_k x(t_k), ZOH."""
    K = gains.shape[0]
    x = x0.copy()
    for k in range(K * periods):
        u = -gains[k % K] @ x
        sol = solve_ivp(lambda t, y, u=u: ltp.A_at(t) @ y + ltp.B_at(t) @ u, (k * h, (k + 1) * h),
                        x, method="DOP853", rtol=1e-10, atol=1e-12)
        x = sol.y[:, -1]
    return x


def test_periodic_lqr_stabilises_unstable_mathieu_plant():
    ltp = mathieu_plant()
    assert floquet(ltp).spectral_radius > 1.5  # open loop: inside the first tongue
    K = 12
    plant = discretize(ltp, n_samples=K)
    res = periodic_lqr(plant, np.eye(2), 1.0)
    assert res.stable and res.spectral_radius < 0.5
    # independent check: simulate the continuous plant with the sampled feedback
    x0 = np.array([1.0, 0.0])
    x = _simulate_zoh(ltp, res.gains, np.pi / K, x0, periods=3)
    M = np.eye(2)
    for k in range(K):
        M = (plant.A[k] - plant.B[k] @ res.gains[k]) @ M
    np.testing.assert_allclose(x, np.linalg.matrix_power(M, 3) @ x0, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(np.sort(np.abs(np.linalg.eigvals(M))),
                               np.sort(np.abs(res.closed_loop_multipliers)), rtol=1e-10)


def test_periodic_lq_cost_equals_riccati_and_beats_averaged_design():
    ltp = random_plant()
    K = 10
    plant = discretize(ltp, n_samples=K)
    Q, R = np.eye(4), 0.1 * np.eye(2)
    res = periodic_lqr(plant, Q, R)
    cost = periodic_lq_cost(plant, res.gains, Q, R)
    np.testing.assert_allclose(cost, res.P, rtol=1e-8, atol=1e-8)
    avg = lqr(ltp.averaged(), Q / plant.dt, R / plant.dt)
    cmp = compare_designs(plant, {"averaged LQR": avg, "periodic LQR": res}, Q, R)
    by = {c.name: c for c in cmp}
    assert by["periodic LQR"].cost == pytest.approx(np.trace(res.P[0]))
    assert by["periodic LQR"].cost <= by["averaged LQR"].cost + 1e-9


def test_continuous_closed_loop_multipliers_of_ltp():
    ltp = mathieu_plant(a=0.3, q=0.2)
    G = np.array([[2.0, 1.5]])
    mu = closed_loop_multipliers(ltp, G, n_steps=400)
    # second derivation: the closed-loop monodromy by solve_ivp
    def rhs(t, y):
        return ((ltp.A_at(t) - ltp.B_at(t) @ G) @ y.reshape(2, 2)).ravel()
    sol = solve_ivp(rhs, (0, np.pi), np.eye(2).ravel(), method="DOP853", rtol=1e-11, atol=1e-12)
    ref = np.linalg.eigvals(sol.y[:, -1].reshape(2, 2))
    np.testing.assert_allclose(np.sort(np.abs(mu)), np.sort(np.abs(ref)), rtol=1e-8)


def test_delayed_controller_at_avionics_rate():
    ltp = mathieu_plant()  # T = pi s
    K = 20
    rate = K / np.pi
    h = np.pi / K
    tau = 0.6 * h
    ctl = discrete_controller(ltp, np.eye(2), 1.0, rate=rate, delay=tau)
    assert ctl.stable and ctl.n_samples == K and ctl.gains.shape == (K, 1, 3)
    # simulate: sample x_k, u_k = command(k, x_k, u_{k-1}) applied at t_k + tau
    x = np.array([1.0, -0.5])
    u_prev = np.zeros(1)
    z = np.concatenate([x, u_prev])
    for k in range(2 * K):
        u = ctl.command(k, x, u_prev)
        for ta, tb, uu in ((k * h, k * h + tau, u_prev), (k * h + tau, (k + 1) * h, u)):
            sol = solve_ivp(lambda t, y, uu=uu: ltp.A_at(t) @ y + ltp.B_at(t) @ uu, (ta, tb), x,
                            method="DOP853", rtol=1e-10, atol=1e-12)
            x = sol.y[:, -1]
        u_prev = u
        z = (ctl.plant.A[k % K] - ctl.plant.B[k % K] @ ctl.gains[k % K]) @ z
        np.testing.assert_allclose(x, z[:2], rtol=1e-6, atol=1e-9)
    # designing for the delay is never worse than ignoring it (optimality on the same plant)
    naive = discrete_controller(ltp, np.eye(2), 1.0, rate=rate, delay=tau,
                                account_for_delay=False)
    assert np.trace(ctl.cost[0]) <= np.trace(naive.cost[0]) + 1e-9
    np.testing.assert_array_equal(ctl.gain_at_phase(3.5 / K), ctl.gains[3])
    np.testing.assert_array_equal(ctl.gain_at_phase(1.0 + 0.5 / K), ctl.gains[0])
    sat = discrete_controller(ltp, np.eye(2), 1.0, rate=rate, delay=tau, u_min=-0.1, u_max=0.1)
    assert np.all(np.abs(sat.command(0, np.array([50.0, 50.0]))) <= 0.1)


def test_validation():
    plant = discretize(mathieu_plant(), n_samples=4)
    with pytest.raises(ModelError):
        periodic_lqr(plant, np.eye(3), 1.0)
    with pytest.raises(ModelError):
        periodic_lqr(plant, np.eye(2), 1.0, method="newton")
    with pytest.raises(ModelError):
        periodic_lqr(mathieu_plant(), np.eye(2), 1.0)
    with pytest.raises(TypeError):
        periodic_lqr(plant, np.eye(2), 1.0, tolerance=1e-3)
    with pytest.raises(ModelError):
        periodic_lqr(plant, np.eye(2)[None].repeat(3, axis=0), 1.0)
