"""Floquet analysis against independent oracles: closed forms, Mathieu's stability chart
(scipy's characteristic values), Liouville's formula, solve_ivp, convergence order."""

import warnings

import numpy as np
import pytest
import scipy.linalg as sla
from _linear_cases import mathieu, mathieu_vec, random_ltp
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.special import mathieu_a, mathieu_b

from ornithopter.errors import ModelError, OrnithopterWarning
from ornithopter.linear import (
    LTPModel,
    floquet,
    floquet_lyapunov,
    floquet_multipliers,
    monodromy,
    transition_matrix,
)


def test_constant_A_gives_exp_lambda_T():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(5, 5))
    T = 0.7
    M = monodromy(lambda t: A, T, 7)
    np.testing.assert_allclose(M, sla.expm(A * T), rtol=1e-11, atol=1e-11)
    mu = floquet_multipliers(lambda t: A, T, 7)
    expected = np.exp(np.linalg.eigvals(A) * T)
    np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(expected), rtol=1e-10)


@pytest.mark.parametrize("q", [0.5, 1.0, 2.0])
def test_mathieu_inside_and_outside_tongues(q):
    # boundaries a0 < b1 < a1 < b2 < a2 from scipy's Mathieu characteristic values
    a0, b1, a1, b2, a2 = (mathieu_a(0, q), mathieu_b(1, q), mathieu_a(1, q),
                          mathieu_b(2, q), mathieu_a(2, q))
    stable = [(a0 + b1) / 2, (a1 + b2) / 2]
    unstable = [a0 - 0.3, (b1 + a1) / 2, (b2 + a2) / 2]
    for a in stable:
        mu = floquet_multipliers(mathieu_vec(a, q), np.pi, 200, vectorized=True)
        np.testing.assert_allclose(np.abs(mu), 1.0, atol=1e-8)
    for a in unstable:
        mu = floquet_multipliers(mathieu_vec(a, q), np.pi, 200, vectorized=True)
        assert np.max(np.abs(mu)) > 1.0 + 1e-3


def test_mathieu_boundaries_match_characteristic_values():
    """Bisect |tr M| = 2 and compare with scipy's a_0, b_1, a_1 at q = 1."""
    q = 1.0

    def trace(a):
        M = monodromy(mathieu_vec(a, q), np.pi, 200, method="magnus6", vectorized=True)
        return np.trace(M)

    a0 = brentq(lambda a: trace(a) - 2.0, -1.0, -0.3, xtol=1e-12)  # period pi: mu = +1
    b1 = brentq(lambda a: trace(a) + 2.0, -0.3, 0.8, xtol=1e-12)  # period 2 pi: mu = -1
    a1 = brentq(lambda a: trace(a) + 2.0, 1.2, 2.5, xtol=1e-12)
    assert a0 == pytest.approx(mathieu_a(0, q), abs=1e-7)
    assert b1 == pytest.approx(mathieu_b(1, q), abs=1e-7)
    assert a1 == pytest.approx(mathieu_a(1, q), abs=1e-7)


def test_liouville_determinant():
    case = random_ltp()
    T = case["T"]
    M = monodromy(case["A"], T, 100)
    # integral of tr A(t) over a period: only the mean survives
    expected = np.exp(T * np.trace(case["A0"]))
    assert np.linalg.det(M) == pytest.approx(expected, rel=1e-9)


def test_multipliers_independent_of_start_phase():
    case = random_ltp()
    T = case["T"]
    mu0 = floquet_multipliers(case["A"], T, 200)
    for t0 in (0.13 * T, 0.71 * T):
        mu = floquet_multipliers(case["A"], T, 200, t0=t0)
        np.testing.assert_allclose(np.sort_complex(mu), np.sort_complex(mu0), rtol=1e-9)


@pytest.mark.parametrize("method,order", [("magnus2", 2), ("magnus4", 4), ("magnus6", 6)])
def test_convergence_order(method, order):
    A = mathieu_vec(1.3, 1.0)
    ref = monodromy(A, np.pi, 3000, method="magnus6", vectorized=True)
    errs = [
        np.max(np.abs(monodromy(A, np.pi, n, method=method, vectorized=True) - ref))
        for n in (20, 40, 80)
    ]
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(rates - order) < 0.4), rates


