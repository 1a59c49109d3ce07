"""Output error: linear adapter, sensitivities, exact recovery, manoeuvres, bounds, Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from ornithopter.errors import IdentificationError
from ornithopter.sysid import (
    LinearStateSpaceModel,
    Manoeuvre,
    NonlinearStateSpaceModel,
    lesq,
    output_error,
)

from .conftest import SP_TRUE, elevator_input, short_period_matrices, simulate_sp

NAMES = ("Z_a", "M_a", "M_q", "M_d")
MODEL = LinearStateSpaceModel(short_period_matrices, 4, 2, names=NAMES)
TRUE = np.array([SP_TRUE["Z_a"], SP_TRUE["M_a"], SP_TRUE["M_q"], SP_TRUE["M_d"]])
SIGMA = np.array([0.003, 0.015])  # measurement noise: alpha [rad], q [rad/s]


def _record(n=400, dt=0.02):
    t = np.arange(n) * dt
    u = elevator_input(t)
    return t, u, simulate_sp(TRUE, t, u)


def test_linear_adapter_matches_independent_simulation():
    t, u, x = _record()
    y = MODEL.simulate(TRUE, Manoeuvre(t, u, x), np.zeros(2))
    np.testing.assert_allclose(y, x, rtol=1e-12, atol=1e-14)
    x0 = np.array([0.05, -0.1])
    np.testing.assert_allclose(MODEL.simulate(TRUE, Manoeuvre(t, u, x), x0),
                               simulate_sp(TRUE, t, u, x0), atol=1e-13)


def test_forward_sensitivities_match_central_differences():
    t, u, x = _record()
    man = Manoeuvre(t, u, x)
    x0 = np.array([0.02, 0.05])
    y, dy, dx0 = MODEL.simulate_sensitivity(TRUE, man, x0)
    np.testing.assert_allclose(y, MODEL.simulate(TRUE, man, x0), atol=1e-14)
    for j in range(4):
        h = 1e-6 * abs(TRUE[j])
        tp, tm = TRUE.copy(), TRUE.copy()
        tp[j] += h
        tm[j] -= h
        fd = (simulate_sp(tp, t, u, x0) - simulate_sp(tm, t, u, x0)) / (2 * h)
        np.testing.assert_allclose(dy[:, :, j], fd, atol=1e-7 * np.max(np.abs(fd)))
    for i in range(2):
        e = np.zeros(2)
        e[i] = 1e-6
        fd = (simulate_sp(TRUE, t, u, x0 + e) - simulate_sp(TRUE, t, u, x0 - e)) / 2e-6
        np.testing.assert_allclose(dx0[:, :, i], fd, atol=1e-7)


@pytest.mark.parametrize("sensitivity", ["model", "central"])
def test_noise_free_recovery(sensitivity):
    t, u, x = _record()
    res = output_error(MODEL, Manoeuvre(t, u, x), TRUE * 1.3, sensitivity=sensitivity)
    np.testing.assert_allclose(res.theta, TRUE, rtol=1e-8)
    assert res.converged and res.iterations < 20
    assert res.names == NAMES
    assert res.n_simulations > res.iterations
    if sensitivity == "central":
        assert res.n_simulations >= 8 * res.iterations  # 2 n_p runs per iteration


def test_plain_callable_model_with_finite_differences():
    t, u, x = _record()

    def model(theta, man, x0):
        return simulate_sp(theta, man.t, man.u[:, 0])

    res = output_error(model, Manoeuvre(t, u, x), TRUE * 0.8, names=NAMES)
    np.testing.assert_allclose(res.theta, TRUE, rtol=1e-7)


def test_several_manoeuvres_with_initial_states_and_biases():
    t, u, _ = _record()
    x0s = [np.array([0.05, -0.2]), np.array([-0.03, 0.1])]
    biases = [np.array([0.01, -0.02]), np.array([-0.005, 0.03])]
    mans = []
    for k, (x0, b) in enumerate(zip(x0s, biases)):
        uk = u if k == 0 else -0.5 * u[::-1]
        mans.append(Manoeuvre(t, uk, simulate_sp(TRUE, t, uk[:, None][:, 0], x0) + b,
                              x0=np.zeros(2), name=f"m{k}"))
    res = output_error(MODEL, mans, TRUE * 1.2, estimate_x0=True, estimate_bias=True)
    np.testing.assert_allclose(res.theta, TRUE, rtol=1e-8)
    for k in range(2):
        np.testing.assert_allclose(res.x0[k], x0s[k], atol=1e-9)
        np.testing.assert_allclose(res.bias[k], biases[k], atol=1e-9)
    assert res.cov.shape == (4 + 2 * 4, 4 + 2 * 4)
    assert "converged" in res.report() and "Theil" in res.report()
    assert np.all(res.fit.r2 > 1 - 1e-12) and np.all(res.fit.theil < 1e-6)


def test_bounds_are_respected():
    t, u, x = _record()
    x = x + SIGMA * np.random.default_rng(5).standard_normal(x.shape)
    lo = np.array([-10.0, -20.0, -2.0, -30.0])  # M_q = -2.5 lies below its bound -2.0
    hi = np.array([0.0, 0.0, 0.0, 0.0])
    res = output_error(MODEL, Manoeuvre(t, u, x), np.array([-1.0, -10.0, -1.5, -10.0]),
                       bounds=(lo, hi))
    assert np.all(res.theta >= lo) and np.all(res.theta <= hi)
    assert res.theta[2] == pytest.approx(-2.0)
    free = output_error(MODEL, Manoeuvre(t, u, x), np.array([-1.0, -10.0, -1.5, -10.0]))
    assert free.theta[2] < -2.0  # the bound was active
    with pytest.raises(IdentificationError):
        output_error(MODEL, Manoeuvre(t, u, x), TRUE, bounds=(lo, hi))  # start outside


def test_errors():
    t, u, x = _record()
    man = Manoeuvre(t, u, x)
    with pytest.raises(IdentificationError):
        output_error(MODEL, [], TRUE)
    with pytest.raises(IdentificationError):
        output_error(MODEL, man, TRUE, noise_cov="tridiagonal")
    with pytest.raises(IdentificationError):
        Manoeuvre(t[::-1], u, x)
    with pytest.raises(TypeError):
        output_error(MODEL, man, TRUE, tolerance=1e-3)

    def dead(theta, m, x0):  # the 4th parameter does not affect the outputs
        return simulate_sp(np.r_[theta[:3], -15.0], m.t, m.u[:, 0])

    with pytest.raises(IdentificationError, match=r"not identifiable|singular"):
        output_error(dead, man, TRUE)


def test_equation_error_and_output_error_agree_on_clean_data():
    # smooth input so that the derivative from a fine record is accurate
    dt = 0.002
    t = np.arange(5000) * dt
    u = 0.05 * np.sin(2 * np.pi * 0.5 * t) + 0.03 * np.sin(2 * np.pi * 1.7 * t + 1.0)
    x = simulate_sp(TRUE, t, u)
    oe = output_error(MODEL, Manoeuvre(t, u, x), TRUE * 1.2)
    # equation error on the q equation: q_dot = M_a alpha + M_q q + M_d de
    qdot = np.gradient(x[:, 1], dt, edge_order=2)
    # held (ZOH) input: the centred difference sees the mean of the two held values
    u_mid = np.r_[u[0], 0.5 * (u[1:] + u[:-1])]
    ee = lesq(np.column_stack([x[:, 0], x[:, 1], u_mid])[1:-1], qdot[1:-1])
    np.testing.assert_allclose(ee.theta, oe.theta[1:], rtol=1e-4)
    np.testing.assert_allclose(oe.theta, TRUE, rtol=1e-8)


def _mc(noise_fn, n_rep, seed):
    t, u, x = _record(n=300, dt=0.02)
    rng = np.random.default_rng(seed)
    est, se, sec = [], [], []
    for _ in range(n_rep):
        z = x + noise_fn(rng, x.shape)
        r = output_error(MODEL, Manoeuvre(t, u, z), TRUE * 1.1)
        est.append(r.theta)
        se.append(r.std_err)
        sec.append(r.std_err_corrected)
    return np.array(est), np.array(se), np.array(sec)




def test_monte_carlo_white_noise_cramer_rao():
    est, se, _ = _mc(lambda rng, shape: SIGMA * rng.standard_normal(shape), 200, 77)
    spread = est.std(axis=0, ddof=1)
    ratio = spread / se.mean(axis=0)
    assert np.all(np.abs(ratio - 1) < 0.25), ratio
    cover = (np.abs(est - TRUE) <= 1.959964 * se).mean(axis=0)
    assert np.all((cover >= 0.88) & (cover <= 0.99)), cover


def test_monte_carlo_coloured_noise_corrected_bounds():
    def noise(rng, shape):
        return lfilter([1.0], [1.0, -0.7], SIGMA * rng.standard_normal(shape), axis=0)

    est, se, sec = _mc(noise, 200, 78)
    spread = est.std(axis=0, ddof=1)
    ratio = spread / sec.mean(axis=0)
    assert np.all(np.abs(ratio - 1) < 0.25), ratio
    cover = (np.abs(est - TRUE) <= 1.959964 * sec).mean(axis=0)
    assert np.all((cover >= 0.88) & (cover <= 0.99)), cover
    assert np.all(spread / se.mean(axis=0) > 1.3)  # the white bound is too optimistic


def test_coloured_middle_equals_direct_double_sum():
    from ornithopter.sysid.oem import _coloured_middle_oe

    rng = np.random.default_rng(0)
    n, ny, nq = 60, 2, 3
    s = rng.standard_normal((n, ny, nq))
    v = rng.standard_normal((n, ny))
    rinv = np.array([[2.0, 0.3], [0.3, 1.0]])
    g = np.einsum("yz,izq->iyq", rinv, s)
    for lag in (None, 5):
        mid = np.zeros((nq, nq))
        for i in range(n):
            for j in range(n):
                k = j - i
                if lag is not None and abs(k) > lag:
                    continue
                c = v[: n - k].T @ v[k:] / n if k >= 0 else (v[: n + k].T @ v[-k:] / n).T
                mid += g[i].T @ c @ g[j]  # Klein & Morelli eq. 6.51 middle term
        for method in ("auto", "lags", "fft"):
            np.testing.assert_allclose(_coloured_middle_oe(s, v, rinv, lag, method),
                                       0.5 * (mid + mid.T), rtol=1e-10, atol=1e-10)


def test_levenberg_fallback_from_an_unstable_start():
    t, u, x = _record()
    z = x + SIGMA * np.random.default_rng(3).standard_normal(x.shape)
    near = output_error(MODEL, Manoeuvre(t, u, z), TRUE * 1.05)
    far = output_error(MODEL, Manoeuvre(t, u, z), np.array([1.0, -1.0, 1.0, -1.0]))
    assert far.converged and far.levenberg_steps > 0
    np.testing.assert_allclose(far.theta, near.theta, rtol=1e-6)
    # the concentrated ML cost never increases over accepted iterates
    assert np.all(np.diff(far.cost_history) <= 1e-9 * np.abs(far.cost_history[:-1]))


def test_nonlinear_adapter_linear_case_matches_exact_discretisation():
    t, u, x = _record()

    def f(tt, xx, uu, th):
        A, B, _, _ = short_period_matrices(th)
        return A @ xx + B @ uu

    def h(tt, xx, uu, th):
        return xx

    nl = NonlinearStateSpaceModel(f, h, 2, 4, substeps=4)
    y = nl.simulate(TRUE, Manoeuvre(t, u, x), np.zeros(2))
    np.testing.assert_allclose(y, x, atol=1e-8 * np.max(np.abs(x)))


def test_nonlinear_pendulum_identification():
    # θ̈ = −ω0² sin θ − c θ̇ + b u ; outputs θ and θ̇
    def f(tt, xx, uu, th):
        w2, c, b = th
        return np.array([xx[1], -w2 * np.sin(xx[0]) - c * xx[1] + b * uu[0]])

    def h(tt, xx, uu, th):
        return xx

    t = np.arange(300) * 0.02
    u = np.sign(np.sin(2 * np.pi * 0.4 * t))
    truth = np.array([9.0, 0.4, 3.0])
    nl = NonlinearStateSpaceModel(f, h, 2, 3, names=("w2", "c", "b"))
    man0 = Manoeuvre(t, u, np.zeros((t.size, 2)), x0=np.array([0.8, 0.0]))
    y = nl.simulate(truth, man0)
    assert np.max(np.abs(y[:, 0])) > 0.5  # large angles: the sine matters
    res = output_error(nl, Manoeuvre(t, u, y, x0=np.array([0.8, 0.0])), truth * 1.2)
    np.testing.assert_allclose(res.theta, truth, rtol=1e-7)
    assert res.names == ("w2", "c", "b")


def test_manoeuvre_from_flight_log():
    from ornithopter.log import FlightLog

    t, u, x = _record()
    log = FlightLog.from_arrays(t, {"elevator": u, "alpha": x[:, 0], "q": x[:, 1]})
    man = Manoeuvre.from_log(log, ["elevator"], ["alpha", "q"], t0=1.0, name="sp")
    assert man.t[0] >= 1.0 and man.y.shape == (man.t.size, 2)
    np.testing.assert_array_equal(man.u[:, 0], u[t >= 1.0])
    with pytest.raises(IdentificationError, match="no channel"):
        Manoeuvre.from_log(log, ["rudder"], ["q"])


def test_full_noise_covariance_is_estimated():
    t, u, x = _record(n=2000, dt=0.005)
    R = np.array([[4e-6, 3e-6], [3e-6, 9e-6]])  # correlated output noise
    L = np.linalg.cholesky(R)
    z = x + np.random.default_rng(9).standard_normal(x.shape) @ L.T
    res = output_error(MODEL, Manoeuvre(t, u, z), TRUE * 1.1, noise_cov="full")
    np.testing.assert_allclose(res.noise_cov, R, rtol=0.1)
    assert np.all(np.abs(res.theta - TRUE) < 4 * res.std_err)
    diag = output_error(MODEL, Manoeuvre(t, u, z), TRUE * 1.1)
    assert diag.noise_cov[0, 1] == 0.0


class _RoughSensitivities:
    """The exact linear model whose simulate_sensitivity carries an error outside the span
    of the true sensitivities (so the Gauss–Newton fixed point moves), and whose
    refined_sensitivity is exact."""

    def __init__(self, rough: float):
        self.rough = rough
        self.names = NAMES
        self.refined_calls = 0

    def simulate(self, theta, man, x0=None):
        return MODEL.simulate(theta, man, x0)

    def simulate_sensitivity(self, theta, man, x0=None):
        y, dy, dx0 = MODEL.simulate_sensitivity(theta, man, x0)
        wobble = np.sin(np.outer(man.t, 3.0 + np.arange(dy.shape[2])))  # (N, n_p)
        dy = dy + self.rough * np.max(np.abs(dy), axis=0)[None] * wobble[:, None, :]
        return y, dy, dx0

    def refined_sensitivity(self, theta, man, x0=None):
        self.refined_calls += 1
        return MODEL.simulate_sensitivity(theta, man, x0)


def test_each_iteration_costs_one_pass_and_the_last_step_one_plain_run():
    # exact sensitivities, no damping: each accepted trial run is the next iteration's
    # sensitivity pass (the start is one pass too), and the step predicted to be the last
    # is checked by a plain run, so runs = iterations + 1
    t, u, x = _record()
    man = Manoeuvre(t, u, x + SIGMA * np.random.default_rng(3).standard_normal(x.shape))
    res = output_error(MODEL, man, TRUE * 1.2)
    assert res.converged and res.levenberg_steps == 0
    assert res.n_simulations == res.iterations + 1
    fd = output_error(MODEL, man, TRUE * 1.2, sensitivity="central")
    np.testing.assert_allclose(fd.theta, res.theta, rtol=1e-6)


class _Ladder(_RoughSensitivities):
    """Rough sensitivities, exact refined ones, and much rougher coarse ones (5 %)."""

    def __init__(self):
        super().__init__(1e-3)
        self.coarse_calls = 0
        self._very = _RoughSensitivities(5e-2)

    def coarse_sensitivity(self, theta, man, x0=None):
        self.coarse_calls += 1
        return self._very.simulate_sensitivity(theta, man, x0)


def test_coarse_sensitivities_serve_only_far_from_the_minimum():
    t, u, x = _record()
    man = Manoeuvre(t, u, x + SIGMA * np.random.default_rng(7).standard_normal(x.shape))
    exact = output_error(MODEL, man, TRUE * 1.2)
    lad = _Ladder()
    res = output_error(lad, man, TRUE * 1.2)
    assert res.converged and lad.coarse_calls >= 1 and lad.refined_calls >= 1
    # the estimate and its bounds are those of exact sensitivities (to the contraction of
    # the refined steps, as in the test below): the coarse ones only steered the first
    # steps, whose offset of their fixed point would be ~50 times the rough ones'
    ref = output_error(_RoughSensitivities(1e-3), man, TRUE * 1.2)
    err = np.max(np.abs(res.theta - exact.theta) / exact.std_err)
    err_ref = np.max(np.abs(ref.theta - exact.theta) / exact.std_err)
    assert err < 1e-3 and err < 3 * err_ref, (err, err_ref)
    np.testing.assert_allclose(res.std_err, exact.std_err, rtol=1e-3)
    off = _Ladder()
    output_error(off, man, TRUE * 1.2, coarse_tol=None)
    assert off.coarse_calls == 0


def test_refined_final_step_removes_the_fixed_point_error_of_rough_sensitivities():
    t, u, x = _record()
    rng = np.random.default_rng(7)
    man = Manoeuvre(t, u, x + SIGMA * rng.standard_normal(x.shape))
    exact = output_error(MODEL, man, TRUE * 1.2)
    rough = _RoughSensitivities(1e-3)
    plain = output_error(rough, man, TRUE * 1.2, refine=False)
    assert rough.refined_calls == 0
    refined = output_error(rough, man, TRUE * 1.2)
    assert rough.refined_calls >= 1
    assert plain.converged and refined.converged and exact.converged
    off = np.max(np.abs(plain.theta - exact.theta) / exact.std_err)
    fixed = np.max(np.abs(refined.theta - exact.theta) / exact.std_err)
    assert off > 1e-5  # the rough sensitivities really move the estimate
    # one Gauss–Newton step contracts the distance by the iteration's linear rate (about
    # 1/130 here; nonzero residuals make Gauss–Newton converge linearly)
    assert fixed < 0.05 * off, (off, fixed)
    # the last passes are refined ones instead of rough ones: little extra work
    assert refined.n_simulations <= plain.n_simulations + 2
    # statistics from the refined sensitivities one (small) step back
    np.testing.assert_allclose(refined.std_err, exact.std_err, rtol=1e-3)
