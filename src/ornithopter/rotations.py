"""Attitude kinematics: quaternions, direction cosine matrices, 3-2-1 Euler angles.

Conventions (DESIGN.md "Frames, signs and symbols"):

* Quaternions are Hamilton, scalar first, ``q = (q0, q1, q2, q3)``; conversions return unit
  quaternions with ``q0 >= 0`` (``q`` and ``-q`` are the same attitude).
* The attitude ``q_nb`` rotates body (FRD) vectors into NED: ``x_ned = q (x) x_b (x) q*``,
  i.e. ``x_ned = R(q) x_b`` with ``R(q) = C_nb``::

      R(q) = [[1-2(q2²+q3²), 2(q1q2-q0q3), 2(q1q3+q0q2)],
               [2(q1q2+q0q3), 1-2(q1²+q3²), 2(q2q3-q0q1)],
               [2(q1q3-q0q2), 2(q2q3+q0q1), 1-2(q1²+q2²)]]

* Euler angles are the 3-2-1 (yaw psi, pitch theta, roll phi) sequence, stored as
  ``euler[..., :] = (phi, theta, psi)`` [rad], with ``C_nb = Rz(psi) Ry(theta) Rx(phi)``;
  ``phi, psi`` in (-pi, pi], ``theta`` in [-pi/2, pi/2].

Every function is batched over leading axes (``...``) with numpy broadcasting and never
modifies its inputs. Sources: J. B. Kuipers, *Quaternions and Rotation Sequences*
(Princeton, 1999), ch. 5 and 7 (products, rotation operator, DCM); B. L. Stevens,
F. L. Lewis and E. N. Johnson, *Aircraft Control and Simulation*, 3rd ed. (Wiley, 2016),
sec. 1.3 (3-2-1 Euler angles, quaternion kinematics); S. W. Shepperd, "Quaternion from
rotation matrix", J. Guidance and Control 1(3), 1978 (``dcm_to_quat``); F. L. Markley and
J. L. Crassidis, *Fundamentals of Spacecraft Attitude Determination and Control*
(Springer, 2014), sec. 2.7 and 2.9 (rotation vector exp/log maps, kinematics).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from ornithopter.errors import ModelError

__all__ = [
    "dcm_to_euler",
    "dcm_to_quat",
    "euler_to_dcm",
    "euler_to_quat",
    "quat_angle",
    "quat_conjugate",
    "quat_derivative",
    "quat_from_axis_angle",
    "quat_from_rotvec",
    "quat_multiply",
    "quat_normalize",
    "quat_rotate",
    "quat_to_dcm",
    "quat_to_euler",
    "quat_to_rotvec",
    "skew",
]

#: Tolerance on ``max|C^T C - I|`` accepted by the DCM inputs [-].
DCM_TOLERANCE = 1e-6

# --------------------------------------------------------------------------- validation
def _array(x: ArrayLike, name: str, last: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a numeric array, got {type(x).__name__}") from None
    n = len(last)
    if arr.ndim < n or arr.shape[arr.ndim - n :] != last:
        raise ModelError(f"{name} must have shape (..., {', '.join(map(str, last))}), "
                         f"got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} contains non-finite values")
    return arr


def _quat(q: ArrayLike, name: str = "q") -> np.ndarray:
    return _array(q, name, (4,))


def _vec3(v: ArrayLike, name: str) -> np.ndarray:
    return _array(v, name, (3,))


def _unit_quat(q: ArrayLike, name: str = "q") -> np.ndarray:
    arr = _quat(q, name)
    norm = np.sqrt(np.einsum("...i,...i->...", arr, arr))[..., None]  # faster than linalg.norm
    if np.any(norm < 1e-12):
        raise ModelError(f"{name} has zero norm: not an attitude")
    return arr / norm


def _canonical(q: np.ndarray) -> np.ndarray:
    """Flip the sign of quaternions with q0 < 0 (same attitude).

    For q0 == 0 (half turns) the first nonzero component is made positive, so that every
    attitude has exactly one representative.
    """
    sign = np.zeros(q.shape[:-1])
    for k in range(4):
        sign = np.where(sign == 0.0, np.sign(q[..., k]), sign)
    return np.where(sign[..., None] < 0.0, -q, q)


def _det3(C: np.ndarray) -> np.ndarray:
    return (C[..., 0, 0] * (C[..., 1, 1] * C[..., 2, 2] - C[..., 1, 2] * C[..., 2, 1])
            - C[..., 0, 1] * (C[..., 1, 0] * C[..., 2, 2] - C[..., 1, 2] * C[..., 2, 0])
            + C[..., 0, 2] * (C[..., 1, 0] * C[..., 2, 1] - C[..., 1, 1] * C[..., 2, 0]))


def _dcm(C: ArrayLike, name: str = "C") -> np.ndarray:
    arr = _array(C, name, (3, 3))
    # C^T C = sum_k outer(row_k, row_k), written out (batched matmul of 3x3 is slow)
    gram = sum(arr[..., k, :, None] * arr[..., k, None, :] for k in range(3))
    worst = float(np.abs(gram - np.eye(3)).max()) if arr.size else 0.0
    if worst > DCM_TOLERANCE:
        raise ModelError(f"{name} is not orthonormal: max|C^T C - I| = {worst:.3g} "
                         f"> {DCM_TOLERANCE:g}")
    det = _det3(arr)
    if np.any(det < 0.0):
        raise ModelError(f"{name} is a reflection (det = {float(det.min()):.3g}), not a rotation")
    return arr


# --------------------------------------------------------------------------- algebra
def quat_multiply(p: ArrayLike, q: ArrayLike) -> np.ndarray:
    """Hamilton product ``p (x) q``.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Quaternions, scalar first [-]; broadcast against each other.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        ``(p0 q0 - p.q, p0 q + q0 p + p x q)`` (Kuipers 1999, sec. 5.3). Not normalised
        and no sign convention imposed (it is plain algebra).
    """
    p = _quat(p, "p")
    q = _quat(q, "q")
    p0, pv = p[..., :1], p[..., 1:]
    q0, qv = q[..., :1], q[..., 1:]
    pv, qv = np.broadcast_arrays(pv, qv)
    s = p0 * q0 - np.sum(pv * qv, axis=-1, keepdims=True)
    v = p0 * qv + q0 * pv + np.cross(pv, qv)
    return np.concatenate([s, v], axis=-1)


def quat_conjugate(q: ArrayLike) -> np.ndarray:
    """Conjugate ``q* = (q0, -q1, -q2, -q3)`` (the inverse of a unit quaternion).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions, scalar first [-].

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    q = _quat(q)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_normalize(q: ArrayLike) -> np.ndarray:
    """Unit quaternion with non-negative scalar part representing the same attitude.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Nonzero quaternions [-].

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        ``±q / |q|`` with ``q0 >= 0``.

    Raises
    ------
    ModelError
        On a zero quaternion, a wrong shape or non-finite values.
    """
    return _canonical(_unit_quat(q))


