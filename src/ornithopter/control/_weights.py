"""Validation of LQ weight matrices (internal)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ornithopter.errors import ModelError


def weight(W: ArrayLike, n: int, name: str, *, definite: bool) -> NDArray[np.float64]:
    """A symmetric (n, n) weight from a matrix, a diagonal vector or a scalar; positive
    semidefinite, or positive definite when ``definite``."""
    arr = np.asarray(W, dtype=float)
    if arr.ndim == 0:
        arr = float(arr) * np.eye(n)
    elif arr.ndim == 1:
        if arr.shape != (n,):
            raise ModelError(f"{name} as a diagonal must have {n} entries, got {arr.shape}")
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise ModelError(f"{name} must have shape ({n}, {n}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} contains non-finite values")
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(arr).max())):
        raise ModelError(f"{name} must be symmetric")
    arr = 0.5 * (arr + arr.T)
    ev = np.linalg.eigvalsh(arr) if n else np.zeros(0)
    floor = -1e-12 * max(1.0, float(np.abs(ev).max()) if n else 1.0)
    if definite and n and ev.min() <= 0:
        raise ModelError(f"{name} must be positive definite (smallest eigenvalue {ev.min():.3g})")
    if n and ev.min() < floor:
        raise ModelError(
            f"{name} must be positive semidefinite (smallest eigenvalue {ev.min():.3g})"
        )
    return arr


def periodic_weight(
    W: ArrayLike, K: int, n: int, name: str, *, definite: bool
) -> NDArray[np.float64]:
    """(K, n, n) weights: one matrix for every sample, or one per sample."""
    arr = np.asarray(W, dtype=float)
    if arr.ndim == 3:
        if arr.shape[0] != K:
            raise ModelError(f"{name} must have {K} matrices, got {arr.shape[0]}")
        return np.stack(
            [weight(a, n, f"{name}[{k}]", definite=definite) for k, a in enumerate(arr)]
        )
    return np.broadcast_to(weight(arr, n, name, definite=definite), (K, n, n)).copy()
