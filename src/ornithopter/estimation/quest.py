"""QUEST: the optimal quaternion of Wahba's weighted least-squares problem (Shuster & Oh 1981).

Wahba's problem: find the attitude minimising L(A) = ½ Σ_i a_i |b_i − A r_i|², with b_i the
body-axis observations, r_i the same directions in NED and A = C_bn. With the attitude
profile matrix B = Σ a_i b_i r_iᵀ, S = B + Bᵀ, σ = tr B and z = Σ a_i b_i × r_i, the optimal
quaternion is the eigenvector of Davenport's K = [[S − σI, z], [zᵀ, σ]] for its largest
eigenvalue λ_max (see :mod:`ornithopter.estimation.davenport`). QUEST avoids the
eigen-decomposition (equation numbers as in Shuster, M. D. & Oh, S. D., "Three-axis
attitude determination from vector observations", J. Guidance Control 4(1), 1981):

- λ_max is the largest root of the characteristic equation (Eq. 70)
  λ⁴ − (a + b) λ² − c λ + (a b + c σ − d) = 0, with (Eqs. 63, 71)
  κ = tr adj S, Δ = det S, a = σ² − κ, b = σ² + zᵀz, c = Δ + zᵀ S z, d = zᵀ S² z;
  Newton–Raphson from λ₀ = Σ a_i converges in a few steps because L(A_opt) is small.
- The quaternion (vector part first in Shuster's convention) is (Eqs. 66, 68, 69)
  α = λ² − σ² + κ, β = λ − σ, γ = (λ + σ) α − Δ, X = (α I + β S + S²) z, q̄ = (X, γ) / |·|.
- γ → 0 as the rotation angle → 180°; the *method of sequential rotations* (Shuster &
  Oh 1981, §V) then solves for the attitude relative to the reference frame turned 180°
  about x, y or z (which only negates two columns of B) and rotates back.

Shuster's q̄ describes A = C_bn with the "passive" product; the DESIGN.md Hamilton q_nb of
C_nb = Aᵀ is q_nb = (γ, X) / |·| — the same four numbers, scalar first.
"""

from __future__ import annotations

import warnings

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ornithopter.errors import ConvergenceWarning, EstimationError
from ornithopter.estimation._quat import qnormalize

__all__ = ["quest"]

_GAMMA_SWITCH = 0.1  # |q0| below this: use a sequential rotation (Shuster & Oh 1981 §V)


@njit(cache=True, inline="always", error_model="numpy")
def _profile(b, r, w, B):
    for i in range(3):
        for j in range(3):
            B[i, j] = 0.0
    wsum = 0.0
    for i in range(b.shape[0]):
        nb = np.sqrt(b[i, 0] ** 2 + b[i, 1] ** 2 + b[i, 2] ** 2)
        nr = np.sqrt(r[i, 0] ** 2 + r[i, 1] ** 2 + r[i, 2] ** 2)
        s = w[i] / (nb * nr)
        wsum += w[i]
        for p in range(3):
            for c in range(3):
                B[p, c] += s * b[i, p] * r[i, c]
    return wsum