def test_transition_matrix_matches_solve_ivp():
    case = random_ltp()
    A = case["A"]
    n = 4
    t1 = 0.6 * case["T"]

    def rhs(t, y):
        return (A(t) @ y.reshape(n, n)).ravel()

    sol = solve_ivp(rhs, (0.0, t1), np.eye(n).ravel(), method="DOP853", rtol=1e-12, atol=1e-13)
    phi_ivp = sol.y[:, -1].reshape(n, n)
    np.testing.assert_allclose(transition_matrix(A, 0.0, t1, 200), phi_ivp, atol=1e-9)


def test_ltp_model_matches_the_callable_it_samples():
    case = random_ltp()
    ltp = LTPModel.from_functions(case["A"], case["B"], case["T"], 32)
    res = floquet(ltp, n_steps=200)
    mu = floquet_multipliers(case["A"], case["T"], 200)
    np.testing.assert_allclose(res.multipliers, mu, rtol=1e-10)
    # transitions are Phi(t_k, 0): the last is the monodromy, the first the identity
    np.testing.assert_allclose(res.transitions[0], np.eye(4))
    np.testing.assert_allclose(res.transitions[-1], res.monodromy)
    np.testing.assert_allclose(np.exp(res.exponents * case["T"]), res.multipliers, rtol=1e-12)
    assert np.all(np.abs(res.exponents.imag) <= np.pi / case["T"] + 1e-12)


def test_floquet_lyapunov_reduces_to_constant_system():
    case = random_ltp()
    T = case["T"]
    n_steps = 800
    res = floquet(case["A"], period=T, n_steps=n_steps)
    fl = res.lyapunov()
    assert fl.real and fl.factor_period == pytest.approx(T)
    np.testing.assert_allclose(fl.P[0], np.eye(4), atol=1e-12)
    np.testing.assert_allclose(fl.P[-1], np.eye(4), atol=1e-8)
    # P' = A P - P R (central differences on the grid, an independent check of the factor)
    h = T / n_steps
    dP = (fl.P[2:] - fl.P[:-2]) / (2 * h)
    Ak = np.stack([case["A"](t) for t in fl.times[1:-1]])
    resid = dP - (Ak @ fl.P[1:-1] - fl.P[1:-1] @ fl.R)
    assert np.max(np.abs(resid)) < 1e-3 * np.max(np.abs(dP))


