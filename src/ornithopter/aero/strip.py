"""Quasi-steady strip (blade-element) model of a flapping wing.

Each wing surface (``kind = "strip_wing"``) is cut into ``n_strips`` spanwise strips
between its root and tip leading-edge points. Strip ``k`` has its reference point on the
quarter-chord line, chord ``c_k`` and width ``dy_k``. Its velocity relative to the air, in
the wing body's axes, is (Grauer & Hubbard 2013, ch. 4; blade-element theory as in
Leishman, "Principles of Helicopter Aerodynamics", 2nd ed., sec. 3.2)::

    v_k = v_o + omega x r_k - w_b

with ``v_o`` the velocity of the wing frame's origin and ``omega`` its angular velocity
(from the multibody kinematics, flapping velocity included) and ``w_b`` the wind in the
same axes. The spanwise component is discarded (independence principle of swept strips);
with ``u = -(v_k - (v_k . e_s) e_s)`` the relative air velocity and ``(e_c, e_n)`` the
chord (leading to trailing edge) and upward normal of the section::

    alpha = atan2(u . e_n, u . e_c) + twist_k(phase)            in (-pi, pi]
    F_k = q_k c_k dy_k (C_L e_L + C_D u / |u|),  q_k = rho |u|^2 / 2
    e_L = -sin(alpha_g) e_c + cos(alpha_g) e_n                  (perpendicular to u)
    M_k = q_k c_k^2 dy_k C_m e_p,  e_p = e_n x e_c             (nose-up axis)

with the section curves of :mod:`ornithopter.aero.sections`. The wrench of the wing about
its frame origin is ``sum_k [F_k; r_k x F_k + M_k]``.

Twist (the sails twist along the span over the stroke): a nose-up section rotation that
grows linearly from root to tip, ``twist_k = eta_k (twist_mean + twist_amplitude
cos(2 pi phase - twist_phase))`` with ``eta_k`` the strip's spanwise fraction and
``phase`` the stroke phase (0 at the top of the stroke). Quasi-steady: the twist rate's
own contribution to the section velocity is neglected.

Added mass (optional): the non-circulatory normal force of a thin plate section,
``dF = -rho pi c^2 / 4 dy (a_n)`` acting at mid-chord with ``a_n`` the normal
acceleration of the mid-chord point, and the pitch added inertia ``rho pi c^4 / 128 dy``
about the mid-chord (Theodorsen 1935, NACA Rep. 496, the non-circulatory terms with the
pitch axis at mid-chord; Sedov; Leishman sec. 10.7). Because ``a_n`` depends on the
unknown accelerations, it is *not* computed as a load: :func:`strip_added_mass_k` returns
per-body 6x6 added-mass matrices ``M_a,b`` with the wrench ``-M_a,b d/dt[v_o; omega]`` (body
axis derivative). The equations of motion gain ``sum_b J_b^T M_a,b J_b`` in the mass matrix
and ``sum_b J_b^T M_a,b Jdot_b v`` in the bias (:func:`added_mass_terms_k`), which keeps the
right-hand side explicit (no implicit loop); the flight model
(:mod:`ornithopter.sim.flight`) evaluates the same terms recursively on its fuselage rows.
The velocity-dependent (Munk) part of the added-mass force and the air's own acceleration
(the rate of change of a gust) are neglected.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ornithopter.aero.sections import N_SECTION, section_sincos_k

__all__ = [
    "N_STRIP",
    "STRIP_COLS",
    "added_mass_terms_k",
    "strip_added_mass_k",
    "strip_loads_k",
    "strip_wrenches_add_k",
]

#: column layout of the packed strip table (one row per strip)
STRIP_COLS = {
    "r": slice(0, 3),  # quarter-chord reference point, wing body frame [m]
    "e_c": slice(3, 6),  # chord direction, leading to trailing edge [-]
    "e_n": slice(6, 9),  # upward section normal [-]
    "e_s": slice(9, 12),  # spanwise direction, root to tip [-]
    "e_p": slice(12, 15),  # nose-up pitch axis e_n x e_c [-]
    "r_mid": slice(15, 18),  # mid-chord point [m]
    "chord": 18,  # [m]
    "width": 19,  # [m]
    "eta": 20,  # spanwise fraction of the strip centre [-]
    "twist_mean": 21,  # [rad] at the tip
    "twist_amplitude": 22,  # [rad] at the tip
    "twist_phase": 23,  # [rad]
    "added_mass": 24,  # 1.0 when the strip has added mass
    "section": slice(25, 25 + N_SECTION),  # (a, alpha_0, C_D0, C_D90, alpha_s, d, C_m0, k)
    "cos_alpha_zero": 33,  # precomputed for the kernel
    "sin_alpha_zero": 34,
    "sin_lo": 35,  # sin(alpha_s - d)
    "sin_hi": 36,  # sin(alpha_s + d)
    "twist_cos": 37,  # twist_amplitude cos(twist_phase)
    "twist_sin": 38,  # twist_amplitude sin(twist_phase)
    "twist_chain": 39,  # 1.0: same surface as the previous row, eta larger by eta_step
    "eta_step": 40,  # spanwise-fraction step to the next strip of the surface [-]
}
N_STRIP = 41


# Hot kernels of the flight RHS: no Python division checks (divisors are validated or
# guarded), FMA contraction and reciprocal multiplication allowed, NaN/inf semantics kept.
_OPTS = {"cache": True, "error_model": "numpy", "fastmath": {"contract", "arcp", "nsz"}}

@njit(cache=True, inline="always")
def _twist_sincos(tab, k, cph, sph, st, ct, sd, cd):
    """sin, cos of strip k's twist and of the twist step to the next strip of its surface.

    The twist ``eta_k T(phase)`` grows linearly along a surface (``T`` shared by its
    strips, ``eta`` in steps of ``eta_step``), so along a chain of rows (``twist_chain``)
    the sine and cosine follow by angle addition from the previous strip's; each surface
    costs two sine-cosine pairs instead of one per strip (rounding ~ n_strips ulp).
    Returns (st, ct, sd, cd).
    """
    if tab[k, 39] != 0.0:
        return st * cd + ct * sd, ct * cd - st * sd, sd, cd
    tw = tab[k, 21] + tab[k, 37] * cph + tab[k, 38] * sph
    if tw == 0.0:
        return 0.0, 1.0, 0.0, 1.0
    a = tab[k, 20] * tw
    d = tab[k, 40] * tw
    return math.sin(a), math.cos(a), math.sin(d), math.cos(d)


@njit(cache=True, inline="always")
def _strip_one(tab, k, vox, voy, voz, wx, wy, wz, gx, gy, gz, rho, st, ct):
    """Force, section moment, sin/cos(alpha) and speed of strip ``k`` (see module notes);
    ``st``, ``ct``: sine and cosine of its twist (:func:`_twist_sincos`)."""
    rx, ry, rz = tab[k, 0], tab[k, 1], tab[k, 2]
    vx = vox + wy * rz - wz * ry - gx
    vy = voy + wz * rx - wx * rz - gy
    vz = voz + wx * ry - wy * rx - gz
    # air velocity u = -v; only its chordwise-plane part (e_c, e_n) matters
    uc = -(vx * tab[k, 3] + vy * tab[k, 4] + vz * tab[k, 5])
    un = -(vx * tab[k, 6] + vy * tab[k, 7] + vz * tab[k, 8])
    v2 = uc * uc + un * un
    if v2 < 1e-24:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0
    speed = math.sqrt(v2)
    inv = 1.0 / speed
    sg = un * inv
    cg = uc * inv
    sa = sg * ct + cg * st
    ca = cg * ct - sg * st
    cl, cd, cm = section_sincos_k(sa, ca, tab[k, 25], tab[k, 33], tab[k, 34], tab[k, 27],
                                  tab[k, 28],
                                  tab[k, 35], tab[k, 36], tab[k, 31], tab[k, 32])
    qa = 0.5 * rho * v2 * tab[k, 18] * tab[k, 19]
    kc = qa * (-cl * sg + cd * cg)  # along e_c: lift -sin(ag) e_c, drag along u
    kn = qa * (cl * cg + cd * sg)  # along e_n
    km = qa * tab[k, 18] * cm
    fx = kc * tab[k, 3] + kn * tab[k, 6]
    fy = kc * tab[k, 4] + kn * tab[k, 7]
    fz = kc * tab[k, 5] + kn * tab[k, 8]
    return fx, fy, fz, km * tab[k, 12], km * tab[k, 13], km * tab[k, 14], sa, ca, speed


@njit(**_OPTS)
def strip_loads_k(s_body: np.ndarray, s_tab: np.ndarray, body_vel: np.ndarray,
                  wind_b: np.ndarray, rho: float, phase: float) -> np.ndarray:
    """Compiled per-strip loads.

    Parameters
    ----------
    s_body : (n_s,) int64
        Body index of each strip.
    s_tab : (n_s, N_STRIP) float
        Packed strip table (``STRIP_COLS``).
    body_vel : (n_b, 6) float
        Velocity of each body frame origin [m/s] and angular velocity [rad/s], body axes.
    wind_b : (n_b, 3) float
        Wind velocity in each body's axes [m/s].
    rho : float
        Air density [kg/m^3].
    phase : float
        Stroke phase [-] (for the twist).

    Returns
    -------
    (n_s, 8) float
        Per strip: force (3) [N] and pure section moment about the quarter chord (3)
        [N m], both in the body's axes; angle of attack incl. twist [rad]; speed [m/s].
    """
    n = s_tab.shape[0]
    out = np.zeros((n, 8))
    cph = math.cos(2.0 * math.pi * phase)
    sph = math.sin(2.0 * math.pi * phase)
    st, ct, sd, cd = 0.0, 1.0, 0.0, 1.0
    for k in range(n):
        b = s_body[k]
        st, ct, sd, cd = _twist_sincos(s_tab, k, cph, sph, st, ct, sd, cd)
        fx, fy, fz, mx, my, mz, sa, ca, speed = _strip_one(
            s_tab, k, body_vel[b, 0], body_vel[b, 1], body_vel[b, 2], body_vel[b, 3],
            body_vel[b, 4], body_vel[b, 5], wind_b[b, 0], wind_b[b, 1], wind_b[b, 2], rho,
            st, ct)
        out[k, 0], out[k, 1], out[k, 2] = fx, fy, fz
        out[k, 3], out[k, 4], out[k, 5] = mx, my, mz
        out[k, 6] = math.atan2(sa, ca) if speed > 0.0 else 0.0
        out[k, 7] = speed
    return out


@njit(inline="always", **_OPTS)
def strip_wrenches_add_k(s_body: np.ndarray, s_tab: np.ndarray, body_vel: np.ndarray,
                         wind_b: np.ndarray, rho: float, phase: float,
                         out: np.ndarray) -> None:
    """Add the strips' wrenches about each body origin to ``out`` (n_b, 6) (no allocation).

    Arguments ``s_body``, ``s_tab``, ``body_vel``, ``wind_b``, ``rho``, ``phase`` as in
    :func:`strip_loads_k`; ``out`` is the caller's scratch buffer, nothing else is written.
    """
    cph = math.cos(2.0 * math.pi * phase)
    sph = math.sin(2.0 * math.pi * phase)
    st, ct, sd, cd = 0.0, 1.0, 0.0, 1.0
    for k in range(s_tab.shape[0]):
        b = s_body[k]
        st, ct, sd, cd = _twist_sincos(s_tab, k, cph, sph, st, ct, sd, cd)
        fx, fy, fz, mx, my, mz, _, _, _ = _strip_one(
            s_tab, k, body_vel[b, 0], body_vel[b, 1], body_vel[b, 2], body_vel[b, 3],
            body_vel[b, 4], body_vel[b, 5], wind_b[b, 0], wind_b[b, 1], wind_b[b, 2], rho,
            st, ct)
        rx, ry, rz = s_tab[k, 0], s_tab[k, 1], s_tab[k, 2]
        out[b, 0] += fx
        out[b, 1] += fy
        out[b, 2] += fz
        out[b, 3] += mx + ry * fz - rz * fy
        out[b, 4] += my + rz * fx - rx * fz
        out[b, 5] += mz + rx * fy - ry * fx


@njit(cache=True)
def strip_added_mass_k(s_body: np.ndarray, s_tab: np.ndarray, rho: float,
                       n_bodies: int) -> np.ndarray:
    """Compiled added-mass matrices (n_bodies, 6, 6) in body axes about the body origin.

    ``s_body``, ``s_tab``: the strip table (:func:`strip_loads_k`); ``rho`` [kg/m^3].

    For each strip with added mass: ``m_a = rho pi c^2 dy / 4`` on the row vector
    ``j = [e_n, r_mid x e_n]`` (normal velocity of the mid-chord point) and
    ``i_a = rho pi c^4 dy / 128`` on ``[0, e_p]`` (section pitch rate):
    ``M_a = sum m_a j^T j + i_a [0, e_p]^T [0, e_p]`` (symmetric positive semi-definite).
    The wrench on the body is ``-M_a y_dot`` with ``y = [v_o; omega]`` in body axes.
    """
    out = np.zeros((n_bodies, 6, 6))
    j = np.zeros(6)
    for k in range(s_tab.shape[0]):
        row = s_tab[k]
        if row[24] == 0.0:
            continue
        b = s_body[k]
        c = row[18]
        dy = row[19]
        ma = rho * math.pi * c * c * dy / 4.0
        ia = rho * math.pi * c**4 * dy / 128.0
        nx, ny, nz = row[6], row[7], row[8]
        mx, my, mz = row[15], row[16], row[17]
        j[0], j[1], j[2] = nx, ny, nz
        j[3] = my * nz - mz * ny
        j[4] = mz * nx - mx * nz
        j[5] = mx * ny - my * nx
        for r in range(6):
            for s in range(6):
                out[b, r, s] += ma * j[r] * j[s]
        for r in range(3):
            for s in range(3):
                out[b, 3 + r, 3 + s] += ia * row[12 + r] * row[12 + s]
    return out


@njit(cache=True)
def added_mass_terms_k(ma: np.ndarray, jac: np.ndarray, djac: np.ndarray,
                       v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Generalized added-mass matrix and bias for the equations of motion.

    With ``y_b = J_b(theta) v`` the twist of body b in its own axes,
    ``y_dot_b = J_b v_dot + (sum_k dJ_b/dtheta_k theta_dot_k) v``, and the added-mass
    wrench ``-M_a,b y_dot_b``, the equations of motion become
    ``(M + M_add) v_dot + C v + g + b_add = tau + a`` with::

        M_add = sum_b J_b^T M_a,b J_b,   b_add = sum_b J_b^T M_a,b Jdot_b v

    Parameters
    ----------
    ma : (n_b, 6, 6)
        Added-mass matrices (:func:`strip_added_mass_k`).
    jac : (n_b, 6, n_v)
        Body-frame-origin Jacobians (``multibody.kernels.body_jacobians_k``).
    djac : (n_b, n_j, 6, n_v)
        Their partial derivatives by each joint angle (``jacobian_derivatives_k``).
    v : (n_v,)
        Quasi-velocities [u v w p q r theta_dot].

    Returns
    -------
    m_add : (n_v, n_v)
    b_add : (n_v,)
    """
    nb = jac.shape[0]
    nv = jac.shape[2]
    nj = djac.shape[1]
    m_add = np.zeros((nv, nv))
    b_add = np.zeros(nv)
    mj = np.zeros((6, nv))
    jdv = np.zeros(6)
    for b in range(nb):
        nz = False
        for r in range(6):
            for c in range(6):
                if ma[b, r, c] != 0.0:
                    nz = True
        if not nz:
            continue
        for r in range(6):
            for c in range(nv):
                s = 0.0
                for k in range(6):
                    s += ma[b, r, k] * jac[b, k, c]
                mj[r, c] = s
        for r in range(nv):
            for c in range(nv):
                s = 0.0
                for k in range(6):
                    s += jac[b, k, r] * mj[k, c]
                m_add[r, c] += s
        for r in range(6):
            s = 0.0
            for k in range(nj):
                td = v[6 + k]
                if td == 0.0:
                    continue
                for c in range(nv):
                    s += djac[b, k, r, c] * td * v[c]
            jdv[r] = s
        for r in range(nv):
            s = 0.0
            for k in range(6):
                t = 0.0
                for c in range(6):
                    t += ma[b, k, c] * jdv[c]
                s += jac[b, k, r] * t
            b_add[r] += s
    return m_add, b_add
