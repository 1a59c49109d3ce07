"""TRIAD attitude determination from two vector pairs (Black 1964).

Given two non-parallel directions measured in body axes (b1, b2) and known in NED
(r1, r2), build an orthonormal triad from each pair,

    t1 = v1 / |v1|,  t2 = (v1 × v2) / |v1 × v2|,  t3 = t1 × t2,

and the attitude is C_nb = [t1ʳ t2ʳ t3ʳ] [t1ᵇ t2ᵇ t3ᵇ]ᵀ, which maps b1 exactly onto r1 and
puts b2 in the plane of (r1, r2) (Black, H. D., "A passive system for determining the
attitude of a satellite", AIAA J. 2(7), 1964; Shuster, M. D. & Oh, S. D., "Three-axis
attitude determination from vector observations", J. Guidance Control 4(1), 1981, §II).
The first pair is therefore trusted fully (put the more accurate sensor first: under
flapping, usually the magnetometer, unless it is disturbed).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ornithopter.errors import EstimationError
from ornithopter.estimation._quat import as_vectors, q_from_dcm

__all__ = ["triad"]


@njit(cache=True)
def _triad_kernel(b1, b2, r1, r2, out, min_sin):
    n = b1.shape[0]
    C = np.empty((3, 3))
    tb = np.empty((3, 3))
    tr = np.empty((3, 3))
    n_bad = 0
    for k in range(n):
        for which in range(2):
            v1 = b1[k] if which == 0 else r1[k]
            v2 = b2[k] if which == 0 else r2[k]
            t = tb if which == 0 else tr
            n1 = np.sqrt(v1[0] ** 2 + v1[1] ** 2 + v1[2] ** 2)
            n2 = np.sqrt(v2[0] ** 2 + v2[1] ** 2 + v2[2] ** 2)
            cx = v1[1] * v2[2] - v1[2] * v2[1]
            cy = v1[2] * v2[0] - v1[0] * v2[2]
            cz = v1[0] * v2[1] - v1[1] * v2[0]
            nc = np.sqrt(cx * cx + cy * cy + cz * cz)
            if not (nc > min_sin * n1 * n2):
                n_bad += 1
                nc = np.inf
            t[0, 0] = v1[0] / n1
            t[1, 0] = v1[1] / n1
            t[2, 0] = v1[2] / n1
            t[0, 1] = cx / nc
            t[1, 1] = cy / nc
            t[2, 1] = cz / nc
            t[0, 2] = t[1, 0] * t[2, 1] - t[2, 0] * t[1, 1]
            t[1, 2] = t[2, 0] * t[0, 1] - t[0, 0] * t[2, 1]
            t[2, 2] = t[0, 0] * t[1, 1] - t[1, 0] * t[0, 1]
        for i in range(3):
            for j in range(3):
                C[i, j] = tr[i, 0] * tb[j, 0] + tr[i, 1] * tb[j, 1] + tr[i, 2] * tb[j, 2]
        q_from_dcm(C, out[k])
    return n_bad


def triad(b1: ArrayLike, b2: ArrayLike, r1: ArrayLike, r2: ArrayLike) -> np.ndarray:
    """Attitude q_nb from two vector observations by TRIAD (Black 1964).

    Parameters
    ----------
    b1, b2 : array_like, shape (3,) or (N, 3)
        The two observed directions in body axes [any unit; normalised internally].
        ``b1`` is matched exactly; ``b2`` only fixes the rotation about it.
    r1, r2 : array_like, shape (3,) or (N, 3)
        The same directions in NED [any unit]; broadcast against N when given once.

    Returns
    -------
    numpy.ndarray, shape (4,) or (N, 4)
        q_nb (Hamilton, scalar first, q0 ≥ 0) with C_nb b1 ∥ r1.

    Raises
    ------
    EstimationError
        Non-finite or mismatched inputs, or (nearly) parallel pairs (angle below 0.01°),
        where the rotation about the common direction is undetermined.

    Examples
    --------
    >>> import numpy as np
    >>> from ornithopter.estimation import triad
    >>> q = triad([0, 0, 1], [1, 0, 0], [0, 0, 1], [1, 0, 0])
    >>> np.allclose(q, [1, 0, 0, 0])
    True
    """
    single = all(np.ndim(v) == 1 for v in (b1, b2, r1, r2))
    B1 = as_vectors(b1, "b1")
    n = max(B1.shape[0], *(np.atleast_2d(v).shape[0] for v in (b2, r1, r2)))
    B1 = _broadcast(B1, n, "b1")
    B2 = _broadcast(as_vectors(b2, "b2"), n, "b2")
    R1 = _broadcast(as_vectors(r1, "r1"), n, "r1")
    R2 = _broadcast(as_vectors(r2, "r2"), n, "r2")
    out = np.empty((n, 4))
    n_bad = _triad_kernel(B1, B2, R1, R2, out, np.sin(np.deg2rad(0.01)))
    if n_bad:
        raise EstimationError(
            f"triad: {n_bad} of {2 * n} vector pairs are zero or (nearly) parallel "
            "(angle < 0.01 deg); the rotation about them is undetermined"
        )
    return out[0] if single else out


def _broadcast(arr: np.ndarray, n: int, name: str) -> np.ndarray:
    if arr.shape[0] == n:
        return arr
    if arr.shape[0] == 1:
        return np.ascontiguousarray(np.broadcast_to(arr, (n, 3)))
    raise EstimationError(f"{name} has {arr.shape[0]} samples, expected 1 or {n}")


def warm() -> None:
    """Compile the TRIAD kernel."""
    triad(np.eye(3)[:2], np.eye(3)[1:], np.eye(3)[:2], np.eye(3)[1:])
