"""Attitude formulas and helpers shared by the oracles, written out from DESIGN.md.

Deliberately independent of ``ornithopter.rotations``: an oracle must not inherit a sign
error from the code it checks.
"""

from __future__ import annotations

import numpy as np

#: Standard gravity [m/s^2] (DESIGN.md).
G0 = 9.80665


def dcm_from_quat(q: np.ndarray) -> np.ndarray:
    """C_nb [-] of a unit quaternion q_nb = (q0, q1, q2, q3), scalar first, Hamilton.

    The matrix is DESIGN.md's R(q) verbatim (Kuipers 1999, eq. 7.8 with scalar first).
    """
    q0, q1, q2, q3 = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (q2**2 + q3**2), 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)],
            [2 * (q1 * q2 + q0 * q3), 1 - 2 * (q1**2 + q3**2), 2 * (q2 * q3 - q0 * q1)],
            [2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1**2 + q2**2)],
        ]
    )


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix [-] of a right-handed rotation by ``angle`` [rad] about ``axis``.

    Rodrigues' formula R = I + sin(a) K + (1 - cos(a)) K^2, K = [axis x].
    """
    k = np.asarray(axis, dtype=float)
    k = k / np.linalg.norm(k)
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * kx + (1.0 - np.cos(angle)) * kx @ kx


def axis_angle_from_matrix(rot: np.ndarray) -> tuple[np.ndarray, float]:
    """Unit axis and angle [rad] of a proper rotation matrix (inverse of ``rodrigues``)."""
    rot = np.asarray(rot, dtype=float)
    cos_a = np.clip((np.trace(rot) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos_a))
    if angle < 1e-12:
        return np.array([1.0, 0.0, 0.0]), 0.0
    if np.pi - angle < 1e-6:
        # near a half turn: the axis is the eigenvector of eigenvalue 1
        w, vecs = np.linalg.eigh((rot + rot.T) / 2.0)
        axis = vecs[:, int(np.argmax(w))]
        return axis / np.linalg.norm(axis), angle
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    return axis / (2.0 * np.sin(angle)), angle


def quat_from_matrix(rot: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the rotation matrix ``rot`` (via axis and angle)."""
    axis, angle = axis_angle_from_matrix(rot)
    return np.concatenate([[np.cos(angle / 2.0)], np.sin(angle / 2.0) * axis])


def quat_times(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p (x) q of scalar-first quaternions."""
    p0, pv = p[0], np.asarray(p[1:])
    q0, qv = q[0], np.asarray(q[1:])
    return np.concatenate([[p0 * q0 - pv @ qv], p0 * qv + q0 * pv + np.cross(pv, qv)])


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    """max|a - b| / max(max|b|, tiny): the error measure used by every oracle test [-]."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))