@njit(cache=True, error_model="numpy")
def _solve(B, wsum, q):
    """QUEST on a profile matrix B; writes the unnormalised q_nb = (γ, X) into q.

    Returns (|q4|, |γ|, final |f(λ)| / λ⁴). The unnormalised (X, γ) is the last column of
    adj(λI − K) = f'(λ) q qᵀ, and f'(λ) does not change when the reference frame is
    turned, so |γ| compares candidate sequential rotations fairly."""
    S00 = 2.0 * B[0, 0]
    S11 = 2.0 * B[1, 1]
    S22 = 2.0 * B[2, 2]
    S01 = B[0, 1] + B[1, 0]
    S02 = B[0, 2] + B[2, 0]
    S12 = B[1, 2] + B[2, 1]
    sig = B[0, 0] + B[1, 1] + B[2, 2]
    z0 = B[1, 2] - B[2, 1]
    z1 = B[2, 0] - B[0, 2]
    z2 = B[0, 1] - B[1, 0]
    # kappa = trace of the adjugate of S, Delta = det S  (Eq. 63)
    kap = (S11 * S22 - S12 * S12) + (S00 * S22 - S02 * S02) + (S00 * S11 - S01 * S01)
    det = S00 * (S11 * S22 - S12 * S12) - S01 * (S01 * S22 - S12 * S02) + S02 * (
        S01 * S12 - S11 * S02
    )
    Sz0 = S00 * z0 + S01 * z1 + S02 * z2
    Sz1 = S01 * z0 + S11 * z1 + S12 * z2
    Sz2 = S02 * z0 + S12 * z1 + S22 * z2
    zz = z0 * z0 + z1 * z1 + z2 * z2
    zSz = z0 * Sz0 + z1 * Sz1 + z2 * Sz2
    zS2z = Sz0 * Sz0 + Sz1 * Sz1 + Sz2 * Sz2
    a = sig * sig - kap  # Eq. 71
    bb = sig * sig + zz
    c = det + zSz
    d = zS2z
    k0 = a * bb + c * sig - d
    lam = wsum
    for _ in range(50):  # Newton-Raphson on Eq. 70
        f = ((lam * lam - (a + bb)) * lam - c) * lam + k0
        fp = (4.0 * lam * lam - 2.0 * (a + bb)) * lam - c
        if fp == 0.0:
            break
        step = f / fp
        lam -= step
        if abs(step) <= 1e-15 * abs(lam):
            break
    f = ((lam * lam - (a + bb)) * lam - c) * lam + k0
    alpha = lam * lam - sig * sig + kap  # Eq. 66
    beta = lam - sig
    gam = (lam + sig) * alpha - det
    # X = (alpha I + beta S + S^2) z = alpha z + beta S z + S (S z)   (Eq. 68)
    q[0] = gam
    q[1] = alpha * z0 + beta * Sz0 + (S00 * Sz0 + S01 * Sz1 + S02 * Sz2)
    q[2] = alpha * z1 + beta * Sz1 + (S01 * Sz0 + S11 * Sz1 + S12 * Sz2)
    q[3] = alpha * z2 + beta * Sz2 + (S02 * Sz0 + S12 * Sz1 + S22 * Sz2)
    # (X, γ) is the last column of adj(λI − K) = f'(λ) q qᵀ, so γ = f'(λ) q4²: |q4| follows
    # without dividing by the (possibly vanishing) norm of (X, γ)
    fp = (4.0 * lam * lam - 2.0 * (a + bb)) * lam - c
    scale = max(lam, 1e-300)
    rel = np.sqrt(abs(gam) / abs(fp)) if fp != 0.0 else 0.0
    return rel, abs(gam), abs(f) / scale**4


@njit(cache=True, error_model="numpy")
def _quest_kernel(b, r, w, out, switch):
    n = b.shape[0]
    nr = r.shape[0]
    nw = w.shape[0]
    B = np.empty((3, 3))
    Bt = np.empty((3, 3))
    qt = np.empty(4)
    worst_res = 0.0
    n_rot = 0
    n_degenerate = 0
    for k in range(n):
        rk = r[k if nr > 1 else 0]
        wk = w[k if nw > 1 else 0]
        wsum = _profile(b[k], rk, wk, B)
        rel, gabs, res = _solve(B, wsum, out[k])
        axis = -1
        best = rel
        if rel < switch:
            # sequential rotations: reference frame turned 180 deg about axis i
            for i in range(3):
                for p in range(3):
                    for c in range(3):
                        Bt[p, c] = B[p, c] if c == i else -B[p, c]
                rel_i, gabs_i, res_i = _solve(Bt, wsum, qt)
                if gabs_i > gabs:
                    gabs = gabs_i
                    best = rel_i
                    axis = i
                    res = res_i
            if axis >= 0:
                for p in range(3):
                    for c in range(3):
                        Bt[p, c] = B[p, c] if c == axis else -B[p, c]
                _solve(Bt, wsum, qt)
                # q_nb = (0, e_axis) ⊗ q'_nb
                s, v0, v1, v2 = qt[0], qt[1], qt[2], qt[3]
                if axis == 0:
                    out[k, 0], out[k, 1], out[k, 2], out[k, 3] = -v0, s, -v2, v1
                elif axis == 1:
                    out[k, 0], out[k, 1], out[k, 2], out[k, 3] = -v1, v2, s, -v0
                else:
                    out[k, 0], out[k, 1], out[k, 2], out[k, 3] = -v2, -v1, v0, s
                n_rot += 1
            if best < 1e-8 or not np.isfinite(best):
                n_degenerate += 1
        worst_res = max(worst_res, res)
        qnormalize(out[k])
    return worst_res, n_rot, n_degenerate


