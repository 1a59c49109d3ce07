"""LQR on LTI models: Riccati residual, scipy's CARE/DARE as peers, LQ cost by Lyapunov,
optimality, and Kalman's LQR margins (phase margin >= 60 deg, infinite gain margin)."""

import numpy as np
import pytest
import scipy.linalg as sla

from ornithopter.control import dlqr, loop_margins, lq_cost, lqr
from ornithopter.errors import ConvergenceError, ModelError
from ornithopter.linear import LinearModel, LTPModel


def _lti(seed=0, n=4, m=2):
    rng = np.random.default_rng(seed)
    return LinearModel(rng.normal(size=(n, n)), rng.normal(size=(n, m)),
                       state_names=("u", "w", "q", "theta")[:n])


def test_lqr_matches_care_and_has_small_residual():
    lti = _lti()
    Q = np.diag([1.0, 2.0, 3.0, 0.5])
    R = np.diag([0.7, 1.3])
    res = lqr(lti, Q, R)
    P = sla.solve_continuous_are(lti.A, lti.B, Q, R)
    np.testing.assert_allclose(res.P, P, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(res.K, np.linalg.solve(R, lti.B.T @ P), rtol=1e-8, atol=1e-10)
    assert res.residual < 1e-10
    assert np.all(res.closed_loop_eigenvalues.real < 0)
    assert res.state_names == lti.state_names


def test_lq_cost_of_lqr_gain_is_riccati_solution_and_minimal():
    lti = _lti(1)
    Q, R = np.eye(4), np.eye(2)
    res = lqr(lti, Q, R)
    np.testing.assert_allclose(lq_cost(lti, res.K, Q, R), res.P, rtol=1e-8, atol=1e-10)
    rng = np.random.default_rng(2)
    for _ in range(5):
        Kp = res.K + 0.05 * rng.normal(size=res.K.shape)
        Pp = lq_cost(lti, Kp, Q, R)
        assert np.all(np.linalg.eigvalsh(Pp - res.P) >= -1e-10)  # P_opt <= P_any
    assert np.all(np.isinf(lq_cost(lti, np.zeros((2, 4)), Q, R))) == (
        np.max(np.linalg.eigvals(lti.A).real) >= 0
    )


def test_dlqr_matches_dare():
    lti = _lti(3)
    d = LinearModel(sla.expm(lti.A * 0.05), lti.B * 0.05, dt=0.05)
    Q, R = np.eye(4), 2.0
    res = dlqr(d, Q, R)
    P = sla.solve_discrete_are(d.A, d.B, Q, 2.0 * np.eye(2))
    np.testing.assert_allclose(res.P, P, rtol=1e-8, atol=1e-10)
    assert res.residual < 1e-10 and np.all(np.abs(res.closed_loop_eigenvalues) < 1)
    np.testing.assert_allclose(lq_cost(d, res.K, Q, R), P, rtol=1e-8, atol=1e-10)


def test_single_input_lqr_margins():
    rng = np.random.default_rng(4)
    for _ in range(3):
        lti = LinearModel(rng.normal(size=(3, 3)), rng.normal(size=(3, 1)))
        res = lqr(lti, np.eye(3), 0.5)
        (mg,) = loop_margins(lti, res)
        assert mg.phase_margin >= 60.0 - 1e-6
        # gain may rise without bound and fall to 1/2 (a margin reported below 1 is the
        # downward one of an open-loop unstable plant)
        assert np.isinf(mg.gain_margin) or mg.gain_margin > 1e6 or mg.gain_margin <= 0.5
        # Kalman's return-difference inequality |1 + L(iw)| >= 1
        w = np.logspace(-3, 3, 400)
        L = np.array([(res.K @ np.linalg.solve(1j * x * np.eye(3) - lti.A, lti.B))[0, 0]
                      for x in w])
        assert np.min(np.abs(1 + L)) >= 1 - 1e-9


def test_margins_of_a_known_loop():
    # L(s) = k / (s (s + 1)) as x = (y, y'), u = -k y: PM = atan(1 / wc) with wc^2 sqrt(...)
    k = 4.0
    lti = LinearModel(np.array([[0.0, 1.0], [0.0, -1.0]]), np.array([[0.0], [1.0]]))
    (mg,) = loop_margins(lti, np.array([[k, 0.0]]))
    wc = np.sqrt((-1 + np.sqrt(1 + 4 * k**2)) / 2)  # |L(i wc)| = 1
    assert mg.gain_crossover == pytest.approx(wc, rel=1e-6)
    assert mg.phase_margin == pytest.approx(np.degrees(np.arctan2(1.0, wc)), rel=1e-6)


def test_validation():
    lti = _lti()
    with pytest.raises(ModelError):
        lqr(lti, np.eye(3), np.eye(2))
    with pytest.raises(ModelError):
        lqr(lti, np.eye(4), np.zeros((2, 2)))  # R not positive definite
    with pytest.raises(ModelError):
        lqr(lti, -np.eye(4), np.eye(2))
    with pytest.raises(ModelError):
        dlqr(lti, np.eye(4), np.eye(2))
    with pytest.raises(TypeError):
        lqr(lti, np.eye(4), np.eye(2), n=None)
    ltp = LTPModel(np.zeros((4, 2, 2)), np.zeros((4, 2, 1)), 1.0)
    with pytest.raises(ModelError, match="averaged"):
        lqr(ltp, np.eye(2), 1.0)
    # uncontrollable unstable mode: no stabilising solution
    bad = LinearModel(np.diag([1.0, -1.0]), np.array([[0.0], [1.0]]))
    with pytest.raises(ConvergenceError):
        lqr(bad, np.eye(2), 1.0)


def test_robustness_fraction_matches_exact_stability_condition():
    from ornithopter.control import robustness
    from ornithopter.linear.lifting import PeriodicDiscreteSystem

    rng = np.random.default_rng(6)
    a = rng.normal(1.2, 0.3, size=200)  # dispersed open-loop pole
    b, g = 0.5, 1.0
    plants = [PeriodicDiscreteSystem.from_lti(LinearModel(np.array([[ai]]), np.array([[b]]),
                                                          dt=0.1), 2) for ai in a]
    res = robustness(plants, np.array([[g]]))
    exact = np.abs(a - b * g) < 1.0  # x+ = (a - b g) x
    np.testing.assert_array_equal(res.stable, exact)
    assert res.fraction_stable == pytest.approx(exact.mean())
    assert res.worst == int(np.argmax(np.abs(a - b * g)))
    np.testing.assert_allclose(res.spectral_radii, np.abs(a - b * g) ** 2, rtol=1e-12)