# --------------------------------------------------------------------------- DCM
def quat_to_dcm(q: ArrayLike) -> np.ndarray:
    """Direction cosine matrix ``C_nb = R(q)`` (body -> NED) of DESIGN.md.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Attitude ``q_nb`` [-]; normalised first (the formula is exact for unit ``q``).

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)
        ``R(q)`` such that ``x_ned = R(q) @ x_b`` (Kuipers 1999, eq. 7.4; Stevens et al.
        2016, eq. 1.8-16).
    """
    arr = _quat(q)
    flat = np.ascontiguousarray(arr.reshape(-1, 4))
    C, bad = _quat_to_dcm_k(flat)
    if bad >= 0:
        raise ModelError("q has zero norm: not an attitude")
    return C.reshape((*arr.shape[:-1], 3, 3))


def _dcm_entries(q0, q1, q2, q3):
    """The nine entries of R(q) (module docstring), row by row, for a unit quaternion.

    Plain arithmetic on floats or arrays alike: :func:`quat_to_dcm` calls it on arrays and
    the compiled estimator kernels (``estimation._quat.dcm_from_q``) compile it, so the
    formula exists once.
    """
    q11, q22, q33 = q1 * q1, q2 * q2, q3 * q3
    q01, q02, q03 = q0 * q1, q0 * q2, q0 * q3
    q12, q13, q23 = q1 * q2, q1 * q3, q2 * q3
    return (1.0 - 2.0 * (q22 + q33), 2.0 * (q12 - q03), 2.0 * (q13 + q02),
            2.0 * (q12 + q03), 1.0 - 2.0 * (q11 + q33), 2.0 * (q23 - q01),
            2.0 * (q13 - q02), 2.0 * (q23 + q01), 1.0 - 2.0 * (q11 + q22))


