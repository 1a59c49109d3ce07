"""Controllability / observability: ranks against python-control, Gramians against
quadrature and sums, uncontrollable directions named, periodic tests via the lifting."""

import numpy as np
import pytest
from scipy.integrate import simpson

import control
from ornithopter.errors import ModelError
from ornithopter.linear import (
    LinearModel,
    LTPModel,
    controllability,
    discretize,
    gramian,
    observability,
    periodic_controllability,
    periodic_observability,
)


def _plant():
    # psi is not driven by anything and drives nothing controllable
    names = ("u", "w", "q", "psi")
    A = np.array([[-0.5, 0.2, 0.0, 0.0], [0.1, -2.0, 1.0, 0.0], [0.0, -3.0, -1.5, 0.0],
                  [0.0, 0.0, 0.0, -0.1]])
    B = np.array([[1.0, 0.0], [0.0, 0.3], [0.0, 2.0], [0.0, 0.0]])
    C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    return LinearModel(A, B, C, state_names=names)


def test_uncontrollable_direction_named_and_pbh_mode():
    lti = _plant()
    res = controllability(lti)
    assert res.rank == np.linalg.matrix_rank(control.ctrb(lti.A, lti.B)) == 3
    assert not res.full
    assert res.direction_states == (("psi",),)
    assert res.modes.size == 1 and res.modes[0] == pytest.approx(-0.1)
    assert res.gramian_condition > 1e12  # singular Gramian


def test_unobservable_direction():
    res = observability(_plant())
    assert res.rank == 3 and res.direction_states == (("psi",),)
    assert res.modes[0] == pytest.approx(-0.1)


def test_continuous_gramians_against_quadrature():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 3)) - 2.5 * np.eye(3)
    B = rng.normal(size=(3, 1))
    lti = LinearModel(A, B)
    lam, V = np.linalg.eig(A)
    Vi_B = np.linalg.solve(V, B)

    def quad(t_end):  # Simpson's rule on e^{At} B B^T e^{A^T t}, e^{At} by eigenvectors
        t = np.linspace(0.0, t_end, 6001)
        E = ((V[None] * np.exp(lam[None, :] * t[:, None])[:, None, :]) @ Vi_B).real
        return simpson(E @ np.swapaxes(E, 1, 2), x=t, axis=0)

    np.testing.assert_allclose(gramian(lti), quad(14.0), rtol=1e-7, atol=1e-10)
    W_fin = quad(0.7)
    np.testing.assert_allclose(gramian(lti, horizon=0.7), W_fin, rtol=1e-6, atol=1e-9)
    Wo = gramian(LinearModel(A, B, np.ones((1, 3))), "observability")
    np.testing.assert_allclose(A.T @ Wo + Wo @ A + np.ones((3, 3)), 0.0, atol=1e-10)


def test_discrete_gramian_against_sum_and_unstable_raises():
    A = np.array([[0.9, 0.2], [0.0, 0.5]])
    B = np.array([[0.0], [1.0]])
    lti = LinearModel(A, B, dt=0.1)
    W = sum(np.linalg.matrix_power(A, k) @ B @ B.T @ np.linalg.matrix_power(A, k).T
            for k in range(400))
    np.testing.assert_allclose(gramian(lti), W, rtol=1e-10)
    np.testing.assert_allclose(gramian(lti, horizon=3),
                               sum(np.linalg.matrix_power(A, k) @ B @ B.T
                                   @ np.linalg.matrix_power(A, k).T for k in range(3)))
    with pytest.raises(ModelError, match="spectral radius"):
        gramian(LinearModel(np.eye(2) * 1.1, B, dt=0.1))
    with pytest.raises(ModelError, match="spectral abscissa"):
        gramian(LinearModel(np.eye(2), B))


def _rotating_input(T=0.5):
    w = 2 * np.pi / T
    return LTPModel.from_functions(
        lambda t: np.zeros((2, 2)),
        lambda t: np.array([[np.cos(w * t)], [np.sin(w * t)]]),
        T, 32, C_of_t=lambda t: np.array([[np.cos(w * t), np.sin(w * t)]]),
        D_of_t=lambda t: np.zeros((1, 1)), state_names=("a", "b"),
    )


def test_periodic_input_makes_averaged_uncontrollable_system_controllable():
    ltp = _rotating_input()
    avg = controllability(ltp.averaged(), tol=1e-12)
    assert avg.rank == 0  # the mean input matrix vanishes
    per = periodic_controllability(ltp, n_samples=4)
    assert per.full
    # closed form of the held-input matrices: Gamma_j = int_{t_j}^{t_j+1} B(s) ds
    d = discretize(ltp, n_samples=4)
    w, h = ltp.omega, ltp.period / 4
    for j in range(4):
        t0, t1 = j * h, (j + 1) * h
        G = np.array([np.sin(w * t1) - np.sin(w * t0), np.cos(w * t0) - np.cos(w * t1)]) / w
        np.testing.assert_allclose(d.B[j][:, 0], G, atol=1e-10)
    one = periodic_controllability(ltp, n_samples=1, tol=1e-12)  # input held over the whole period
    assert one.rank == 0


def test_periodic_observability():
    ltp = _rotating_input()
    assert observability(ltp.averaged(), tol=1e-12).rank == 0
    assert periodic_observability(ltp, n_samples=4).full
    assert periodic_observability(discretize(ltp, n_samples=1), tol=1e-12).rank == 1
