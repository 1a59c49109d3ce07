"""ZOH discretisation and lifting of LTP models against python-control's c2d, closed-form
delayed ZOH, and direct time-domain simulation with held inputs (solve_ivp)."""

import numpy as np
import pytest
import scipy.linalg as sla
from _linear_cases import random_ltp
from scipy.integrate import solve_ivp

import control
from ornithopter.errors import ModelError
from ornithopter.linear import LinearModel, LTPModel, discretize, floquet
from ornithopter.linear.lifting import PeriodicDiscreteSystem


def _const_ltp(A, B, T=1.0, n_t=8):
    return LTPModel(np.broadcast_to(A, (n_t, *A.shape)), np.broadcast_to(B, (n_t, *B.shape)), T)


def test_lti_zoh_matches_python_control_c2d():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(3, 3))
    B = rng.normal(size=(3, 2))
    d = discretize(_const_ltp(A, B, T=0.4), n_samples=5)
    ref = control.c2d(control.ss(A, B, np.eye(3), 0), 0.08, method="zoh")
    for k in range(5):
        np.testing.assert_allclose(d.A[k], ref.A, atol=1e-12)
        np.testing.assert_allclose(d.B[k], ref.B, atol=1e-12)
    assert d.dt == pytest.approx(0.08) and d.period == pytest.approx(0.4)


def test_lti_zoh_with_fractional_delay_closed_form():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    B = rng.normal(size=(3, 1))
    h, tau = 0.1, 0.03
    d = discretize(_const_ltp(A, B, T=0.5), n_samples=5, delay=tau)
    sysc = control.ss(A, B, np.eye(3), 0)
    G2 = control.c2d(sysc, h - tau, method="zoh").B  # input u_k over [t_k + tau, t_k+1]
    G1 = sla.expm(A * (h - tau)) @ control.c2d(sysc, tau, method="zoh").B
    np.testing.assert_allclose(d.A[0][:3, :3], sla.expm(A * h), atol=1e-12)
    np.testing.assert_allclose(d.A[0][:3, 3:], G1, atol=1e-12)
    np.testing.assert_allclose(d.B[0][:3], G2, atol=1e-12)
    np.testing.assert_allclose(d.B[0][3:], np.eye(1))
    assert d.state_names[-1] == "u_prev:u0" and d.n_plant_states == 3


def _simulate_held(case, x0, u_seq, h, tau):
    """Continuous LTP with u_k applied on [t_k + tau, t_k+1 + tau) (u_-1 = 0 before)."""
    n = x0.size
    x = x0.copy()
    out = [x.copy()]
    u_prev = np.zeros(u_seq.shape[1])
    for k, uk in enumerate(u_seq):
        tk = k * h
        for ta, tb, u in ((tk, tk + tau, u_prev), (tk + tau, tk + h, uk)):
            if tb - ta <= 0:
                continue
            sol = solve_ivp(lambda t, y, u=u: case["A"](t) @ y + case["B"](t) @ u, (ta, tb), x,
                            method="DOP853", rtol=1e-11, atol=1e-12)
            x = sol.y[:, -1]
        out.append(x.copy())
        u_prev = uk
    assert x.size == n
    return np.array(out)


@pytest.mark.parametrize("tau_frac", [0.0, 0.4, 1.0])
def test_ltp_discretisation_matches_simulation_with_held_inputs(tau_frac):
    case = random_ltp()
    ltp = LTPModel.from_functions(case["A"], case["B"], case["T"], 24)
    K = 6
    h = case["T"] / K
    tau = tau_frac * h
    d = discretize(ltp, n_samples=K, delay=tau, steps_per_sample=16)
    rng = np.random.default_rng(11)
    x0 = rng.normal(size=4)
    u = rng.normal(size=(K + 2, 2))  # more than a period: wraps the periodic index
    xs = _simulate_held(case, x0, u, h, tau)
    z = np.concatenate([x0, np.zeros(2)]) if tau > 0 else x0
    for k in range(K + 2):
        z = d.A[k % K] @ z + d.B[k % K] @ u[k]
        np.testing.assert_allclose(z[:4], xs[k + 1], rtol=1e-7, atol=1e-8)


def test_sampled_monodromy_is_the_continuous_one_and_lifting_is_consistent():
    case = random_ltp()
    ltp = LTPModel.from_functions(case["A"], case["B"], case["T"], 24)
    d = discretize(ltp, n_samples=8, steps_per_sample=25)
    M = floquet(ltp, n_steps=200).monodromy
    np.testing.assert_allclose(d.monodromy(), M, atol=1e-10)
    rng = np.random.default_rng(4)
    for start in (0, 3):
        L = d.lifted(start)
        x0 = rng.normal(size=4)
        U = rng.normal(size=(8, 2))
        x = x0.copy()
        X = []
        for j in range(8):
            X.append(x.copy())
            k = (start + j) % 8
            x = d.A[k] @ x + d.B[k] @ U[j]
        np.testing.assert_allclose(L.Phi @ x0 + L.Gamma @ U.ravel(), x, atol=1e-12)
        np.testing.assert_allclose(L.Psi @ x0 + L.G @ U.ravel(), np.concatenate(X), atol=1e-12)


def test_rate_must_be_commensurate_and_inputs_validated():
    case = random_ltp()  # T = 0.25 s
    ltp = LTPModel.from_functions(case["A"], case["B"], case["T"], 16)
    d = discretize(ltp, rate=200.0)
    assert d.n_samples == 50
    with pytest.raises(ModelError, match="Hz"):
        discretize(ltp, rate=210.0)
    with pytest.raises(ModelError):
        discretize(ltp, n_samples=10, rate=40.0)
    with pytest.raises(ModelError):
        discretize(ltp, n_samples=10, delay=0.1)  # more than one sample (0.025 s)
    with pytest.raises(TypeError):
        discretize(ltp, n_samples=10, dealy=0.0)
    lti = LinearModel(np.eye(2) * 0.5, np.ones((2, 1)), dt=0.1)
    p = PeriodicDiscreteSystem.from_lti(lti, 3)
    assert p.n_samples == 3 and np.allclose(p.monodromy(), np.eye(2) * 0.125)
    with pytest.raises(ModelError):
        p.with_feedback(np.ones((3, 1, 3)))
