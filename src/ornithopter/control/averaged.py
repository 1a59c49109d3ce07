"""LQR on an LTI model (typically the stroke-averaged model of an LTP system).

Continuous: minimise ∫ (xᵀQx + uᵀRu + 2xᵀNu) dt; u = −Kx, K = R⁻¹(BᵀP + Nᵀ), with P the
stabilising solution of AᵀP + PA − (PB + N)R⁻¹(BᵀP + Nᵀ) + Q = 0. Discrete: minimise
Σ (xᵀQx + uᵀRu + 2xᵀNu); K = (R + BᵀPB)⁻¹(BᵀPA + Nᵀ) with
AᵀPA − P − (AᵀPB + N)(R + BᵀPB)⁻¹(BᵀPA + Nᵀ) + Q = 0 (Anderson & Moore, *Optimal
Control: Linear Quadratic Methods*, 1990, ch. 2–3). Both are solved by python-control
(``control.lqr`` / ``control.dlqr``); the Riccati residual is reported and checked.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ornithopter.control._weights import weight
from ornithopter.errors import ConvergenceError, IllConditionedWarning, ModelError
from ornithopter.linear.ltp import LinearModel

__all__ = ["LQRResult", "dlqr", "lqr"]


@dataclass(frozen=True, eq=False)
class LQRResult:
    """An LQ regulator u = −K x.

    Attributes
    ----------
    K : ndarray, shape (m, n)
        State-feedback gain [input units per state unit].
    P : ndarray, shape (n, n)
        Riccati solution: the optimal cost from x₀ is x₀ᵀ P x₀.
    closed_loop_eigenvalues : ndarray of complex
        eig(A − BK).
    residual : float
        ‖Riccati residual‖_F / max(‖Q‖_F, ‖AᵀP‖_F).
    dt : float or None
        Sample time [s] of a discrete design, None for continuous.
    state_names, input_names : tuple of str
    """

    K: NDArray[np.float64]
    P: NDArray[np.float64]
    closed_loop_eigenvalues: NDArray[np.complex128]
    residual: float
    dt: float | None
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]


def _riccati_residual(A, B, Q, R, N, P, dt) -> float:
    if dt is None:
        res = A.T @ P + P @ A - (P @ B + N) @ np.linalg.solve(R, B.T @ P + N.T) + Q
    else:
        res = (A.T @ P @ A - P
               - (A.T @ P @ B + N) @ np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A + N.T) + Q)
    scale = max(np.linalg.norm(Q), np.linalg.norm(A.T @ P), 1e-300)
    return float(np.linalg.norm(res) / scale)


def _design(lti: LinearModel, Q, R, N, discrete: bool) -> LQRResult:
    import control

    if not isinstance(lti, LinearModel):
        raise ModelError(
            f"expected a LinearModel, got {type(lti).__name__} (use ltp.averaged() for an "
            "LTP model, or periodic_lqr for the periodic design)"
        )
    if discrete and lti.dt is None:
        raise ModelError("dlqr needs a discrete LinearModel (dt set); use lqr")
    if not discrete and lti.dt is not None:
        raise ModelError("lqr needs a continuous LinearModel; use dlqr for dt set")
    n, m = lti.n_states, lti.n_inputs
    Qw = weight(Q, n, "Q", definite=False)
    Rw = weight(R, m, "R", definite=True)
    Nw = np.zeros((n, m)) if N is None else np.asarray(N, dtype=float)
    if Nw.shape != (n, m):
        raise ModelError(f"N must have shape ({n}, {m}), got {Nw.shape}")
    try:
        fn = control.dlqr if discrete else control.lqr
        K, P, _ = fn(lti.A, lti.B, Qw, Rw, Nw)
    except Exception as exc:  # python-control raises several types for non-stabilisable
        raise ConvergenceError(
            f"no stabilising Riccati solution (is (A, B) stabilisable and (A, Q) detectable "
            f"on the unit circle / imaginary axis?): {exc}"
        ) from exc
    K = np.asarray(K, dtype=float)
    P = np.asarray(P, dtype=float)
    resid = _riccati_residual(lti.A, lti.B, Qw, Rw, Nw, P, lti.dt)
    if resid > 1e-8:
        warnings.warn(
            f"LQR Riccati residual {resid:.3g} (relative) is large; condition number of R "
            f"{np.linalg.cond(Rw):.3g}",
            IllConditionedWarning,
            stacklevel=3,
        )
    for arr in (K, P):
        arr.setflags(write=False)
    return LQRResult(
        K=K,
        P=P,
        closed_loop_eigenvalues=np.linalg.eigvals(lti.A - lti.B @ K),
        residual=resid,
        dt=lti.dt,
        state_names=lti.state_names,
        input_names=lti.input_names,
    )


def lqr(
    lti: LinearModel, Q: ArrayLike, R: ArrayLike, *, N: ArrayLike | None = None
) -> LQRResult:
    """Continuous-time LQR (python-control ``lqr``) on an LTI model, e.g. ``ltp.averaged()``.

    Parameters
    ----------
    lti : LinearModel
        Continuous model (``dt is None``).
    Q : array_like
        State weight (n, n), a diagonal (n,) or a scalar; symmetric positive semidefinite.
    R : array_like
        Input weight (m, m), (m,) or scalar; symmetric positive definite.
    N : array_like, optional
        Cross weight (n, m).

    Returns
    -------
    LQRResult
    """
    return _design(lti, Q, R, N, discrete=False)


def dlqr(
    lti: LinearModel, Q: ArrayLike, R: ArrayLike, *, N: ArrayLike | None = None
) -> LQRResult:
    """Discrete-time LQR (python-control ``dlqr``) on a discrete LTI model.

    Parameters
    ----------
    lti : LinearModel
        Discrete model (``dt`` set).
    Q : array_like
        State weight per sample (n, n), (n,) or scalar; PSD.
    R : array_like
        Input weight per sample (m, m), (m,) or scalar; PD.
    N : array_like, optional
        Cross weight (n, m).

    Returns
    -------
    LQRResult
    """
    return _design(lti, Q, R, N, discrete=True)
