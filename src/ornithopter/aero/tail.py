"""Tail: flat-plate normal-force model valid through post-stall and reversed flow.

A low-aspect-ratio flat plate (``kind = "flat_plate"``) on the tail body. Its relative air
velocity is taken at the plate's centroid ``r_c`` (so the pitch rate times the tail lever
arm, the tail's own servo rates and the fuselage motion all enter through the body
velocity of the tail frame)::

    u = -(v_o + omega x r_c - w_b),   V = |u|
    alpha_t = atan2(-u_z, -u_x),  beta_t = asin(-u_y / V)          (tail axes, for output)
    sin(alpha_n) = (u . e_n) / V                                    (incidence to the plate)
    C_N = C_Na sin(alpha_n) cos(alpha_n) + C_D90 sin(alpha_n) |sin(alpha_n)|
    F = q S (C_N e_n + C_D0 u / V),   q = rho V^2 / 2

The first C_N term is the potential (attached) normal force, the second the cross-flow
(separated) normal force of the plate: the normal-force model of low-aspect-ratio wings
(Polhamus, NASA TN D-3767, 1966; the cross-flow term as in Hoerner & Borst, "Fluid-Dynamic
Lift", 1985, ch. 17). ``C_Na`` defaults to the slender-wing value ``pi AR / 2``
(R. T. Jones, NACA Rep. 835, 1946) and ``C_D90`` to 1.17, Hoerner's normal drag of a
square plate ("Fluid-Dynamic Drag", 1965, ch. 3). Because ``cos(alpha_n) >= 0`` the model
is symmetric in forward and reversed flow, as a thin plate is, and continuous over the
whole sphere of flow directions. The normal force acts at the centre of pressure
``x_cp / c = 1/2 - (u . e_c) / (4 V)`` aft of the leading edge (quarter chord in forward
attached flow, mid-chord broadside, three-quarter chord in reversed flow).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["N_PLATE", "PLATE_COLS", "plate_loads_k", "plate_wrenches_add_k"]

PLATE_COLS = {
    "le": slice(0, 3),  # leading-edge midpoint, tail body frame [m]
    "e_c": slice(3, 6),  # chord direction, leading to trailing edge [-]
    "e_n": slice(6, 9),  # plate normal ("up" of the plate) [-]
    "r_c": slice(9, 12),  # centroid [m]
    "chord": 12,  # [m]
    "area": 13,  # [m^2]
    "cn_alpha": 14,  # potential normal-force slope [1/rad]
    "cd90": 15,  # cross-flow normal-force coefficient [-]
    "cd0": 16,  # friction drag [-]
}
N_PLATE = 17


# Hot kernels of the flight RHS: no Python division checks (divisors are validated or
# guarded), FMA contraction and reciprocal multiplication allowed, NaN/inf semantics kept.
_OPTS = {"cache": True, "error_model": "numpy", "fastmath": {"contract", "arcp", "nsz"}}

@njit(cache=True, inline="always")
def _plate_one(tab, k, vox, voy, voz, wx, wy, wz, gx, gy, gz, rho):
    """Force, moment about the body origin, alpha_t, beta_t, V of one plate."""
    rx, ry, rz = tab[k, 9], tab[k, 10], tab[k, 11]
    ux = -(vox + wy * rz - wz * ry - gx)
    uy = -(voy + wz * rx - wx * rz - gy)
    uz = -(voz + wx * ry - wy * rx - gz)
    v2 = ux * ux + uy * uy + uz * uz
    if v2 < 1e-24:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    speed = math.sqrt(v2)
    sn = (ux * tab[k, 6] + uy * tab[k, 7] + uz * tab[k, 8]) / speed
    if sn > 1.0:
        sn = 1.0
    elif sn < -1.0:
        sn = -1.0
    cn_ = math.sqrt(1.0 - sn * sn)
    cn = tab[k, 14] * sn * cn_ + tab[k, 15] * sn * abs(sn)
    q = 0.5 * rho * v2
    fn = q * tab[k, 13] * cn
    fd = q * tab[k, 13] * tab[k, 16] / speed
    xcp = 0.5 - 0.25 * (ux * tab[k, 3] + uy * tab[k, 4] + uz * tab[k, 5]) / speed
    px = tab[k, 0] + xcp * tab[k, 12] * tab[k, 3]
    py = tab[k, 1] + xcp * tab[k, 12] * tab[k, 4]
    pz = tab[k, 2] + xcp * tab[k, 12] * tab[k, 5]
    nx, ny, nz = fn * tab[k, 6], fn * tab[k, 7], fn * tab[k, 8]
    dx, dy, dz = fd * ux, fd * uy, fd * uz
    return (nx + dx, ny + dy, nz + dz,
            (py * nz - pz * ny) + (ry * dz - rz * dy),
            (pz * nx - px * nz) + (rz * dx - rx * dz),
            (px * ny - py * nx) + (rx * dy - ry * dx),
            math.atan2(-uz, -ux), math.asin(max(-1.0, min(1.0, -uy / speed))), speed)


@njit(**_OPTS)
def plate_loads_k(p_body: np.ndarray, p_tab: np.ndarray, body_vel: np.ndarray,
                  wind_b: np.ndarray, rho: float) -> np.ndarray:
    """Compiled flat-plate loads.

    ``p_body`` (n_p,) body of each plate, ``p_tab`` (n_p, N_PLATE) packed plate table
    (``PLATE_COLS``), ``body_vel`` (n_b, 6) [m/s, rad/s] and ``wind_b`` (n_b, 3) [m/s] in
    body axes, ``rho`` [kg/m^3].

    Returns
    -------
    (n_p, 9) float
        Per plate: force (3) [N] and moment about the body frame origin (3) [N m] in the
        body's axes, then alpha_t [rad], beta_t [rad] and local airspeed V [m/s].
    """
    n = p_tab.shape[0]
    out = np.zeros((n, 9))
    for k in range(n):
        b = p_body[k]
        res = _plate_one(p_tab, k, body_vel[b, 0], body_vel[b, 1], body_vel[b, 2],
                         body_vel[b, 3], body_vel[b, 4], body_vel[b, 5], wind_b[b, 0],
                         wind_b[b, 1], wind_b[b, 2], rho)
        for i in range(9):
            out[k, i] = res[i]
    return out


@njit(inline="always", **_OPTS)
def plate_wrenches_add_k(p_body: np.ndarray, p_tab: np.ndarray, body_vel: np.ndarray,
                         wind_b: np.ndarray, rho: float, out: np.ndarray) -> None:
    """Add the plates' wrenches about each body origin to ``out`` (n_b, 6) (no allocation).

    Arguments ``p_body``, ``p_tab``, ``body_vel``, ``wind_b``, ``rho`` as in
    :func:`plate_loads_k`.
    """
    for k in range(p_tab.shape[0]):
        b = p_body[k]
        fx, fy, fz, mx, my, mz, _, _, _ = _plate_one(
            p_tab, k, body_vel[b, 0], body_vel[b, 1], body_vel[b, 2], body_vel[b, 3],
            body_vel[b, 4], body_vel[b, 5], wind_b[b, 0], wind_b[b, 1], wind_b[b, 2], rho)
        out[b, 0] += fx
        out[b, 1] += fy
        out[b, 2] += fz
        out[b, 3] += mx
        out[b, 4] += my
        out[b, 5] += mz
