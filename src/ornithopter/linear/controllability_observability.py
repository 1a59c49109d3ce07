"""Controllability and observability: ranks, Gramians, uncontrollable / unobservable
directions and modes, for LTI models (continuous and discrete) and LTP models.

- Rank of the Krylov matrix [B, ÂB, …, Âⁿ⁻¹B] (Â = A / ‖A‖, which leaves the rank unchanged
  and tames the growth of the powers) by SVD; the left singular vectors of the zero
  singular values span the uncontrollable directions w (wᵀ[B, AB, …] = 0); Kalman, 1960.
- Popov–Belevitch–Hautus test: mode λ uncontrollable iff rank [λI − A, B] < n (Hautus,
  1969); the modes failing it are reported with their eigenvalues.
- Gramians: continuous W = ∫₀^∞ e^{At} B Bᵀ e^{Aᵀt} dt from A W + W Aᵀ + B Bᵀ = 0 (A
  Hurwitz), or over a finite horizon by Van Loan's block exponential (IEEE TAC 23, 1978);
  discrete W = Σ A^k B Bᵀ (Aᵀ)^k from A W Aᵀ − W + B Bᵀ = 0, or a finite sum.
- LTP: through the lifted sampled system over one period (inputs held per sub-interval):
  the pair (Φ_L, Γ_L) (Bittanti & Colaneri, *Periodic Systems*, 2009, §4.1: reachability
  of a periodic system = that of its lifted reformulation); the Gramian of the lifted pair
  is the periodic reachability Gramian at phase 0. Observability uses (Φ_L, C_L) with the
  outputs sampled at the start of each sub-interval.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from ornithopter.errors import ModelError
from ornithopter.linear.lifting import PeriodicDiscreteSystem, discretize
from ornithopter.linear.ltp import LinearModel, LTPModel

__all__ = [
    "RankResult",
    "controllability",
    "gramian",
    "observability",
    "periodic_controllability",
    "periodic_observability",
]


@dataclass(frozen=True, eq=False)
class RankResult:
    """A controllability or observability test.

    Attributes
    ----------
    kind : str
        "controllability" or "observability".
    rank : int
        Numerical rank of the Krylov (or observability) matrix.
    n_states : int
        n.
    full : bool
        rank == n.
    singular_values : ndarray
        Of the scaled Krylov matrix, descending.
    tol : float
        Rank threshold used on them.
    directions : ndarray, shape (n − rank, n)
        Orthonormal uncontrollable (left null) or unobservable (right null) directions.
    direction_states : tuple of tuple of str
        For each direction, the states with |component| ≥ 0.3 max, in decreasing order.
    modes : ndarray of complex
        Eigenvalues that fail the PBH test.
    gramian : ndarray or None
        The Gramian when one was asked for and exists.
    gramian_condition : float or None
        Its condition number σ_max / σ_min (inf when singular).
    """

    kind: str
    rank: int
    n_states: int
    full: bool
    singular_values: NDArray[np.float64]
    tol: float
    directions: NDArray[np.float64]
    direction_states: tuple[tuple[str, ...], ...]
    modes: NDArray[np.complex128]
    gramian: NDArray[np.float64] | None
    gramian_condition: float | None


def _check_lti(lti: Any) -> LinearModel:
    if not isinstance(lti, LinearModel):
        raise ModelError(f"expected a LinearModel, got {type(lti).__name__}")
    return lti


def gramian(
    lti: LinearModel,
    kind: Literal["controllability", "observability"] = "controllability",
    *,
    horizon: float | int | None = None,
) -> NDArray[np.float64]:
    """Controllability or observability Gramian of an LTI model.

    Parameters
    ----------
    lti : LinearModel
        Continuous (``dt is None``) or discrete.
    kind : {"controllability", "observability"}
        W_c = ∫ e^{At}BBᵀe^{Aᵀt} dt (Σ A^k BBᵀ A^{kᵀ}) or W_o with (Aᵀ, Cᵀ).
    horizon : float or int, optional
        Finite horizon: time [s] (continuous) or number of steps (discrete). ``None``
        means infinite, which needs a stable A (else ``ModelError`` with the spectral
        abscissa / radius).

    Returns
    -------
    ndarray, shape (n, n)
    """
    lti = _check_lti(lti)
    if kind == "controllability":
        A, BB = lti.A, lti.B @ lti.B.T
    elif kind == "observability":
        A, BB = lti.A.T, lti.C.T @ lti.C
    else:
        raise ModelError(f"kind must be 'controllability' or 'observability', got {kind!r}")
    n = A.shape[0]
    ev = np.linalg.eigvals(A)
    if lti.dt is None:
        if horizon is None:
            a = float(np.max(ev.real))
            if a >= 0:
                raise ModelError(
                    f"infinite-horizon Gramian needs a Hurwitz A (spectral abscissa {a:.3g}); "
                    "give a finite horizon"
                )
            W = sla.solve_continuous_lyapunov(A, -BB)
        else:
            Th = float(horizon)
            if not (np.isfinite(Th) and Th > 0):
                raise ModelError(f"horizon must be positive, got {horizon}")
            # Van Loan: expm([[-A, BBᵀ], [0, Aᵀ]] T) = [[·, F12], [0, F22]], W = F22ᵀ F12
            Z = np.zeros((2 * n, 2 * n))
            Z[:n, :n] = -A
            Z[:n, n:] = BB
            Z[n:, n:] = A.T
            F = sla.expm(Z * Th)
            W = F[n:, n:].T @ F[:n, n:]
    else:
        if horizon is None:
            r = float(np.max(np.abs(ev)))
            if r >= 1:
                raise ModelError(
                    f"infinite-horizon Gramian needs a Schur-stable A (spectral radius "
                    f"{r:.3g}); give a finite horizon"
                )
            W = sla.solve_discrete_lyapunov(A, BB)
        else:
            N = int(horizon)
            if N != horizon or N < 1:
                raise ModelError(f"a discrete horizon is a positive step count, got {horizon}")
            W = np.zeros((n, n))
            P = np.eye(n)
            for _ in range(N):
                W += P @ BB @ P.T
                P = A @ P
    return 0.5 * (W + W.T)


def _rank_test(
    A: NDArray[np.float64],
    B: NDArray[np.float64],
    names: tuple[str, ...],
    kind: str,
    tol: float | None,
    W: NDArray[np.float64] | None,
) -> RankResult:
    n = A.shape[0]
    nrm = float(np.linalg.norm(A, 2))
    Ah = A / nrm if nrm > 0 else A
    blocks = [B]
    for _ in range(n - 1):
        blocks.append(Ah @ blocks[-1])
    Kr = np.hstack(blocks) if B.shape[1] else np.zeros((n, 0))
    if Kr.shape[1]:
        U, s, _ = np.linalg.svd(Kr)
    else:
        U, s = np.eye(n), np.zeros(0)
    smax = float(s[0]) if s.size else 0.0
    thr = tol if tol is not None else max(Kr.shape) * np.finfo(float).eps * max(smax, 1e-300)
    rank = int(np.sum(s > thr))
    D = U[:, rank:].T.copy()
    dirs = []
    for d in D:
        mag = np.abs(d)
        order = np.argsort(-mag, kind="stable")
        dirs.append(tuple(names[i] for i in order if mag[i] >= 0.3 * mag.max()))
    # PBH
    scale = max(1.0, nrm, float(np.linalg.norm(B, 2)) if B.size else 0.0)
    bad = []
    for lam in np.linalg.eigvals(A):
        Mx = np.hstack([lam * np.eye(n) - A, B])
        smin = np.linalg.svd(Mx, compute_uv=False)[-1] if Mx.shape[1] >= n else 0.0
        if smin <= 1e-9 * scale:
            bad.append(lam)
    cond = None
    if W is not None:
        sw = np.linalg.svd(W, compute_uv=False)
        cond = float(sw[0] / sw[-1]) if sw[-1] > 0 else float("inf")
    for arr in (s, D):
        arr.setflags(write=False)
    return RankResult(
        kind=kind,
        rank=rank,
        n_states=n,
        full=rank == n,
        singular_values=s,
        tol=float(thr),
        directions=D,
        direction_states=tuple(dirs),
        modes=np.array(bad, dtype=complex),
        gramian=W,
        gramian_condition=cond,
    )


def controllability(
    lti: LinearModel,
    *,
    tol: float | None = None,
    gramian_horizon: float | int | None = None,
    with_gramian: bool = True,
) -> RankResult:
    """Controllability of an LTI model: rank, uncontrollable directions and modes, Gramian.

    Parameters
    ----------
    lti : LinearModel
        Continuous or discrete.
    tol : float, optional
        Singular-value threshold of the rank (default max(shape) · eps · σ_max).
    gramian_horizon : float or int, optional
        Horizon of the Gramian (:func:`gramian`); by default infinite when A is stable and
        otherwise 1 s (continuous) or n steps (discrete).
    with_gramian : bool
        Compute the Gramian.

    Returns
    -------
    RankResult
    """
    lti = _check_lti(lti)
    W = _auto_gramian(lti, "controllability", gramian_horizon) if with_gramian else None
    return _rank_test(lti.A, lti.B, lti.state_names, "controllability", tol, W)


def observability(
    lti: LinearModel,
    *,
    tol: float | None = None,
    gramian_horizon: float | int | None = None,
    with_gramian: bool = True,
) -> RankResult:
    """Observability of an LTI model (the dual test on (Aᵀ, Cᵀ)).

    Parameters
    ----------
    lti : LinearModel
        Continuous or discrete.
    tol : float, optional
        Singular-value threshold of the rank (default max(shape) · eps · σ_max).
    gramian_horizon : float or int, optional
        Horizon of the observability Gramian (:func:`gramian`); default as in
        :func:`controllability`.
    with_gramian : bool
        Compute the Gramian.

    Returns
    -------
    RankResult
        Its directions are the unobservable ones (null space of the observability matrix).
    """
    lti = _check_lti(lti)
    W = _auto_gramian(lti, "observability", gramian_horizon) if with_gramian else None
    return _rank_test(lti.A.T, lti.C.T, lti.state_names, "observability", tol, W)


def _auto_gramian(lti: LinearModel, kind: str, horizon: float | int | None) -> NDArray:
    if horizon is None:
        ev = np.linalg.eigvals(lti.A)
        stable = np.max(np.abs(ev)) < 1 if lti.dt is not None else np.max(ev.real) < 0
        if not stable:
            horizon = lti.n_states if lti.dt is not None else 1.0
    return gramian(lti, kind, horizon=horizon)  # type: ignore[arg-type]


def _lifted_pair(
    plant: LTPModel | PeriodicDiscreteSystem, n_samples: int | None
) -> PeriodicDiscreteSystem:
    if isinstance(plant, PeriodicDiscreteSystem):
        if n_samples is not None:
            raise ModelError("n_samples applies to an LTPModel, not to a discrete system")
        return plant
    if isinstance(plant, LTPModel):
        return discretize(plant, n_samples=n_samples if n_samples is not None else 16)
    raise ModelError(f"expected an LTPModel or PeriodicDiscreteSystem, got {type(plant)}")


def periodic_controllability(
    plant: LTPModel | PeriodicDiscreteSystem,
    *,
    n_samples: int | None = None,
    tol: float | None = None,
    with_gramian: bool = True,
) -> RankResult:
    """Controllability of a periodic system through its lifting over one period.

    Parameters
    ----------
    plant : LTPModel or PeriodicDiscreteSystem
        An LTP model is discretised with ``n_samples`` (default 16) ZOH sub-intervals per
        period (:func:`ornithopter.linear.discretize`).
    n_samples : int, optional
        Sub-intervals per period for an LTP model.
    tol, with_gramian
        As in :func:`controllability`; the Gramian is that of the lifted pair
        (Φ_L, Γ_L): infinite-horizon when Φ_L is Schur stable, else over n periods.

    Returns
    -------
    RankResult
        Directions named by the plant's state names.
    """
    dsys = _lifted_pair(plant, n_samples)
    L = dsys.lifted()
    lti = LinearModel(L.Phi, L.Gamma, state_names=dsys.state_names, dt=dsys.period)
    return controllability(lti, tol=tol, with_gramian=with_gramian)


def periodic_observability(
    plant: LTPModel | PeriodicDiscreteSystem,
    *,
    n_samples: int | None = None,
    tol: float | None = None,
    with_gramian: bool = True,
) -> RankResult:
    """Observability of a periodic system through its lifting: the pair (Φ_L, C_L) with
    C_L = [C_0 Ψ_0; …; C_{K−1} Ψ_{K−1}] (outputs at the sub-interval starts).

    Parameters
    ----------
    plant : LTPModel or PeriodicDiscreteSystem
        An LTP model is discretised with ``n_samples`` (default 16) sub-intervals.
    n_samples : int, optional
        Sub-intervals per period for an LTP model.
    tol : float, optional
        Rank threshold (:func:`observability`).
    with_gramian : bool
        Compute the lifted observability Gramian.

    Returns
    -------
    RankResult
    """
    dsys = _lifted_pair(plant, n_samples)
    L = dsys.lifted()
    K, n = dsys.n_samples, dsys.n_states
    CL = np.vstack([dsys.C[j] @ L.Psi[j * n : (j + 1) * n] for j in range(K)])
    lti = LinearModel(L.Phi, np.zeros((n, 1)), CL, state_names=dsys.state_names, dt=dsys.period)
    return observability(lti, tol=tol, with_gramian=with_gramian)