_dcm_entries_c = njit(cache=True, inline="always")(_dcm_entries)


@njit(cache=True)
def _quat_to_dcm_k(q):  # pragma: no cover - compiled
    """R(q / |q|) of each row of q (n, 4); the index of the first zero-norm row or -1."""
    n = q.shape[0]
    out = np.empty((n, 3, 3))
    for k in range(n):
        a, b, c, d = q[k, 0], q[k, 1], q[k, 2], q[k, 3]
        s = math.sqrt(a * a + b * b + c * c + d * d)
        if s < 1e-12:
            return out, k
        e = _dcm_entries_c(a / s, b / s, c / s, d / s)
        for i in range(3):
            for j in range(3):
                out[k, i, j] = e[3 * i + j]
    return out, -1


@njit(cache=True)
def _quat_rotate_k(q, v):  # pragma: no cover - compiled
    """v + 2 q0 (e x v) + 2 e x (e x v) for unit q = row / |row| of q (n, 4), v (n, 3);
    the index of the first zero-norm row or -1."""
    n = q.shape[0]
    out = np.empty((n, 3))
    for k in range(n):
        a, b, c, d = q[k, 0], q[k, 1], q[k, 2], q[k, 3]
        s = math.sqrt(a * a + b * b + c * c + d * d)
        if s < 1e-12:
            return out, k
        q0, e1, e2, e3 = a / s, b / s, c / s, d / s
        v1, v2, v3 = v[k, 0], v[k, 1], v[k, 2]
        t1 = 2.0 * (e2 * v3 - e3 * v2)
        t2 = 2.0 * (e3 * v1 - e1 * v3)
        t3 = 2.0 * (e1 * v2 - e2 * v1)
        out[k, 0] = v1 + q0 * t1 + (e2 * t3 - e3 * t2)
        out[k, 1] = v2 + q0 * t2 + (e3 * t1 - e1 * t3)
        out[k, 2] = v3 + q0 * t3 + (e1 * t2 - e2 * t1)
    return out, -1


def warm() -> None:
    """Compile the batch kernels of :func:`quat_to_dcm` and :func:`quat_rotate`."""
    quat_to_dcm(np.array([1.0, 0.0, 0.0, 0.0]))
    quat_rotate(np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))


def dcm_to_quat(C: ArrayLike) -> np.ndarray:
    """Unit quaternion ``q_nb`` (q0 >= 0) of a rotation matrix ``C_nb``.

    Uses Shepperd's (1978) method: of the four algebraically equivalent formulas the one
    dividing by the largest of ``(1 + tr C, 1 + 2 C11 - tr C, ...)`` is taken, which is
    accurate for every rotation, including 180 degrees.

    Parameters
    ----------
    C : array_like, shape (..., 3, 3)
        Rotation matrices (orthonormal within ``DCM_TOLERANCE``, det +1) [-].

    Returns
    -------
    numpy.ndarray, shape (..., 4)

    Raises
    ------
    ModelError
        If a matrix is not a rotation (the residual ``max|C^T C - I|`` is reported).
    """
    C = _dcm(C)
    shape = C.shape[:-2]
    c = C.reshape(-1, 9)
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = (c[:, i] for i in range(9))
    tr = c00 + c11 + c22
    # 4 q_i^2 for i = 0..3
    cand = np.stack([1.0 + tr, 1.0 + 2.0 * c00 - tr, 1.0 + 2.0 * c11 - tr,
                     1.0 + 2.0 * c22 - tr], axis=-1)
    k = np.argmax(cand, axis=-1)
    q = np.empty((c.shape[0], 4))
    for i in range(4):
        m = k == i
        if not np.any(m):
            continue
        d21, d02, d10 = c21[m] - c12[m], c02[m] - c20[m], c10[m] - c01[m]  # 4 q0 q1, q2, q3
        s01, s02, s12 = c01[m] + c10[m], c02[m] + c20[m], c12[m] + c21[m]  # 4 q1q2, q1q3, q2q3
        big = cand[m, i]
        # row i of 4 q_i q_j
        rows = ((big, d21, d02, d10), (d21, big, s01, s02), (d02, s01, big, s12),
                (d10, s02, s12, big))[i]
        q[m] = np.stack(rows, axis=-1) / (2.0 * np.sqrt(big))[:, None]
    q = q.reshape((*shape, 4))
    return quat_normalize(q)


