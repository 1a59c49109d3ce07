"""Harmonic state space: its eigenvalues converge to the Floquet exponents (mod i w), its
transfer function solves the ODE in the time domain, and the LTI limit is C (sI - A)^-1 B."""

import numpy as np
import pytest
from _linear_cases import mathieu, random_ltp

from ornithopter.errors import ModelError
from ornithopter.linear import LinearModel, LTPModel, floquet, harmonic_state_space


def _hss_multiplier_error(ltp, res, N):
    hm = harmonic_state_space(ltp, N)
    lam = hm.floquet_exponents()
    mu_h = np.exp(lam * ltp.period)  # exp(lambda T) is blind to the i w ambiguity
    mu = res.multipliers
    # match each Floquet multiplier to the nearest HSS estimate
    return max(np.min(np.abs(mu_h - m)) for m in mu)


@pytest.mark.parametrize("a,q", [(-0.3, 1.0), (1.0, 1.0), (2.5, 0.6)])
def test_mathieu_hss_converges_to_floquet(a, q):
    ltp = LTPModel.from_functions(mathieu(a, q), lambda t: np.array([[0.0], [1.0]]), np.pi, 16)
    res = floquet(ltp, n_steps=400, method="magnus6")
    errs = [_hss_multiplier_error(ltp, res, N) for N in (1, 3, 6)]
    assert errs[1] < errs[0] and errs[2] < errs[1]
    assert errs[2] < 1e-6


def test_random_ltp_hss_converges_to_floquet():
    case = random_ltp()
    ltp = LTPModel.from_functions(case["A"], case["B"], case["T"], 24)
    res = floquet(ltp, n_steps=400, method="magnus6")
    errs = [_hss_multiplier_error(ltp, res, N) for N in (0, 2, 5)]
    assert errs[2] < errs[1] < errs[0]
    assert errs[2] < 1e-8


def test_hss_central_exponents_on_principal_strip():
    case = random_ltp()
    ltp = LTPModel.from_functions(case["A"], case["B"], case["T"], 24)
    lam = harmonic_state_space(ltp, 4).floquet_exponents()
    assert lam.shape == (4,)
    assert np.all(np.abs(lam.imag) <= ltp.omega / 2 + 1e-9)


def test_lti_limit_is_the_ordinary_transfer_function():
    rng = np.random.default_rng(5)
    A = rng.normal(size=(3, 3)) - 2 * np.eye(3)
    B = rng.normal(size=(3, 2))
    C = rng.normal(size=(1, 3))
    ltp = LTPModel(np.broadcast_to(A, (8, 3, 3)), np.broadcast_to(B, (8, 3, 2)), 0.5,
                   np.broadcast_to(C, (8, 1, 3)))
    hm = harmonic_state_space(ltp, 2)
    s = 0.3 + 2.0j
    G = hm.transfer(s)
    np.testing.assert_allclose(hm.block(G, 0, 0), C @ np.linalg.solve(s * np.eye(3) - A, B),
                               atol=1e-12)
    assert np.max(np.abs(hm.block(G, 1, 0))) < 1e-12  # no harmonic coupling
    lti = LinearModel(A, B, C)
    w = 2 * np.pi / 0.5
    expected = np.concatenate([np.linalg.eigvals(A) + 1j * k * w for k in range(-2, 3)])
    ev = hm.eigenvalues
    assert max(np.min(np.abs(ev - e)) for e in expected) < 1e-10
    assert max(np.min(np.abs(expected - e)) for e in ev) < 1e-10
    assert lti.n_states == 3


def test_htf_response_solves_the_ode():
    """The EMP steady state x(t) = sum_n x_n e^{(s + i n w) t} from the HSS satisfies
    x' = A(t) x + B(t) u with u = e^{s t} (checked pointwise in time)."""
    case = random_ltp()
    ltp = LTPModel.from_functions(case["A"], case["B"], case["T"], 32)
    N = 12
    hm = harmonic_state_space(ltp, N)
    s = 1j * 3.7
    U = np.zeros((2 * N + 1) * 2, dtype=complex)
    U[N * 2 + 0] = 1.0  # input 0 at harmonic 0
    X = np.linalg.solve(s * np.eye(hm.A.shape[0]) - hm.A, hm.B @ U).reshape(2 * N + 1, 4)
    w = ltp.omega
    k = np.arange(-N, N + 1)
    for t in (0.01, 0.07, 0.19):
        e = np.exp((s + 1j * k * w) * t)
        x = e @ X
        xdot = (e * (s + 1j * k * w)) @ X
        u = np.array([np.exp(s * t), 0.0])
        resid = xdot - case["A"](t) @ x - case["B"](t) @ u
        assert np.max(np.abs(resid)) < 1e-8 * max(1.0, np.max(np.abs(xdot)))


def test_validation():
    case = random_ltp()
    ltp = LTPModel.from_functions(case["A"], case["B"], case["T"], 8)
    with pytest.raises(ModelError):
        harmonic_state_space(ltp, -1)
    with pytest.raises(ModelError):
        harmonic_state_space(case["A"], 2)
    hm = harmonic_state_space(ltp, 1)
    with pytest.raises(ModelError):
        hm.block(hm.transfer(1.0), 2, 0)
