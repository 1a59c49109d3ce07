"""Periodic Kalman filter and periodic LQG on linear sampled plants.

Oracles: scipy's DARE for an LTI plant (the filter Riccati is its dual); three solvers that
share no code path but the one-step update (lifted DARE of the dual, backward iteration of
the dual, forward iteration of the filter recursion); the exact error propagation of a
noise-free run against the product of the error-dynamics matrices; Monte Carlo against the
predicted covariance (normalised estimation error squared, chi-square bounds); separation
of the LQG closed-loop multipliers.
"""

import numpy as np
import pytest
import scipy.linalg as sla
from _control_cases import random_plant

from ornithopter.control.estimation import (
    lqg_closed_loop,
    measured_plant,
    periodic_kalman,
    periodic_lqg,
)
from ornithopter.control.periodic import periodic_lqr
from ornithopter.errors import ModelError
from ornithopter.linear import LinearModel, LTPModel, discretize
from ornithopter.linear.lifting import PeriodicDiscreteSystem


def _measured(seed=9, K=8, delay=0.01, p=2):
    ltp = random_plant(seed)
    rng = np.random.default_rng(seed + 100)
    C0 = rng.normal(size=(p, ltp.n_states))
    C1 = 0.5 * rng.normal(size=(p, ltp.n_states))
    D0 = rng.normal(size=(p, ltp.n_inputs))
    w = 2 * np.pi / ltp.period
    ts = ltp.times
    C = C0[None] + C1[None] * np.cos(w * ts)[:, None, None]
    D = np.broadcast_to(D0, (ltp.n_t, p, ltp.n_inputs))
    full = LTPModel(ltp.A, ltp.B, ltp.period, C, D)
    return measured_plant(discretize(full, n_samples=K, delay=delay))


def test_lti_filter_is_the_dual_dare():
    rng = np.random.default_rng(3)
    n, m, p = 4, 2, 2
    A = rng.normal(size=(n, n)) / 2
    B = rng.normal(size=(n, m))
    C = rng.normal(size=(p, n))
    lti = LinearModel(A, B, C, np.zeros((p, m)), dt=0.05)
    plant = PeriodicDiscreteSystem.from_lti(lti, 5)
    W = np.diag([0.1, 0.2, 0.3, 0.4])
    V = np.diag([0.05, 0.02])
    S_ref = sla.solve_discrete_are(A.T, C.T, W, V)   # a-priori covariance
    for method in ("lifted", "riccati", "forward"):
        kf = periodic_kalman(plant, W, V, method=method)
        for k in range(5):
            np.testing.assert_allclose(kf.covariance[k], S_ref, rtol=1e-9, atol=1e-12)
        M_ref = S_ref @ C.T @ np.linalg.inv(C @ S_ref @ C.T + V)
        np.testing.assert_allclose(kf.update_gains[2], M_ref, rtol=1e-8, atol=1e-12)
        assert kf.residual < 1e-10 and kf.stable


def test_three_solvers_agree_on_a_periodic_plant():
    plant = _measured()
    n = plant.n_states
    W = np.zeros((n, n))
    W[:4, :4] = 0.1 * np.eye(4)       # no noise on the delayed-input states
    V = np.diag([0.02, 0.05])
    runs = {m: periodic_kalman(plant, W, V, method=m) for m in ("lifted", "riccati", "forward")}
    ref = runs["lifted"].covariance
    for kf in runs.values():
        assert kf.residual < 1e-10 and kf.stable
        np.testing.assert_allclose(kf.covariance, ref, rtol=1e-8, atol=1e-10)
    # the covariance of the known previous input is zero after the update step
    np.testing.assert_allclose(ref[:, 4:, 4:], 0.0, atol=1e-12)


def test_noise_free_error_follows_the_error_dynamics_exactly():
    """Truth and filter driven by the same arbitrary inputs: the estimate converges to the
    truth and the error is exactly Π_k A_k (I − M_k C_k) applied to the initial error."""
    plant = _measured()
    n, K = plant.n_states, plant.n_samples
    W = np.eye(n) * 0.1
    kf = periodic_kalman(plant, W, 0.01)
    rng = np.random.default_rng(4)
    z = rng.normal(size=n)
    zh = np.zeros(n)
    e0 = z - zh
    Phi_e = np.eye(n)
    errs = []
    for k in range(20 * K):
        j = k % K
        y = plant.C[j] @ z
        zu = zh + kf.update_gains[j] @ (y - plant.C[j] @ zh)
        u = rng.normal(size=plant.n_inputs)
        z = plant.A[j] @ z + plant.B[j] @ u
        zh = plant.A[j] @ zu + plant.B[j] @ u
        Phi_e = plant.A[j] @ (np.eye(n) - kf.update_gains[j] @ plant.C[j]) @ Phi_e
        if j == K - 1:
            np.testing.assert_allclose(z - zh, Phi_e @ e0, atol=1e-10 * np.abs(e0).max())
            errs.append(np.linalg.norm(z - zh))
    assert errs[-1] < 1e-2 * np.linalg.norm(e0)
    assert errs[-1] <= 10 * kf.spectral_radius ** 20 * np.linalg.norm(e0)


