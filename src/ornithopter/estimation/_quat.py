"""Private compiled quaternion / DCM helpers for the estimators' numba kernels.

Conventions as in DESIGN.md and :mod:`ornithopter.rotations`: Hamilton, scalar first,
q_nb rotates body vectors into NED, R(q) = C_nb. These scalar versions exist only so the
kernels can call them; public code uses :mod:`ornithopter.rotations`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ornithopter.rotations import _dcm_entries


@njit(cache=True, inline="always")
def qmul(p, q, out):
    """Hamilton product out = p ⊗ q (out may not alias p or q)."""
    out[0] = p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3]
    out[1] = p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2]
    out[2] = p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1]
    out[3] = p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]


@njit(cache=True, inline="always")
def qnormalize(q):
    """Normalise in place to unit norm with q0 >= 0."""
    n = np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    for i in range(4):
        q[i] /= n


_dcm_entries_k = njit(cache=True, inline="always")(_dcm_entries)


@njit(cache=True, inline="always")
def dcm_from_q(q, C):
    """C = C_nb = R(q) (DESIGN.md; the formula of :func:`ornithopter.rotations.quat_to_dcm`)."""
    e = _dcm_entries_k(q[0], q[1], q[2], q[3])
    for k in range(9):
        C[k // 3, k % 3] = e[k]


@njit(cache=True, inline="always")
def q_from_dcm(C, q):
    """q_nb from C_nb by Shepperd's method (J. Guidance Control 1(3), 1978): the largest
    of the four squared components is computed first, so no division by a small number."""
    tr = C[0, 0] + C[1, 1] + C[2, 2]
    m = tr
    k = 0
    for i in range(3):
        if C[i, i] > m:
            m = C[i, i]
            k = i + 1
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q[0] = 0.25 * s
        q[1] = (C[2, 1] - C[1, 2]) / s
        q[2] = (C[0, 2] - C[2, 0]) / s
        q[3] = (C[1, 0] - C[0, 1]) / s
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + 2.0 * C[0, 0] - tr)
        q[0] = (C[2, 1] - C[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (C[0, 1] + C[1, 0]) / s
        q[3] = (C[0, 2] + C[2, 0]) / s
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + 2.0 * C[1, 1] - tr)
        q[0] = (C[0, 2] - C[2, 0]) / s
        q[1] = (C[0, 1] + C[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (C[1, 2] + C[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + 2.0 * C[2, 2] - tr)
        q[0] = (C[1, 0] - C[0, 1]) / s
        q[1] = (C[0, 2] + C[2, 0]) / s
        q[2] = (C[1, 2] + C[2, 1]) / s
        q[3] = 0.25 * s
    qnormalize(q)


@njit(cache=True, inline="always")
def qexp(rx, ry, rz, out):
    """Unit quaternion of the rotation vector (rx, ry, rz) [rad] (exp map)."""
    a2 = rx * rx + ry * ry + rz * rz
    a = np.sqrt(a2)
    if a < 1e-6:
        c = 1.0 - a2 / 8.0
        s = 0.5 - a2 / 48.0
    else:
        c = np.cos(0.5 * a)
        s = np.sin(0.5 * a) / a
    out[0] = c
    out[1] = s * rx
    out[2] = s * ry
    out[3] = s * rz


def as_vectors(x, name: str, *, n: int | None = None) -> np.ndarray:
    """Validate an (N, 3) or (3,) float array (finite), returned as (N, 3) float64."""
    from ornithopter.errors import EstimationError

    arr = np.asarray(x, dtype=float)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise EstimationError(f"{name} must have shape (3,) or (N, 3), got {np.shape(x)}")
    if n is not None and arr.shape[0] != n:
        raise EstimationError(f"{name} has {arr.shape[0]} samples, expected {n}")
    if not np.all(np.isfinite(arr)):
        raise EstimationError(f"{name} holds non-finite values")
    return np.ascontiguousarray(arr)