def _observations(x: ArrayLike, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[-1] != 3 or arr.shape[1] < 2:
        raise EstimationError(f"{name} must have shape (m, 3) or (N, m, 3) with m >= 2, "
                              f"got {np.shape(x)}")
    if not np.all(np.isfinite(arr)):
        raise EstimationError(f"{name} holds non-finite values")
    if np.any(np.linalg.norm(arr, axis=-1) == 0.0):
        raise EstimationError(f"{name} holds zero vectors")
    return np.ascontiguousarray(arr)


def quest(b: ArrayLike, r: ArrayLike, weights: ArrayLike | None = None) -> np.ndarray:
    """Attitude q_nb solving Wahba's weighted problem by QUEST (Shuster & Oh 1981).

    Parameters
    ----------
    b : array_like, shape (m, 3) or (N, m, 3)
        m ≥ 2 observed directions in body axes per sample [any unit; normalised].
    r : array_like, shape (m, 3) or (N, m, 3)
        The same directions in NED [any unit; normalised]; (m, 3) is shared by all N.
    weights : array_like, shape (m,) or (N, m), optional
        Non-negative weights a_i (e.g. 1/σ_i²; only their ratios matter). Default equal.

    Returns
    -------
    numpy.ndarray, shape (4,) or (N, 4)
        q_nb (Hamilton, scalar first, q0 ≥ 0) minimising Σ a_i |b_i − C_bn r_i|².

    Raises
    ------
    EstimationError
        Bad shapes, non-finite or zero vectors, negative weights, or samples whose
        observations do not determine the attitude (all parallel).

    Warns
    -----
    ConvergenceWarning
        If the Newton iteration leaves a relative residual of the characteristic
        equation above 1e-8 (the value is reported).
    """
    single = np.ndim(b) == 2
    B = _observations(b, "b")
    R = _observations(r, "r")
    n, m = B.shape[:2]
    if R.shape[1] != m or R.shape[0] not in (1, n):
        raise EstimationError(f"r has shape {R.shape}, expected ({m}, 3) or ({n}, {m}, 3)")
    if weights is None:
        W = np.ones((1, m))
    else:
        W = np.asarray(weights, dtype=float)
        W = W[None] if W.ndim == 1 else W
        if W.ndim != 2 or W.shape[1] != m or W.shape[0] not in (1, n):
            raise EstimationError(f"weights has shape {np.shape(weights)}, expected ({m},) "
                                  f"or ({n}, {m})")
        if not np.all(np.isfinite(W)) or np.any(W < 0) or np.any(W.sum(axis=1) <= 0):
            raise EstimationError("weights must be finite, non-negative and not all zero")
        W = np.ascontiguousarray(W)
    out = np.empty((n, 4))
    worst, _, n_deg = _quest_kernel(B, R, W, out, _GAMMA_SWITCH)
    if n_deg:
        raise EstimationError(
            f"quest: {n_deg} of {n} samples have observations that do not determine the "
            "attitude (parallel vectors or zero-weight pairs)"
        )
    if worst > 1e-8:
        warnings.warn(
            f"quest: Newton iteration on the characteristic equation left a relative "
            f"residual of {worst:.2e}",
            ConvergenceWarning,
            stacklevel=2,
        )
    return out[0] if single else out


def warm() -> None:
    """Compile the QUEST kernel."""
    quest(np.eye(3)[:2], np.eye(3)[:2])
