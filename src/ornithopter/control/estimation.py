"""Stroke-synchronous periodic Kalman filter on a K-periodic discrete system (the ZOH-sampled
LTP model with its output map), and the periodic LQG regulator (periodic LQR + filter).

Model (the sampled plant of :func:`ornithopter.linear.discretize`, process noise w_k and
measurement noise v_k white, zero-mean, independent):

    z_{k+1} = A_k z_k + B_k u_k + w_k,   cov w_k = W_k,
    y_k     = C_k z_k + v_k,             cov v_k = V_k  (positive definite).

The measurement y_k must not depend on u_k (D_k = 0): the sample at t_k is taken before
the command computed from it takes effect; on the delay-augmented plant the input in force
at t_k is the state u_{k−1} and its feed-through is a column block of C_k
(:func:`measured_plant`).

The filter Riccati equation runs forward (Bittanti & Colaneri, *Periodic Systems*, 2009,
ch. 13; Anderson & Moore, *Optimal Filtering*, 1979, ch. 3):

    Σ_{k+1} = A_k Σ_k A_kᵀ + W_k − A_k Σ_k C_kᵀ (C_k Σ_k C_kᵀ + V_k)⁻¹ C_k Σ_k A_kᵀ,
    M_k = Σ_k C_kᵀ (C_k Σ_k C_kᵀ + V_k)⁻¹          (measurement update),
    ẑ_{k|k} = ẑ_{k|k−1} + M_k (y_k − C_k ẑ_{k|k−1}),
    ẑ_{k+1|k} = A_k ẑ_{k|k} + B_k u_k,              Σ_k = cov(z_k − ẑ_{k|k−1}).

It is the control Riccati recursion of :func:`ornithopter.control.periodic_lqr` on the
*dual*, time-reversed plant Ã_j = A_{−j−1}ᵀ, B̃_j = C_{−j−1}ᵀ, Q̃_j = W_{−j−1},
R̃_j = V_{−j−1} (indices mod K): P̃_j = Σ_{−j} and the dual gain K̃_j = (A_k M_k)ᵀ with
k = −j − 1. Both periodic solvers of that module (backward iteration and the lifted DARE)
therefore solve the filter too; ``method="forward"`` iterates the recursion above directly
(a separate derivation, used as a check).

With u_k = −G_k ẑ_{k|k} the closed loop in (z, e = z − ẑ_{k|k−1}) is block triangular:
z_{k+1} = (A_k − B_k G_k) z_k + B_k G_k (I − M_k C_k) e_k + …,
e_{k+1} = A_k (I − M_k C_k) e_k + …, so its characteristic multipliers are those of the
regulator together with those of the estimator (separation; Bittanti & Colaneri 2009,
§13.5).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ornithopter.control._weights import periodic_weight
from ornithopter.control.periodic import PeriodicLQR, periodic_lqr
from ornithopter.errors import ConvergenceError, ModelError
from ornithopter.linear.lifting import PeriodicDiscreteSystem, _gains

__all__ = [
    "PeriodicKalman",
    "PeriodicLQG",
    "kalman_riccati_residual",
    "lqg_closed_loop",
    "measured_plant",
    "periodic_kalman",
    "periodic_lqg",
]


@dataclass(frozen=True, eq=False)
class PeriodicKalman:
    """A stroke-synchronous periodic Kalman filter (module docstring).

    Attributes
    ----------
    update_gains : ndarray, shape (K, n, p)
        M_k, measurement-update gains.
    predictor_gains : ndarray, shape (K, n, p)
        L_k = A_k M_k (one-step predictor form ẑ_{k+1|k} = A_k ẑ_{k|k−1} + B_k u_k
        + L_k (y_k − C_k ẑ_{k|k−1})).
    covariance : ndarray, shape (K, n, n)
        Σ_k, the a-priori error covariance at phase sample k [state units²].
    posterior_covariance : ndarray, shape (K, n, n)
        (I − M_k C_k) Σ_k, the covariance after the update.
    multipliers : ndarray of complex, shape (n,)
        Of the error dynamics Π_k A_k (I − M_k C_k), by decreasing modulus.
    spectral_radius : float
    stable : bool
    residual : float
        Relative periodic filter-Riccati residual (:func:`kalman_riccati_residual`).
    method : str
    plant : PeriodicDiscreteSystem
    W, V : ndarray
        (K, n, n) process and (K, p, p) measurement noise covariances.
    """

    update_gains: NDArray[np.float64]
    predictor_gains: NDArray[np.float64]
    covariance: NDArray[np.float64]
    posterior_covariance: NDArray[np.float64]
    multipliers: NDArray[np.complex128]
    spectral_radius: float
    stable: bool
    residual: float
    method: str
    plant: PeriodicDiscreteSystem
    W: NDArray[np.float64]
    V: NDArray[np.float64]


def _check(plant: object) -> PeriodicDiscreteSystem:
    if not isinstance(plant, PeriodicDiscreteSystem):
        raise ModelError(f"expected a PeriodicDiscreteSystem, got {type(plant).__name__}")
    if plant.n_outputs < 1:
        raise ModelError("the plant has no outputs (C has no rows)")
    if np.any(plant.D != 0.0):
        raise ModelError("the measurement must not depend on the current input (D_k = 0): "
                         "use measured_plant(), which moves the feed-through of the input in "
                         "force at the sample into C")
    return plant


def _filter_step(A, C, W, V, S):
    CS = C @ S
    Sy = CS @ C.T + V
    M = np.linalg.solve(Sy, CS).T            # S Cᵀ Sy⁻¹
    Sp = S - M @ CS
    Sn = A @ Sp @ A.T + W
    return 0.5 * (Sn + Sn.T), M, 0.5 * (Sp + Sp.T)


def kalman_riccati_residual(plant: PeriodicDiscreteSystem, covariance: ArrayLike,
                            W: ArrayLike, V: ArrayLike) -> float:
    """Relative residual max_k ‖Σ_{k+1} − Ric_k(Σ_k)‖_F / ‖Σ_{k+1}‖_F of a candidate solution.

    Parameters
    ----------
    plant : PeriodicDiscreteSystem
    covariance : array_like, shape (K, n, n)
    W, V : array_like
        Noise covariances as in :func:`periodic_kalman`.

    Returns
    -------
    float
    """
    plant = _check(plant)
    K, n, p = plant.n_samples, plant.n_states, plant.n_outputs
    Ww = periodic_weight(W, K, n, "W", definite=False)
    Vw = periodic_weight(V, K, p, "V", definite=True)
    S = np.asarray(covariance, dtype=float)
    if S.shape != (K, n, n):
        raise ModelError(f"covariance must have shape ({K}, {n}, {n}), got {S.shape}")
    worst = 0.0
    for k in range(K):
        Sn, _, _ = _filter_step(plant.A[k], plant.C[k], Ww[k], Vw[k], S[k])
        ref = S[(k + 1) % K]
        worst = max(worst, float(np.linalg.norm(ref - Sn) / max(np.linalg.norm(ref), 1e-300)))
    return worst


def periodic_kalman(plant: PeriodicDiscreteSystem, W: ArrayLike, V: ArrayLike, *,
                    method: Literal["riccati", "lifted", "forward"] = "lifted",
                    tol: float = 1e-12, max_periods: int = 20000) -> PeriodicKalman:
    """Stationary periodic Kalman filter of a K-periodic discrete system.

    Parameters
    ----------
    plant : PeriodicDiscreteSystem
        With outputs y_k = C_k z_k (D_k = 0; :func:`measured_plant`).
    W : array_like
        Process-noise covariance per sample: (n, n), (n,), scalar or (K, n, n); PSD
        [state units²].
    V : array_like
        Measurement-noise covariance per sample: (p, p), (p,), scalar or (K, p, p); PD
        [output units²].
    method : {"lifted", "riccati", "forward"}
        The dual control Riccati solved by one lifted DARE or by backward iteration
        (:func:`ornithopter.control.periodic_lqr` on the dual plant), or the filter
        recursion iterated forward over whole periods.
    tol, max_periods : float, int
        Convergence of the iterative methods (relative change of Σ_0 over a period).

    Returns
    -------
    PeriodicKalman

    Raises
    ------
    ConvergenceError
        When the iteration does not settle (an undetectable or unstabilisable pair).
    """
    plant = _check(plant)
    K, n, p = plant.n_samples, plant.n_states, plant.n_outputs
    Ww = periodic_weight(W, K, n, "W", definite=False)
    Vw = periodic_weight(V, K, p, "V", definite=True)
    A, C = plant.A, plant.C
    S = np.empty((K, n, n))
    if method == "forward":
        Sk = Ww[K - 1].copy()
        change = np.inf
        for _ in range(int(max_periods)):
            S0_old = Sk
            for k in range(K):
                S[k] = Sk
                Sk, _, _ = _filter_step(A[k], C[k], Ww[k], Vw[k], Sk)
            change = float(np.linalg.norm(Sk - S0_old) / max(np.linalg.norm(Sk), 1e-300))
            if change <= tol:
                break
        else:
            raise ConvergenceError(
                f"periodic filter Riccati did not converge in {max_periods} periods "
                f"(relative change {change:.3g}); (A, C) may not be detectable",
                residual=change, iterations=int(max_periods), last=S.copy())
        for k in range(K):  # one more sweep from the converged Σ_0: all Σ_k consistent
            S[k] = Sk
            Sk, _, _ = _filter_step(A[k], C[k], Ww[k], Vw[k], Sk)
    elif method in ("riccati", "lifted"):
        rev = [(-j - 1) % K for j in range(K)]
        dual = PeriodicDiscreteSystem(
            np.swapaxes(A[rev], 1, 2), np.swapaxes(C[rev], 1, 2),
            np.zeros((K, 0, n)), np.zeros((K, 0, p)), plant.dt,
            tuple(f"dual{i}" for i in range(n)), tuple(f"y{i}" for i in range(p)), ())
        d = periodic_lqr(dual, Ww[rev], Vw[rev], method=method, tol=tol,
                         max_periods=max_periods)
        for j in range(K):
            S[(-j) % K] = d.P[j]
    else:
        raise ModelError(f"method must be 'lifted', 'riccati' or 'forward', got {method!r}")
    M = np.empty((K, n, p))
    Sp = np.empty((K, n, n))
    for k in range(K):
        _, M[k], Sp[k] = _filter_step(A[k], C[k], Ww[k], Vw[k], S[k])
    L = A @ M
    E = np.eye(n)
    for k in range(K):
        E = (A[k] - L[k] @ C[k]) @ E
    mu = np.linalg.eigvals(E)
    mu = mu[np.argsort(-np.abs(mu), kind="stable")]
    rho = float(np.abs(mu[0])) if n else 0.0
    resid = kalman_riccati_residual(plant, S, Ww, Vw)
    for arr in (M, L, S, Sp, mu, Ww, Vw):
        arr.setflags(write=False)
    return PeriodicKalman(update_gains=M, predictor_gains=L, covariance=S,
                          posterior_covariance=Sp, multipliers=mu, spectral_radius=rho,
                          stable=rho < 1.0, residual=resid, method=method, plant=plant,
                          W=Ww, V=Vw)


def measured_plant(sampled: PeriodicDiscreteSystem) -> PeriodicDiscreteSystem:
    """The sampled plant in the form the filter needs: y_k without feed-through of u_k.

    A delay-augmented plant (τ > 0, :func:`ornithopter.linear.discretize`) already has it
    (the input in force at t_k is the state u_{k−1}). Without delay the input in force just
    before the sample is u_{k−1} as well (the new command takes effect at t_k⁺), so the
    plant is augmented the same way: z_k = [x_k; u_{k−1}], C_k → [C_k, D_k], D_k → 0.

    Parameters
    ----------
    sampled : PeriodicDiscreteSystem

    Returns
    -------
    PeriodicDiscreteSystem
    """
    if not isinstance(sampled, PeriodicDiscreteSystem):
        raise ModelError(f"expected a PeriodicDiscreteSystem, got {type(sampled).__name__}")
    if sampled.delay > 0:
        return sampled
    K, n, m = sampled.n_samples, sampled.n_states, sampled.n_inputs
    p = sampled.n_outputs
    Aa = np.zeros((K, n + m, n + m))
    Aa[:, :n, :n] = sampled.A
    Ba = np.zeros((K, n + m, m))
    Ba[:, :n] = sampled.B
    Ba[:, n:] = np.eye(m)
    Ca = np.concatenate([sampled.C, sampled.D], axis=2)
    names = sampled.state_names + tuple(f"u_prev:{s}" for s in sampled.input_names)
    return PeriodicDiscreteSystem(Aa, Ba, Ca, np.zeros((K, p, m)), sampled.dt, names,
                                  sampled.input_names, sampled.output_names, 0.0, n)


@dataclass(frozen=True, eq=False)
class PeriodicLQG:
    """Periodic LQG regulator: u_k = −G_k ẑ_{k|k} with the periodic Kalman filter.

    Attributes
    ----------
    regulator : PeriodicLQR
        The state-feedback design (gains G_k).
    estimator : PeriodicKalman
        The filter (gains M_k, covariances Σ_k).
    closed_loop : PeriodicDiscreteSystem
        The linear closed loop in (z, ẑ_{k|k−1}) (2n states), driven by (w, v).
    multipliers : ndarray of complex
        Its characteristic multipliers, by decreasing modulus.
    spectral_radius : float
    stable : bool
    """

    regulator: PeriodicLQR
    estimator: PeriodicKalman
    closed_loop: PeriodicDiscreteSystem
    multipliers: NDArray[np.complex128]
    spectral_radius: float
    stable: bool

    @property
    def gains(self) -> NDArray[np.float64]:
        """G_k, shape (K, m, n)."""
        return self.regulator.gains


def lqg_closed_loop(plant: PeriodicDiscreteSystem, gains: ArrayLike,
                    update_gains: ArrayLike, *, true_plant: PeriodicDiscreteSystem | None = None
                    ) -> PeriodicDiscreteSystem:
    """The linear closed loop of a plant with an observer-based controller.

    States ζ_k = (z_k, ẑ_{k|k−1}); inputs (w_k, v_k) (process and measurement noise);
    outputs the true state z_k. With ẑ_{k|k} = (I − M C) ẑ + M C z + M v and
    u_k = −G_k ẑ_{k|k}, the filter's model (A, B) and the true plant (A_t, B_t):

        z_{k+1} = A_t z + B_t u + w,     ẑ_{k+1} = (A − B G) ẑ_{k|k}.

    Parameters
    ----------
    plant : PeriodicDiscreteSystem
        The controller's model, D_k = 0.
    gains : array_like, shape (K, m, n) or (m, n)
    update_gains : array_like, shape (K, n, p)
    true_plant : PeriodicDiscreteSystem, optional
        The plant the controller flies (same shapes and C); default ``plant``. For margins
        and robustness (e.g. a gain at the plant's input).

    Returns
    -------
    PeriodicDiscreteSystem
    """
    plant = _check(plant)
    G = _gains(gains, plant)
    K, n, p = plant.n_samples, plant.n_states, plant.n_outputs
    M = np.asarray(update_gains, dtype=float)
    if M.shape != (K, n, p):
        raise ModelError(f"update_gains must have shape ({K}, {n}, {p}), got {M.shape}")
    tp = plant if true_plant is None else true_plant
    if not isinstance(tp, PeriodicDiscreteSystem) or tp.A.shape != plant.A.shape or \
            tp.B.shape != plant.B.shape:
        raise ModelError("true_plant must be a PeriodicDiscreteSystem shaped like plant")
    I = np.eye(n)
    A = np.zeros((K, 2 * n, 2 * n))
    B = np.zeros((K, 2 * n, n + p))
    for k in range(K):
        Ak, Bk, Ck, Gk, Mk = plant.A[k], plant.B[k], plant.C[k], G[k], M[k]
        At, Bt = tp.A[k], tp.B[k]
        F = I - Mk @ Ck
        A[k, :n, :n] = At - Bt @ Gk @ Mk @ Ck
        A[k, :n, n:] = -Bt @ Gk @ F
        A[k, n:, :n] = (Ak - Bk @ Gk) @ Mk @ Ck
        A[k, n:, n:] = (Ak - Bk @ Gk) @ F
        B[k, :n, :n] = I
        B[k, :n, n:] = -Bt @ Gk @ Mk
        B[k, n:, n:] = (Ak - Bk @ Gk) @ Mk
    C = np.broadcast_to(np.hstack([I, np.zeros((n, n))]), (K, n, 2 * n))
    names = plant.state_names + tuple(f"est:{s}" for s in plant.state_names)
    return PeriodicDiscreteSystem(
        A, B, C, np.zeros((K, n, n + p)), plant.dt, names,
        tuple(f"w:{s}" for s in plant.state_names) + tuple(f"v:{s}" for s in
                                                          plant.output_names),
        plant.state_names)


def periodic_lqg(plant: PeriodicDiscreteSystem, Q: ArrayLike, R: ArrayLike, W: ArrayLike,
                 V: ArrayLike, *, method: Literal["riccati", "lifted"] = "lifted"
                 ) -> PeriodicLQG:
    """Periodic LQG: periodic LQR (Q, R) and periodic Kalman filter (W, V) on one plant.

    Parameters
    ----------
    plant : PeriodicDiscreteSystem
        Sampled plant with outputs and D_k = 0 (:func:`measured_plant`).
    Q, R : array_like
        LQ weights per sample (:func:`ornithopter.control.periodic_lqr`).
    W, V : array_like
        Noise covariances per sample (:func:`periodic_kalman`).
    method : {"lifted", "riccati"}
        Solver of both Riccati equations.

    Returns
    -------
    PeriodicLQG
    """
    plant = _check(plant)
    reg = periodic_lqr(plant, Q, R, method=method)
    est = periodic_kalman(plant, W, V, method=method)
    cl = lqg_closed_loop(plant, reg.gains, est.update_gains)
    mu = cl.multipliers
    rho = float(np.abs(mu[0]))
    return PeriodicLQG(regulator=reg, estimator=est, closed_loop=cl, multipliers=mu,
                       spectral_radius=rho, stable=rho < 1.0)