def test_floquet_lyapunov_needs_2T_for_negative_multiplier():
    # inside the first tongue (b1 < a < a1) the multipliers are real and negative
    res = floquet(mathieu(1.0, 1.0), period=np.pi, n_steps=400)
    assert np.all(np.abs(res.multipliers.imag) < 1e-9) and np.all(res.multipliers.real < 0)
    fl = floquet_lyapunov(res)
    assert fl.real and np.isrealobj(fl.R)
    assert fl.factor_period == pytest.approx(2 * np.pi)
    np.testing.assert_allclose(sla.expm(fl.R * 2 * np.pi), res.monodromy @ res.monodromy,
                               rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(fl.P[-1], np.eye(2), atol=1e-7)
    # with real=False the principal complex logarithm keeps period T
    flc = floquet_lyapunov(res, real=False)
    assert flc.factor_period == pytest.approx(np.pi) and not flc.real


def _vehicle_like():
    """States (x, y, psi, v, w): x' = w, y' = V psi + v, psi' = 0, v, w damped periodic."""
    T = 0.3
    w0 = 2 * np.pi / T

    def A(t):
        a = np.zeros((5, 5))
        a[0, 4] = 1.0
        a[1, 2] = 5.0
        a[1, 3] = 1.0
        a[3, 3] = -2.0 + np.cos(w0 * t)
        a[4, 4] = -1.0 + 0.5 * np.sin(w0 * t)
        a[3, 4] = 0.3 * np.sin(w0 * t)
        return a

    return A, T


def test_neutral_multipliers_identified_and_excluded():
    A, T = _vehicle_like()
    names = ("x", "y", "psi", "v", "w")
    ltp = LTPModel.from_functions(A, lambda t: np.zeros((5, 1)), T, 64, state_names=names)
    plain = floquet(ltp)
    assert plain.spectral_radius == pytest.approx(1.0, abs=1e-9)
    res = floquet(ltp, neutral={"north": "x", "east": "y", "heading": "psi"})
    by = {nm.name: nm for nm in res.neutral}
    assert set(by) == {"north", "east", "heading"}
    assert by["north"].chain_length == 1 and by["east"].chain_length == 1
    assert by["heading"].chain_length == 2  # heading feeds the east position (Jordan chain)
    for nm in res.neutral:
        assert abs(nm.multiplier - 1.0) < 1e-6
    assert res.stable and res.spectral_radius < 1.0
    expected = max(np.exp(-2 * T), np.exp(-1 * T))
    assert res.spectral_radius == pytest.approx(expected, rel=1e-6)


def test_non_neutral_direction_warns():
    A, T = _vehicle_like()
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        res = floquet(A, period=T, n_steps=50, neutral={"bad": np.array([0, 0, 0, 1.0, 0])})
    assert any(issubclass(w.category, OrnithopterWarning) and "not neutral" in str(w.message)
               for w in rec)
    assert res.neutral == ()


def test_vectorized_equals_pointwise():
    M1 = monodromy(mathieu(0.7, 0.4), np.pi, 30)
    M2 = monodromy(mathieu_vec(0.7, 0.4), np.pi, 30, vectorized=True)
    np.testing.assert_allclose(M1, M2, rtol=1e-14, atol=1e-14)


def test_validation():
    A = mathieu(1.0, 1.0)
    with pytest.raises(ModelError):
        monodromy(A, -1.0, 10)
    with pytest.raises(ModelError):
        monodromy(A, np.pi, 0)
    with pytest.raises(ModelError):
        monodromy(A, np.pi, 10, method="rk45")
    with pytest.raises(TypeError):
        monodromy(A, np.pi, 10, mehtod="magnus4")
    with pytest.raises(ModelError):
        floquet(A)  # a callable needs its period
    with pytest.raises(ModelError):
        floquet_multipliers(lambda t: np.ones((2, 3)), 1.0, 4)


def test_expm_batch_matches_scipy():
    from ornithopter.linear.floquet_analysis import expm_batch

    rng = np.random.default_rng(8)
    X = rng.normal(size=(30, 6, 6)) * np.logspace(-3, 1.5, 30)[:, None, None]
    ref = np.stack([sla.expm(x) for x in X])
    got = expm_batch(X)
    rel = np.max(np.abs(got - ref), axis=(1, 2)) / np.max(np.abs(ref), axis=(1, 2))
    assert np.all(rel < 1e-10)  # both carry rounding of order cond(exp) * eps
    np.testing.assert_allclose(expm_batch(np.zeros((2, 2))), np.eye(2))


def test_exponents_approach_averaged_eigenvalues_for_fast_periods():
    """Averaging: for A(t) = A0 + A1 cos(w t) the exponents tend to eig(A0) as w grows (the
    i w ambiguity removed by the principal-branch pairing)."""
    rng = np.random.default_rng(12)
    A0 = rng.normal(size=(3, 3)) - np.eye(3)
    A1 = 2.0 * rng.normal(size=(3, 3))
    gaps = []
    for w in (20.0, 80.0, 320.0):
        T = 2 * np.pi / w
        ltp = LTPModel.from_functions(lambda t, w=w: A0 + A1 * np.cos(w * t),
                                      lambda t: np.zeros((3, 1)), T, 16)
        res = floquet(ltp, n_steps=200, method="magnus6")
        cmp = res.compare_with_averaged(ltp.averaged())
        np.testing.assert_allclose(np.sort_complex(cmp.averaged_raw),
                                   np.sort_complex(np.linalg.eigvals(A0)), atol=1e-12)
        gaps.append(cmp.max_difference)
    assert gaps[0] > gaps[1] > gaps[2]
    # w grows 4x per step: the gap must fall at least like 1/w (for a single cosine the
    # O(1/w) term cancels, [A1, A1] = 0, and it falls like 1/w^2: ratio ~16)
    assert gaps[0] / gaps[1] > 3.5 and gaps[1] / gaps[2] > 3.5


def test_error_estimate_tracks_true_error_and_warns():
    from ornithopter.errors import ConvergenceWarning

    A = mathieu_vec(1.3, 1.0)
    ref = monodromy(A, np.pi, 3000, method="magnus6", vectorized=True)
    for n in (40, 160):
        res = floquet(A, period=np.pi, n_steps=n, vectorized=True, error_tol=1.0)
        true = np.max(np.abs(res.monodromy - ref)) / np.max(np.abs(res.monodromy))
        assert 0.3 * true < res.error_estimate < 3.0 * true
    with pytest.warns(ConvergenceWarning, match="error estimate"):
        floquet(A, period=np.pi, n_steps=8, vectorized=True)