def quat_rotate(q: ArrayLike, v: ArrayLike) -> np.ndarray:
    """Rotate body vectors into NED: ``q (x) (0, v) (x) q* = R(q) v``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Attitude ``q_nb`` [-] (normalised first).
    v : array_like, shape (..., 3)
        Vectors in body axes [any unit]; broadcast against ``q``.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        The vectors in NED axes [same unit]. Uses ``v + 2 q0 (e x v) + 2 e x (e x v)``
        (Kuipers 1999, sec. 5.13), algebraically equal to ``R(q) v``.
    """
    q = _quat(q)
    v = _vec3(v, "v")
    shape = np.broadcast_shapes(q.shape[:-1], v.shape[:-1])
    qf = np.ascontiguousarray(np.broadcast_to(q, (*shape, 4)).reshape(-1, 4))
    vf = np.ascontiguousarray(np.broadcast_to(v, (*shape, 3)).reshape(-1, 3))
    out, bad = _quat_rotate_k(qf, vf)
    if bad >= 0:
        raise ModelError("q has zero norm: not an attitude")
    return out.reshape((*shape, 3))


# --------------------------------------------------------------------------- Euler 3-2-1
def euler_to_dcm(euler: ArrayLike) -> np.ndarray:
    """``C_nb = Rz(psi) Ry(theta) Rx(phi)`` of 3-2-1 Euler angles.

    Parameters
    ----------
    euler : array_like, shape (..., 3)
        ``(phi, theta, psi)`` roll, pitch, yaw [rad].

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)
        Body -> NED rotation (Stevens et al. 2016, eq. 1.3-20 transposed).
    """
    e = _vec3(euler, "euler")
    sf, cf = np.sin(e[..., 0]), np.cos(e[..., 0])
    st, ct = np.sin(e[..., 1]), np.cos(e[..., 1])
    sp, cp = np.sin(e[..., 2]), np.cos(e[..., 2])
    C = np.empty((*e.shape[:-1], 3, 3))
    C[..., 0, 0] = ct * cp
    C[..., 0, 1] = sf * st * cp - cf * sp
    C[..., 0, 2] = cf * st * cp + sf * sp
    C[..., 1, 0] = ct * sp
    C[..., 1, 1] = sf * st * sp + cf * cp
    C[..., 1, 2] = cf * st * sp - sf * cp
    C[..., 2, 0] = -st
    C[..., 2, 1] = sf * ct
    C[..., 2, 2] = cf * ct
    return C


