"""Stroke-synchronous periodic LQR on a K-periodic discrete system (the ZOH-sampled LTP
model), closed-loop characteristic multipliers, and LQ costs of periodic gains.

The periodic discrete Riccati equation (Bittanti, Colaneri & De Nicolao, in *The Riccati
Equation*, Springer 1991, ch. 5; Bittanti & Colaneri, *Periodic Systems*, 2009, ch. 13)

    P_k = Q_k + A_kᵀP_{k+1}A_k − A_kᵀP_{k+1}B_k (R_k + B_kᵀP_{k+1}B_k)⁻¹ B_kᵀP_{k+1}A_k,
    P_{k+K} = P_k,   K_k = (R_k + B_kᵀP_{k+1}B_k)⁻¹ B_kᵀP_{k+1}A_k,   u_k = −K_k x_k,

is solved two ways, which must agree:

- ``method="riccati"``: backward iteration of the recursion over whole periods from
  P = Q until P_0 changes by less than ``tol`` (relative) over a period; it converges to
  the stabilising periodic solution under stabilisability and detectability;
- ``method="lifted"``: the lifted system x_{p+1} = Φ_L x_p + Γ_L U_p from phase 0, with
  the period cost x_pᵀQ_L x_p + 2x_pᵀS_L U_p + U_pᵀR_L U_p (Q_L = ΨᵀQΨ, S_L = ΨᵀQG,
  R_L = GᵀQG + R, block-diagonal Q, R over the period), is solved by one DARE with cross
  term (scipy): its solution is P_0, and the first block row of its gain is K_0
  (principle of optimality; checked). P_{K−1} … P_1 then follow from one exact backward
  sweep of the recursion from P_K = P_0.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from ornithopter.control._weights import periodic_weight
from ornithopter.errors import ConvergenceError, IllConditionedWarning, ModelError
from ornithopter.linear.floquet_analysis import floquet
from ornithopter.linear.lifting import PeriodicDiscreteSystem, _gains
from ornithopter.linear.ltp import LTPModel

__all__ = [
    "PeriodicLQR",
    "closed_loop_multipliers",
    "periodic_lq_cost",
    "periodic_lqr",
    "periodic_riccati_residual",
]


@dataclass(frozen=True, eq=False)
class PeriodicLQR:
    """A stroke-synchronous periodic LQ regulator u_k = −K_{k mod K} x_k.

    Attributes
    ----------
    gains : ndarray, shape (K, m, n)
        One gain per sub-interval (sample) of the period.
    P : ndarray, shape (K, n, n)
        Periodic Riccati solution: the optimal cost from x at sample k is xᵀP_k x.
    closed_loop_multipliers : ndarray of complex, shape (n,)
        eig(Π_k (A_k − B_k K_k)), by decreasing modulus.
    spectral_radius : float
        max |multiplier|.
    stable : bool
        spectral_radius < 1.
    residual : float
        Relative periodic Riccati residual (:func:`periodic_riccati_residual`).
    method : str
        "riccati" or "lifted".
    iterations : int
        Periods of backward iteration ("riccati"), or 1 (one lifted DARE).
    dt : float
        Sample time [s].
    state_names, input_names : tuple of str
    """

    gains: NDArray[np.float64]
    P: NDArray[np.float64]
    closed_loop_multipliers: NDArray[np.complex128]
    spectral_radius: float
    stable: bool
    residual: float
    method: str
    iterations: int
    dt: float
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]


def _check_plant(plant: Any) -> PeriodicDiscreteSystem:
    if not isinstance(plant, PeriodicDiscreteSystem):
        raise ModelError(
            f"expected a PeriodicDiscreteSystem (ornithopter.linear.discretize(ltp, ...)), "
            f"got {type(plant).__name__}"
        )
    return plant


def _riccati_step(A, B, Q, R, Pn):
    BtP = B.T @ Pn
    S = R + BtP @ B
    Kg = np.linalg.solve(S, BtP @ A)
    P = Q + A.T @ Pn @ A - A.T @ Pn @ B @ Kg
    return 0.5 * (P + P.T), Kg


def periodic_riccati_residual(
    plant: PeriodicDiscreteSystem, P: ArrayLike, Q: ArrayLike, R: ArrayLike
) -> float:
    """Relative residual of a candidate periodic Riccati solution.

    Parameters
    ----------
    plant : PeriodicDiscreteSystem
        K-periodic plant.
    P : array_like, shape (K, n, n)
        Candidate solution.
    Q, R : array_like
        Weights (as in :func:`periodic_lqr`).

    Returns
    -------
    float
        max_k ‖P_k − Ric_k(P_{k+1})‖_F / ‖P_k‖_F.
    """
    plant = _check_plant(plant)
    K, n, m = plant.n_samples, plant.n_states, plant.n_inputs
    Qw = periodic_weight(Q, K, n, "Q", definite=False)
    Rw = periodic_weight(R, K, m, "R", definite=True)
    Pa = np.asarray(P, dtype=float)
    if Pa.shape != (K, n, n):
        raise ModelError(f"P must have shape ({K}, {n}, {n}), got {Pa.shape}")
    worst = 0.0
    for k in range(K):
        Pk, _ = _riccati_step(plant.A[k], plant.B[k], Qw[k], Rw[k], Pa[(k + 1) % K])
        worst = max(worst, float(np.linalg.norm(Pa[k] - Pk) / max(np.linalg.norm(Pa[k]), 1e-300)))
    return worst


def _multipliers(A: NDArray, B: NDArray, G: NDArray) -> NDArray[np.complex128]:
    M = np.eye(A.shape[1])
    for k in range(A.shape[0]):
        M = (A[k] - B[k] @ G[k]) @ M
    mu = np.linalg.eigvals(M)
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def periodic_lqr(
    plant: PeriodicDiscreteSystem,
    Q: ArrayLike,
    R: ArrayLike,
    *,
    method: Literal["riccati", "lifted"] = "riccati",
    tol: float = 1e-12,
    max_periods: int = 20000,
) -> PeriodicLQR:
    """Periodic (stroke-synchronous) discrete LQR: gains per sub-interval of the period.

    Parameters
    ----------
    plant : PeriodicDiscreteSystem
        The sampled LTP model (``ornithopter.linear.discretize``), K samples per period.
    Q : array_like
        State weight per sample: (n, n), (n,), a scalar, or (K, n, n); PSD.
    R : array_like
        Input weight per sample: (m, m), (m,), scalar or (K, m, m); PD.
    method : {"riccati", "lifted"}
        Backward iteration of the periodic Riccati recursion, or one lifted DARE per
        phase (module docstring).
    tol : float
        Relative change of P_0 over one period that ends the iteration ("riccati").
    max_periods : int
        Iteration limit ("riccati"); ``ConvergenceError`` with the last change beyond it.

    Returns
    -------
    PeriodicLQR
    """
    plant = _check_plant(plant)
    K, n, m = plant.n_samples, plant.n_states, plant.n_inputs
    Qw = periodic_weight(Q, K, n, "Q", definite=False)
    Rw = periodic_weight(R, K, m, "R", definite=True)
    if not (np.isfinite(tol) and tol > 0):
        raise ModelError(f"tol must be positive, got {tol}")
    A, B = plant.A, plant.B
    P = np.empty((K, n, n))
    G = np.empty((K, m, n))
    if method == "riccati":
        Pn = Qw[0].copy()
        change = np.inf
        iterations = 0
        for it in range(1, int(max_periods) + 1):
            iterations = it
            P0_old = Pn
            for k in range(K - 1, -1, -1):
                Pn, G[k] = _riccati_step(A[k], B[k], Qw[k], Rw[k], Pn)
                P[k] = Pn
            change = float(np.linalg.norm(Pn - P0_old) / max(np.linalg.norm(Pn), 1e-300))
            if change <= tol:
                break
        else:
            raise ConvergenceError(
                f"periodic Riccati iteration did not converge in {max_periods} periods "
                f"(relative change of P_0 {change:.3g} > tol {tol:g}); the plant may not be "
                "stabilisable, or (A, Q) not detectable",
                residual=change,
                iterations=int(max_periods),
                last=P.copy(),
            )
        # one more sweep from the converged P_0 makes all P_k and K_k consistent
        Pn = P[0]
        for k in range(K - 1, -1, -1):
            Pk, G[k] = _riccati_step(A[k], B[k], Qw[k], Rw[k], Pn)
            P[k] = Pk
            Pn = Pk
    elif method == "lifted":
        L = plant.lifted(0)
        Qbd = sla.block_diag(*Qw)
        Rbd = sla.block_diag(*Rw)
        QL = L.Psi.T @ Qbd @ L.Psi
        SL = L.Psi.T @ Qbd @ L.G
        RL = L.G.T @ Qbd @ L.G + Rbd
        try:
            P0 = sla.solve_discrete_are(L.Phi, L.Gamma, 0.5 * (QL + QL.T), 0.5 * (RL + RL.T),
                                        s=SL)
        except (np.linalg.LinAlgError, ValueError) as exc:
            raise ConvergenceError(
                f"lifted DARE failed (condition number of R_L {np.linalg.cond(RL):.3g}): {exc}"
            ) from exc
        P0 = 0.5 * (P0 + P0.T)
        # P_1 … P_{K−1} and all gains: one exact backward sweep of the recursion from
        # P_K = P_0 (no iteration: P_0 is already the periodic solution)
        Pn = P0
        for k in range(K - 1, -1, -1):
            Pk, G[k] = _riccati_step(A[k], B[k], Qw[k], Rw[k], Pn)
            P[k] = Pk
            Pn = Pk
        P[0] = P0
        # the lifted gain's first block row is K_0 (principle of optimality): a cross-check
        KL = np.linalg.solve(RL + L.Gamma.T @ P0 @ L.Gamma, L.Gamma.T @ P0 @ L.Phi + SL.T)
        mismatch = float(np.max(np.abs(KL[:m] - G[0])) / max(np.max(np.abs(G[0])), 1e-300))
        if mismatch > 1e-6:
            warnings.warn(
                f"lifted gain and Riccati sweep differ by {mismatch:.3g} (relative) at phase "
                f"0; condition number of R_L {np.linalg.cond(RL):.3g}",
                IllConditionedWarning,
                stacklevel=2,
            )
        iterations = 1
    else:
        raise ModelError(f"method must be 'riccati' or 'lifted', got {method!r}")
    mu = _multipliers(A, B, G)
    rho = float(np.max(np.abs(mu)))
    resid = periodic_riccati_residual(plant, P, Qw, Rw)
    for arr in (P, G, mu):
        arr.setflags(write=False)
    return PeriodicLQR(
        gains=G,
        P=P,
        closed_loop_multipliers=mu,
        spectral_radius=rho,
        stable=rho < 1.0,
        residual=resid,
        method=method,
        iterations=iterations,
        dt=plant.dt,
        state_names=plant.state_names,
        input_names=plant.input_names,
    )


def closed_loop_multipliers(
    plant: PeriodicDiscreteSystem | LTPModel,
    gains: ArrayLike,
    *,
    n_steps: int | None = None,
) -> NDArray[np.complex128]:
    """Characteristic (Floquet) multipliers of a periodic plant under state feedback.

    Parameters
    ----------
    plant : PeriodicDiscreteSystem or LTPModel
        Sampled plant (feedback u_k = −K_k x_k, ZOH) or continuous LTP plant (feedback
        u(t) = −K(t) x(t)).
    gains : array_like
        (K, m, n) per sample or (m, n) constant for a discrete plant; for an LTP plant
        (m, n) constant or (n_t, m, n) on its sample grid.
    n_steps : int, optional
        Magnus steps per period for an LTP plant.

    Returns
    -------
    ndarray of complex
        By decreasing modulus; the closed loop is asymptotically stable iff all |μ| < 1.
    """
    if isinstance(plant, PeriodicDiscreteSystem):
        G = _gains(gains, plant)
        return _multipliers(plant.A, plant.B, G)
    if isinstance(plant, LTPModel):
        Kg = np.asarray(gains, dtype=float)
        n, m, nt = plant.n_states, plant.n_inputs, plant.n_t
        if Kg.shape == (m, n):
            Kg = np.broadcast_to(Kg, (nt, m, n))
        if Kg.shape != (nt, m, n):
            raise ModelError(
                f"gains must have shape ({m}, {n}) or ({nt}, {m}, {n}), got {Kg.shape}"
            )
        cl = LTPModel(plant.A - plant.B @ Kg, plant.B, plant.period,
                      state_names=plant.state_names, input_names=plant.input_names,
                      interpolation=plant.interpolation)
        return floquet(cl, n_steps=n_steps).multipliers
    raise ModelError(f"expected a PeriodicDiscreteSystem or LTPModel, got {type(plant).__name__}")


def periodic_lq_cost(
    plant: PeriodicDiscreteSystem, gains: ArrayLike, Q: ArrayLike, R: ArrayLike
) -> NDArray[np.float64]:
    """Cost matrices of periodic state feedback: Σ_k (x_kᵀQ_kx_k + u_kᵀR_ku_k) = x_sᵀ P_s x_s.

    Solved from the periodic Lyapunov equation P_k = Q_k + K_kᵀR_kK_k + A_clᵀP_{k+1}A_cl
    through its lifting: P_0 = dlyap(Φ_clᵀ, Σ_j Ψ_jᵀ W_j Ψ_j), then backwards
    (Bittanti & Colaneri 2009, periodic Lyapunov equation).

    Parameters
    ----------
    plant : PeriodicDiscreteSystem
        K-periodic plant.
    gains : array_like
        (K, m, n) or (m, n), feedback u_k = −K_k x_k.
    Q, R : array_like
        Per-sample weights (PSD), (n, n) / (K, n, n) and (m, m) / (K, m, m).

    Returns
    -------
    ndarray, shape (K, n, n)
        All +inf when the closed loop is not asymptotically stable (infinite cost).
    """
    plant = _check_plant(plant)
    K, n, m = plant.n_samples, plant.n_states, plant.n_inputs
    G = _gains(gains, plant)
    Qw = periodic_weight(Q, K, n, "Q", definite=False)
    Rw = periodic_weight(R, K, m, "R", definite=False)
    Acl = plant.A - plant.B @ G
    W = Qw + np.swapaxes(G, 1, 2) @ Rw @ G
    mu = _multipliers(plant.A, plant.B, G)
    if np.max(np.abs(mu)) >= 1.0:
        return np.full((K, n, n), np.inf)
    Psi = np.eye(n)
    S = np.zeros((n, n))
    for k in range(K):
        S += Psi.T @ W[k] @ Psi
        Psi = Acl[k] @ Psi
    P0 = sla.solve_discrete_lyapunov(Psi.T, S)
    P = np.empty((K, n, n))
    P[0] = 0.5 * (P0 + P0.T)
    Pn = P[0]
    for k in range(K - 1, 0, -1):
        Pn = W[k] + Acl[k].T @ Pn @ Acl[k]
        P[k] = 0.5 * (Pn + Pn.T)
    return P