def test_predicted_covariance_matches_monte_carlo():
    """Normalised estimation error squared (Bar-Shalom, Li & Kirubarajan 2001, §5.4): for a
    consistent filter ε = eᵀΣ⁻¹e is χ²(n). 40 seeded replicates × 6 periods, sampled once
    per period at each phase after 4 periods of transient. The periods are nearly
    independent (error-dynamics radius per period ρ ≈ 0.07), the phases are not, so the
    tolerance counts only replicates × periods as independent draws: the mean NEES / n
    has standard deviation √(2 / (n · 240)) ≈ 0.046 for n = 4; the test allows 4σ. Each
    state's variance ratio (MC / predicted) is allowed 4 · √(2 / 240) ≈ 0.37."""
    plant = _measured(seed=10, delay=0.0, p=3)  # no delay: measured_plant adds u_prev
    n, K, p = plant.n_states, plant.n_samples, plant.n_outputs
    npl = plant.n_plant_states
    W = np.zeros((n, n))
    W[:npl, :npl] = np.diag([0.05, 0.1, 0.08, 0.12])
    V = np.diag([0.03, 0.06, 0.04])
    kf = periodic_kalman(plant, W, V)
    assert kf.spectral_radius < 0.15
    rng = np.random.default_rng(12345)
    R, burn, P = 40, 4, 6
    Lw = np.linalg.cholesky(W[:npl, :npl])
    Lv = np.linalg.cholesky(V)
    nees = []
    sq = np.zeros((K, npl))
    for _ in range(R):
        z = rng.multivariate_normal(np.zeros(n), kf.covariance[0] + 1e-15 * np.eye(n))
        zh = np.zeros(n)
        for k in range((burn + P) * K):
            j = k % K
            if k >= burn * K:
                e = (z - zh)[:npl]
                S = kf.covariance[j][:npl, :npl]
                nees.append(float(e @ np.linalg.solve(S, e)))
                sq[j] += e**2
            y = plant.C[j] @ z + Lv @ rng.standard_normal(p)
            zu = zh + kf.update_gains[j] @ (y - plant.C[j] @ zh)
            u = -0.1 * zu[: plant.n_inputs]  # any known input
            w = np.zeros(n)
            w[:npl] = Lw @ rng.standard_normal(npl)
            z = plant.A[j] @ z + plant.B[j] @ u + w
            zh = plant.A[j] @ zu + plant.B[j] @ u
    mean_nees = np.mean(nees) / npl
    sigma = np.sqrt(2.0 / (npl * R * P))
    ratio = sq / (R * P) / np.array([np.diag(kf.covariance[j])[:npl] for j in range(K)])
    print(f"mean NEES / n = {mean_nees:.4f} (sigma {sigma:.4f}); MC / predicted variance "
          f"{np.round(ratio.mean(axis=0), 3)}")
    assert abs(mean_nees - 1.0) < 4 * sigma, mean_nees
    assert np.all(np.abs(ratio.mean(axis=0) - 1.0) < 4 * np.sqrt(2.0 / (R * P))), ratio


def test_lqg_separation_is_exact():
    plant = _measured()
    n = plant.n_states
    Q = np.zeros((n, n))
    Q[:4, :4] = np.eye(4)
    lqg = periodic_lqg(plant, Q, 0.5, 0.1 * np.eye(n), 0.02)
    reg = periodic_lqr(plant, Q, 0.5, method="lifted")
    expect = np.concatenate([reg.closed_loop_multipliers, lqg.estimator.multipliers])
    got = lqg.multipliers
    # match every multiplier to one of the union (both sorted by modulus, then paired)
    for mu in expect:
        i = int(np.argmin(np.abs(got - mu)))
        assert abs(got[i] - mu) < 1e-8 * max(1.0, abs(mu)) + 1e-10
        got = np.delete(got, i)
    assert lqg.stable and lqg.spectral_radius == pytest.approx(
        max(reg.spectral_radius, lqg.estimator.spectral_radius), rel=1e-8)


def test_zero_update_gain_loop_is_the_open_estimator():
    """With M = 0 the estimator runs open loop: the closed loop's z-block is the plant under
    feedback of a state that never learns, so its multipliers are those of A (plant) and
    A − BG (estimate)."""
    plant = _measured()
    n, K, p = plant.n_states, plant.n_samples, plant.n_outputs
    G = periodic_lqr(plant, np.eye(n), 1.0).gains
    cl = lqg_closed_loop(plant, G, np.zeros((K, n, p)))
    mu = np.sort_complex(cl.multipliers)
    ref = np.sort_complex(np.concatenate([plant.multipliers,
                                          plant.with_feedback(G).multipliers]))
    np.testing.assert_allclose(np.sort(np.abs(mu)), np.sort(np.abs(ref)), atol=1e-8)


def test_validation():
    ltp = random_plant()
    d = discretize(ltp, n_samples=4)
    no_out = PeriodicDiscreteSystem(d.A, d.B, np.zeros((4, 0, 4)), np.zeros((4, 0, 2)), d.dt,
                                    d.state_names, d.input_names, ())
    with pytest.raises(ModelError):
        periodic_kalman(no_out, 0.1, 0.1)          # no outputs
    plant = _measured()
    with pytest.raises(ModelError):
        periodic_kalman(plant, 0.1, 0.0)           # V not positive definite
    with pytest.raises(ModelError):
        periodic_kalman(plant, 0.1, 0.1, method="ukf")
    rng = np.random.default_rng(0)
    C = rng.normal(size=(ltp.n_t, 1, 4))
    D = rng.normal(size=(ltp.n_t, 1, 2))
    feedthrough = discretize(LTPModel(ltp.A, ltp.B, ltp.period, C, D), n_samples=4)
    with pytest.raises(ModelError, match="D_k = 0"):
        periodic_kalman(feedthrough, 0.1, 0.1)
    assert measured_plant(feedthrough).n_states == 6
    with pytest.raises(ModelError):
        measured_plant(ltp)