def _wrap(a: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def _euler_from_unit_quat(q: np.ndarray) -> np.ndarray:
    """3-2-1 angles of unit quaternions, accurate at and near gimbal lock.

    With q = q_z(psi) q_y(theta) q_x(phi) one has
    (q0 + q2, q1 - q3) = (c + s) (cos, sin)((phi - psi)/2) and
    (q0 - q2, q1 + q3) = (c - s) (cos, sin)((phi + psi)/2), c, s = cos, sin(theta/2).
    Near theta = +pi/2 (delta = pi/2 - theta) the second pair is O(delta) and phi + psi
    loses ~eps/delta, but the pair enters R(q) multiplied by delta, so the rotation is
    reproduced to rounding everywhere (unlike atan2(C32, C33), which loses eps/cos theta).
    Exactly at lock (pair norm < 1e-15, an O(1e-15) change) phi = 0 is returned.
    """
    q0, q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    c32 = 2.0 * (q2 * q3 + q0 * q1)
    c33 = 1.0 - 2.0 * (q1 * q1 + q2 * q2)
    theta = np.arctan2(-2.0 * (q1 * q3 - q0 * q2), np.hypot(c32, c33))
    diff = 2.0 * np.arctan2(q1 - q3, q0 + q2)  # phi - psi
    summ = 2.0 * np.arctan2(q1 + q3, q0 - q2)  # phi + psi
    up = np.hypot(q0 - q2, q1 + q3) < 1e-15  # theta = +pi/2: only phi - psi defined
    down = np.hypot(q0 + q2, q1 - q3) < 1e-15  # theta = -pi/2: only phi + psi defined
    phi = np.where(up | down, 0.0, 0.5 * (summ + diff))
    psi = np.where(up, -diff, np.where(down, summ, 0.5 * (summ - diff)))
    return np.stack([_wrap(phi), theta, _wrap(psi)], axis=-1)


def dcm_to_euler(C: ArrayLike) -> np.ndarray:
    """3-2-1 Euler angles ``(phi, theta, psi)`` [rad] of ``C_nb``.

    ``theta = atan2(-C31, hypot(C32, C33))`` (accurate up to +-pi/2); ``phi -+ psi`` from
    the half-angle sums of the quaternion (via Shepperd's ``dcm_to_quat``), which keeps
    the returned angles reproducing the attitude to rounding also near gimbal lock.
    Exactly at lock only ``phi -+ psi`` is defined and ``phi = 0`` is returned
    (Stevens et al. 2016, sec. 1.3; Kuipers 1999, sec. 7.7).

    Parameters
    ----------
    C : array_like, shape (..., 3, 3)
        Rotation matrices [-].

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        ``phi, psi`` in (-pi, pi], ``theta`` in [-pi/2, pi/2] [rad].
    """
    return _euler_from_unit_quat(dcm_to_quat(C))


def euler_to_quat(euler: ArrayLike) -> np.ndarray:
    """Unit quaternion ``q_nb = q_z(psi) (x) q_y(theta) (x) q_x(phi)`` (q0 >= 0).

    Parameters
    ----------
    euler : array_like, shape (..., 3)
        ``(phi, theta, psi)`` [rad].

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        (Kuipers 1999, eq. 7.18; Stevens et al. 2016, eq. 1.8-18.)
    """
    e = _vec3(euler, "euler")
    sf, cf = np.sin(0.5 * e[..., 0]), np.cos(0.5 * e[..., 0])
    st, ct = np.sin(0.5 * e[..., 1]), np.cos(0.5 * e[..., 1])
    sp, cp = np.sin(0.5 * e[..., 2]), np.cos(0.5 * e[..., 2])
    q = np.stack([
        cf * ct * cp + sf * st * sp,
        sf * ct * cp - cf * st * sp,
        cf * st * cp + sf * ct * sp,
        cf * ct * sp - sf * st * cp,
    ], axis=-1)
    return _canonical(q)


def quat_to_euler(q: ArrayLike) -> np.ndarray:
    """3-2-1 Euler angles ``(phi, theta, psi)`` [rad] of ``q_nb`` (see ``dcm_to_euler``).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Attitude [-] (normalised first).

    Returns
    -------
    numpy.ndarray, shape (..., 3)
    """
    return _euler_from_unit_quat(_unit_quat(q))


# --------------------------------------------------------------------------- vectors
def skew(v: ArrayLike) -> np.ndarray:
    """Cross-product matrix: ``skew(v) @ w == np.cross(v, w)``.

    Parameters
    ----------
    v : array_like, shape (..., 3)

    Returns
    -------
    numpy.ndarray, shape (..., 3, 3)
        ``[[0, -v3, v2], [v3, 0, -v1], [-v2, v1, 0]]``.
    """
    v = _vec3(v, "v")
    S = np.zeros((*v.shape[:-1], 3, 3))
    S[..., 0, 1] = -v[..., 2]
    S[..., 0, 2] = v[..., 1]
    S[..., 1, 0] = v[..., 2]
    S[..., 1, 2] = -v[..., 0]
    S[..., 2, 0] = -v[..., 1]
    S[..., 2, 1] = v[..., 0]
    return S


def quat_from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> np.ndarray:
    """Quaternion of a right-handed rotation by ``angle`` about ``axis``.

    Parameters
    ----------
    axis : array_like, shape (..., 3)
        Rotation axis [-]; normalised here, must be nonzero.
    angle : array_like, shape (...)
        Rotation angle [rad]; broadcast against ``axis[..., 0]``.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        ``(cos(angle/2), sin(angle/2) n)``, sign-flipped to q0 >= 0 (Kuipers 1999, sec. 5.8).

    Raises
    ------
    ModelError
        On a zero axis.
    """
    axis = _vec3(axis, "axis")
    try:
        angle = np.asarray(angle, dtype=float)
    except (TypeError, ValueError):
        raise ModelError("angle must be numeric") from None
    if not np.all(np.isfinite(angle)):
        raise ModelError("angle contains non-finite values")
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise ModelError("axis has zero length")
    n = axis / norm
    h = 0.5 * angle[..., None]
    n, h = np.broadcast_arrays(n, h)
    q = np.concatenate([np.cos(h[..., :1]), np.sin(h) * n], axis=-1)
    return _canonical(q)


def quat_from_rotvec(rv: ArrayLike) -> np.ndarray:
    """Exponential map: quaternion of the rotation vector ``rv = angle * axis``.

    Parameters
    ----------
    rv : array_like, shape (..., 3)
        Rotation vectors [rad].

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        ``(cos(|rv|/2), sin(|rv|/2) rv/|rv|)`` with q0 >= 0; the series
        ``sin(x/2)/x = 1/2 - x^2/48`` is used at small angles (Markley & Crassidis 2014,
        eq. 2.71).
    """
    rv = _vec3(rv, "rv")
    a = np.linalg.norm(rv, axis=-1, keepdims=True)
    small = a < 1e-6
    safe = np.where(small, 1.0, a)
    f = np.where(small, 0.5 - a * a / 48.0, np.sin(0.5 * safe) / safe)
    q = np.concatenate([np.cos(0.5 * a), f * rv], axis=-1)
    return _canonical(q)


def quat_to_rotvec(q: ArrayLike) -> np.ndarray:
    """Logarithmic map: rotation vector [rad] of the attitude ``q`` (angle in [0, pi]).

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Attitude [-] (normalised and sign-fixed to q0 >= 0 first, so the shorter of the two
        equivalent rotations is returned).

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        ``2 atan2(|e|, q0) e / |e|`` (Markley & Crassidis 2014, eq. 2.72).
    """
    q = quat_normalize(q)
    e = q[..., 1:]
    n = np.linalg.norm(e, axis=-1, keepdims=True)
    small = n < 1e-8
    safe = np.where(small, 1.0, n)
    # small |e| implies q0 ~ 1 (unit q, q0 >= 0), so 2 / q0 is safe there
    q0 = np.where(small, q[..., :1], 1.0)
    f = np.where(small, 2.0 / q0, 2.0 * np.arctan2(n, q[..., :1]) / safe)
    return f * e


def quat_angle(q1: ArrayLike, q2: ArrayLike) -> np.ndarray:
    """Angle [rad] of the rotation taking attitude ``q1`` to ``q2`` (``q == -q`` aware).

    Parameters
    ----------
    q1, q2 : array_like, shape (..., 4)
        Attitudes [-] (normalised first); broadcast against each other.

    Returns
    -------
    numpy.ndarray, shape (...)
        ``2 atan2(|vec(dq)|, |dq0|)`` with ``dq = q1* (x) q2``, in [0, pi]; the atan2 form is
        accurate at small angles, unlike ``2 acos(|q1 . q2|)``.
    """
    a = _unit_quat(q1, "q1")
    b = _unit_quat(q2, "q2")
    dq = quat_multiply(quat_conjugate(a), b)
    return 2.0 * np.arctan2(np.linalg.norm(dq[..., 1:], axis=-1), np.abs(dq[..., 0]))


def quat_derivative(q: ArrayLike, omega_b: ArrayLike) -> np.ndarray:
    """Quaternion kinematics ``q_dot = 1/2 q (x) (0, omega_b)``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Attitude ``q_nb`` [-] (used as given: the map is linear in q).
    omega_b : array_like, shape (..., 3)
        Angular velocity of the body relative to NED, in body axes [rad/s].

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        ``q_dot`` [1/s] (Stevens et al. 2016, eq. 1.8-15; DESIGN.md).
    """
    q = _quat(q)
    w = _vec3(omega_b, "omega_b")
    w4 = np.concatenate([np.zeros((*w.shape[:-1], 1)), w], axis=-1)
    return 0.5 * quat_multiply(q, w4)
