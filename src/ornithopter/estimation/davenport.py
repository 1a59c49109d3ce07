"""Davenport's q-method: Wahba's problem as a 4×4 symmetric eigenproblem (reference solver).

With B = Σ a_i b_i r_iᵀ, S = B + Bᵀ, σ = tr B, z = Σ a_i b_i × r_i, the gain function
g(q̄) = q̄ᵀ K q̄ of K = [[S − σI, z], [zᵀ, σ]] is maximised by the eigenvector of the
largest eigenvalue (Davenport, P. B., "A vector approach to the algebra of rotations with
applications", NASA TN D-4696, 1968; Markley, F. L. & Crassidis, J. L., *Fundamentals of
Spacecraft Attitude Determination and Control*, Springer 2014, §5.5.3). It is slower than
QUEST but exact up to the symmetric eigensolver (LAPACK ``syevd``), with no singularity at
180°, and so serves as the reference in tests. The eigenvector (X, q4) in Shuster's
vector-first convention is q_nb = (q4, X) scalar first (see :mod:`.quest`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ornithopter.errors import EstimationError
from ornithopter.estimation.quest import _observations

__all__ = ["davenport"]


def davenport(b: ArrayLike, r: ArrayLike, weights: ArrayLike | None = None) -> np.ndarray:
    """Attitude q_nb from m ≥ 2 vector pairs by Davenport's q-method.

    Parameters
    ----------
    b : array_like, shape (m, 3) or (N, m, 3)
        Body-axis observations [any unit; normalised].
    r : array_like, shape (m, 3) or (N, m, 3)
        NED references [any unit; normalised].
    weights : array_like, shape (m,) or (N, m), optional
        Non-negative weights; default equal.

    Returns
    -------
    numpy.ndarray, shape (4,) or (N, 4)
        q_nb, scalar first, q0 ≥ 0.

    Raises
    ------
    EstimationError
        Bad input, or a repeated largest eigenvalue (attitude not determined).
    """
    single = np.ndim(b) == 2
    bb = _observations(b, "b")
    rr = _observations(r, "r")
    n, m = bb.shape[:2]
    rr = np.broadcast_to(rr, (n, m, 3))
    w = np.ones(m) if weights is None else np.asarray(weights, dtype=float)
    w = np.broadcast_to(w, (n, m))
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise EstimationError("weights must be finite and non-negative")
    bu = bb / np.linalg.norm(bb, axis=-1, keepdims=True)
    ru = rr / np.linalg.norm(rr, axis=-1, keepdims=True)
    B = np.einsum("ni,nip,niq->npq", w, bu, ru)
    S = B + np.swapaxes(B, 1, 2)
    sig = np.trace(B, axis1=1, axis2=2)
    z = np.einsum("ni,nij->nj", w, np.cross(bu, ru))
    K = np.zeros((n, 4, 4))
    K[:, :3, :3] = S - sig[:, None, None] * np.eye(3)
    K[:, :3, 3] = z
    K[:, 3, :3] = z
    K[:, 3, 3] = sig
    lam, vec = np.linalg.eigh(K)
    gap = lam[:, 3] - lam[:, 2]
    if np.any(gap <= 1e-10 * np.maximum(np.abs(lam[:, 3]), 1e-300)):
        raise EstimationError(
            f"davenport: largest eigenvalue repeated in {int(np.sum(gap <= 1e-10))} samples "
            "(attitude not determined by the observations)"
        )
    v = vec[:, :, 3]
    q = np.column_stack([v[:, 3], v[:, 0], v[:, 1], v[:, 2]])
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q[0] if single else q
