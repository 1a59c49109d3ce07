"""The assembled flight model: multibody + aerodynamics + actuators, as one compiled RHS.

State vector (``FlightModel.state_names``)::

    x = [x, y, z (NED position of the reference point) [m],
         q0, q1, q2, q3 (attitude q_nb),
         u, v, w [m/s], p, q, r [rad/s] (fuselage quasi-velocities, body axes),
         flap_freq [Hz], crank_phase [cycles],
         <servo>_pos [rad], <servo>_rate [rad/s] for each servo]

Inputs (``FlightModel.input_names``): ``throttle`` [0-1] and one command per servo
(``elevator`` = tail pitch, ``rudder`` = tail roll, in the default vehicle) [rad].

The wing and tail joints are *prescribed* (SPEC section 3): the crank phase fixes the wing
angle, rate and acceleration through the stroke waveform, the servo states fix the tail
angles, and :func:`~ornithopter.multibody.kernels.prescribed_dynamics_k` solves the six
fuselage rows of M v_dot + C v + g = tau + a and returns the joint torques the actuators
supply. Aerodynamic loads come from the strip wings, the tail plate and any active
regression surface (:mod:`ornithopter.aero`) and enter as generalized forces
a = sum_b J_b^T [F; M]. With ``added_mass = true`` on a strip wing its added-mass wrench
``-M_a,b y_dot_b`` (:mod:`ornithopter.aero.strip`) is part of the balance: the composite
added mass of the tree joins the fuselage block of M, and the wrench of the accelerations
known before the solve (prescribed joints, velocity products) joins the generalized force.
Wind (constant, gusts, pre-generated turbulence) is a table that
the RHS interpolates, so a fixed-step integrator keeps its order; sensors are applied to the
trajectory afterwards (:mod:`ornithopter.sensors`). The table may carry the air's angular
velocity w_air (rotary gusts, ``WindField.rates``): the air then moves as a rigid body about
the root body's origin, velocity ``w + w_air x r`` at the offset r, and each body i's
surfaces see the twist relative to that air, ``[v_i - w_i - w_air,i x p_i; omega_i -
w_air,i]`` (p_i: body i's origin from the root origin, body i axes). The air's rotation
does not enter the added-mass term (as the wind's time derivative does not). With a zero
rate table the RHS does only the flag test of the still-air case.

One argument order everywhere: ``f(t, x, u, params)`` (DESIGN.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numba import njit

from ornithopter.actuators import (
    ActuatorModel,
    crank_wing_k,
    drive_derivative_k,
    servo_derivative_k,
    validate_actuators,
)
from ornithopter.aero.atmosphere import isa_density_k
from ornithopter.aero.model import (
    AeroModel,
    AeroTables,
    aero_wrenches_add_k,
    build_aero,
)
from ornithopter.aero.wind import DrydenGusts, WindField, wind_at3_k
from ornithopter.errors import ModelError
from ornithopter.multibody import MultibodySystem
from ornithopter.multibody.kernels import (
    Tree,
    _cholesky_solve_i,
    _composite_i,
    _crba_joints_i,
    _fx_add_rows,
    _fx_scalar,
    _joint_rotations_i,
    _rnea_core_i,
    _velocities,
)
from ornithopter.sensors import validate_sensors
from ornithopter.sim._borrow import borrow, keep_alive
from ornithopter.vehicle import Vehicle, load_vehicle

__all__ = [
    "N_BASE",
    "FlightModel",
    "FlightParams",
    "flight_outputs_k",
    "flight_rhs_k",
]

#: Number of rigid-body states before the actuator states (r 3, q 4, nu 3, omega 3).
N_BASE = 13

#: Names of the auxiliary outputs of :func:`flight_outputs_k` before the joint torques.
AUX_NAMES = (
    "udot", "vdot", "wdot", "pdot", "qdot", "rdot",
    "aero_fx", "aero_fy", "aero_fz", "aero_mx", "aero_my", "aero_mz",
    "wing_angle", "wing_rate", "rho",
)


_NO_ADDED_MASS = np.zeros((0, 6, 6))
_NO_ADDED_MASS.setflags(write=False)
_NO_RATES = np.zeros((1, 3))
_NO_RATES.setflags(write=False)


class FlightParams(NamedTuple):
    """Everything the compiled RHS needs, as arrays (``FlightModel.params``).

    Attributes
    ----------
    tree : Tree
        Packed multibody tree.
    aero : AeroTables
        Packed aerodynamic surfaces.
    drive : (5,)
        Flapping-drive parameters (gain, offset, tau, f_min, f_max).
    wave_mean : float
        Mean wing angle of the crank waveform [rad].
    wave_a, wave_b : (K + 1,)
        Fourier coefficients of the crank waveform [rad].
    servo : (n_s, 5)
        Servo parameters (wn, zeta, rate limit, lower, upper).
    servo_joint : (n_s,) int64
        Joint index each servo drives.
    wing_joints : (n_w,) int64
        Joint indices driven by the crank (both wings).
    density : float
        Air density [kg/m^3]; a negative value means ISA density at the altitude -z.
    wind_t0, wind_dt : float
        Start time and spacing of the wind table [s].
    wind : (n_w, 3)
        Wind table, NED [m/s] (held constant beyond its ends).
    added_mass : (n_b, 6, 6) or (0, 6, 6)
        Added-mass matrices of the strip wings per unit air density [m^3, m^4, m^5]
        (:meth:`ornithopter.aero.AeroModel.added_mass` at rho = 1), body axes about the body
        origin; empty when no surface has ``added_mass = true`` (then it costs nothing).
    wind_rates : (n_w, 3) or (1, 3)
        Angular velocity of the air, NED [rad/s], on the wind table's grid (rotary gusts,
        ``WindField.rates``); default one row of zeros. Where it interpolates to exactly
        zero the RHS skips it (no extra work).
    """

    tree: Tree
    aero: AeroTables
    drive: np.ndarray
    wave_mean: float
    wave_a: np.ndarray
    wave_b: np.ndarray
    servo: np.ndarray
    servo_joint: np.ndarray
    wing_joints: np.ndarray
    density: float
    wind_t0: float
    wind_dt: float
    wind: np.ndarray
    added_mass: np.ndarray = _NO_ADDED_MASS
    wind_rates: np.ndarray = _NO_RATES


@njit(cache=True, inline="always")
def _dcm_nb(q0, q1, q2, q3, C):
    """Fill C (3, 3) with C_nb of a unit quaternion (DESIGN.md formula)."""
    C[0, 0] = 1.0 - 2.0 * (q2 * q2 + q3 * q3)
    C[0, 1] = 2.0 * (q1 * q2 - q0 * q3)
    C[0, 2] = 2.0 * (q1 * q3 + q0 * q2)
    C[1, 0] = 2.0 * (q1 * q2 + q0 * q3)
    C[1, 1] = 1.0 - 2.0 * (q1 * q1 + q3 * q3)
    C[1, 2] = 2.0 * (q2 * q3 - q0 * q1)
    C[2, 0] = 2.0 * (q1 * q3 - q0 * q2)
    C[2, 1] = 2.0 * (q2 * q3 + q0 * q1)
    C[2, 2] = 1.0 - 2.0 * (q1 * q1 + q2 * q2)


_OPTS = {"cache": True, "error_model": "numpy", "fastmath": {"contract", "arcp", "nsz"}}


@njit(**_OPTS)
def _workspace(nb: int):
    """Scratch arrays of one RHS evaluation, carved out of one allocation (allocated once
    per integration, never shared between threads)."""
    nv = nb + 5
    nj = nb - 1
    buf = np.empty(9 * nb + nv * nv + nb + 3 * nb + 9 * nb + 4 * 6 * nb + 3 * nb + 9
                   + 5 * nv + 6 + 2 * nj + 6 * nb + 36 * nb + 6 * nb)
    o = 0
    A0 = buf[o:o + 6 * nb].reshape((nb, 6))
    o += 6 * nb
    Mc = buf[o:o + 36 * nb].reshape((nb, 6, 6))
    o += 36 * nb
    E = buf[o:o + 9 * nb].reshape((nb, 3, 3))
    o += 9 * nb
    M = buf[o:o + nv * nv].reshape((nv, nv))
    o += nv * nv
    cm = buf[o:o + nb]
    o += nb
    ch = buf[o:o + 3 * nb].reshape((nb, 3))
    o += 3 * nb
    cI = buf[o:o + 9 * nb].reshape((nb, 3, 3))
    o += 9 * nb
    V = buf[o:o + 6 * nb].reshape((nb, 6))
    o += 6 * nb
    A = buf[o:o + 6 * nb].reshape((nb, 6))
    o += 6 * nb
    F = buf[o:o + 6 * nb].reshape((nb, 6))
    o += 6 * nb
    Fw = buf[o:o + 6 * nb].reshape((nb, 6))
    o += 6 * nb
    wind_b = buf[o:o + 3 * nb].reshape((nb, 3))
    o += 3 * nb
    C = buf[o:o + 9].reshape((3, 3))
    o += 9
    b = buf[o:o + nv]
    o += nv
    invd = buf[o:o + nv]
    o += nv
    vd = buf[o:o + nv]
    o += nv
    v = buf[o:o + nv]
    o += nv
    ext = buf[o:o + nv]
    o += nv
    rhs = buf[o:o + 6]
    o += 6
    theta = buf[o:o + nj]
    o += nj
    thd = buf[o:o + nj]
    o += nj
    Vr = buf[o:o + 6 * nb].reshape((nb, 6))
    return (E, M, cm, ch, cI, V, A, F, b, rhs, invd, vd, theta, thd, v, Fw, wind_b, C, ext,
            A0, Mc, Vr)


@njit(**_OPTS)
def _borrowed(P, W):
    """``P`` and the workspace ``W`` as borrowed views (:mod:`ornithopter.sim._borrow`).

    Inside the integration loops this removes the atomic reference counting of the ~50
    arrays each evaluation touches. The caller keeps ``P`` and ``W`` alive while the views
    are in use.
    """
    t = P.tree
    tree = Tree(borrow(t.parent), borrow(t.r), borrow(t.a), borrow(t.s), borrow(t.E0),
                borrow(t.E1), borrow(t.E2), borrow(t.mass), borrow(t.com), borrow(t.h),
                borrow(t.Ic), borrow(t.Io), borrow(t.stiffness), borrow(t.damping),
                t.gravity)
    a = P.aero
    aero = AeroTables(borrow(a.s_body), borrow(a.s_tab), borrow(a.p_body), borrow(a.p_tab),
                      borrow(a.r_body), borrow(a.r_geo), borrow(a.r_exp), borrow(a.r_coef),
                      borrow(a.r_nterm))
    Pb = FlightParams(tree, aero, borrow(P.drive), P.wave_mean, borrow(P.wave_a),
                      borrow(P.wave_b), borrow(P.servo), borrow(P.servo_joint),
                      borrow(P.wing_joints), P.density, P.wind_t0, P.wind_dt, borrow(P.wind),
                      borrow(P.added_mass), borrow(P.wind_rates))
    (E, M, cm, ch, cI, V, A, F, b, rhs, invd, vd, theta, thd, v, Fw, wind_b, C, ext,
     A0, Mc, Vr) = W
    Wb = (borrow(E), borrow(M), borrow(cm), borrow(ch), borrow(cI), borrow(V), borrow(A),
          borrow(F), borrow(b), borrow(rhs), borrow(invd), borrow(vd), borrow(theta),
          borrow(thd), borrow(v), borrow(Fw), borrow(wind_b), borrow(C), borrow(ext),
          borrow(A0), borrow(Mc), borrow(Vr))
    return Pb, Wb


@njit(inline="always", **_OPTS)
def _mx6(E, r, i, c0, c1, c2, c3, c4, c5):
    """X_i [v; w] (parent -> child motion transform, kernels module conventions), scalars."""
    t0 = c0 + c4 * r[i, 2] - c5 * r[i, 1]
    t1 = c1 + c5 * r[i, 0] - c3 * r[i, 2]
    t2 = c2 + c3 * r[i, 1] - c4 * r[i, 0]
    return (E[i, 0, 0] * t0 + E[i, 0, 1] * t1 + E[i, 0, 2] * t2,
            E[i, 1, 0] * t0 + E[i, 1, 1] * t1 + E[i, 1, 2] * t2,
            E[i, 2, 0] * t0 + E[i, 2, 1] * t1 + E[i, 2, 2] * t2,
            E[i, 0, 0] * c3 + E[i, 0, 1] * c4 + E[i, 0, 2] * c5,
            E[i, 1, 0] * c3 + E[i, 1, 1] * c4 + E[i, 1, 2] * c5,
            E[i, 2, 0] * c3 + E[i, 2, 1] * c4 + E[i, 2, 2] * c5)


@njit(**_OPTS)
def _added_mass_known(tree, E, ma, rho, v, vd, V, A0, Mc, Fw):
    """Added mass of the strip wings in the prescribed-joint equations (fuselage rows).

    With the added-mass wrench ``-rho M_a,b y_dot_b`` on body b (``ma`` per unit density,
    :func:`ornithopter.aero.strip.strip_added_mass_k`) and ``y_dot_b = X_b0 a + A0_b`` --
    ``a`` the unknown fuselage acceleration and ``A0_b`` body b's acceleration at ``a = 0``
    with the prescribed joint accelerations (the RNEA forward recursion without gravity,
    Featherstone 2008, ch. 5) -- the fuselage rows gain ``sum_b X_b0^T rho M_a,b X_b0`` on
    the left (``= J_b,base^T M_a J_b,base``, accumulated tip to root like the CRBA's
    composite inertias into ``Mc[0]``) and the wrenches ``-rho M_a,b A0_b`` on the right,
    added to ``Fw`` so that the generalized-force projection carries them to every row.
    """
    nb = tree.mass.shape[0]
    for x in range(6):
        A0[0, x] = 0.0
    for i in range(1, nb):
        p = tree.parent[i]
        a0, a1, a2, a3, a4, a5 = _mx6(E, tree.r, i, A0[p, 0], A0[p, 1], A0[p, 2], A0[p, 3],
                                      A0[p, 4], A0[p, 5])
        qd = v[5 + i]
        qdd = vd[5 + i]
        s0, s1, s2 = tree.s[i, 0], tree.s[i, 1], tree.s[i, 2]
        # a_i = X a_p + S qdd + V_i x (S qd), S = [0; s]
        A0[i, 0] = a0 + (V[i, 1] * s2 - V[i, 2] * s1) * qd
        A0[i, 1] = a1 + (V[i, 2] * s0 - V[i, 0] * s2) * qd
        A0[i, 2] = a2 + (V[i, 0] * s1 - V[i, 1] * s0) * qd
        A0[i, 3] = a3 + s0 * qdd + (V[i, 4] * s2 - V[i, 5] * s1) * qd
        A0[i, 4] = a4 + s1 * qdd + (V[i, 5] * s0 - V[i, 3] * s2) * qd
        A0[i, 5] = a5 + s2 * qdd + (V[i, 3] * s1 - V[i, 4] * s0) * qd
    for i in range(nb):
        for r_ in range(6):
            t = 0.0
            for c in range(6):
                m = rho * ma[i, r_, c]
                Mc[i, r_, c] = m
                t += m * A0[i, c]
            Fw[i, r_] -= t
    # composite added mass, tip to root: Mc_p += X_i^T Mc_i X_i (column by column)
    for i in range(nb - 1, 0, -1):
        nz = False
        for r_ in range(6):
            for c in range(6):
                if Mc[i, r_, c] != 0.0:
                    nz = True
        if not nz:
            continue
        p = tree.parent[i]
        for c in range(6):
            e0 = 1.0 if c == 0 else 0.0
            e1 = 1.0 if c == 1 else 0.0
            e2 = 1.0 if c == 2 else 0.0
            e3 = 1.0 if c == 3 else 0.0
            e4 = 1.0 if c == 4 else 0.0
            e5 = 1.0 if c == 5 else 0.0
            y0, y1, y2, y3, y4, y5 = _mx6(E, tree.r, i, e0, e1, e2, e3, e4, e5)
            m0 = (Mc[i, 0, 0] * y0 + Mc[i, 0, 1] * y1 + Mc[i, 0, 2] * y2 + Mc[i, 0, 3] * y3
                  + Mc[i, 0, 4] * y4 + Mc[i, 0, 5] * y5)
            m1 = (Mc[i, 1, 0] * y0 + Mc[i, 1, 1] * y1 + Mc[i, 1, 2] * y2 + Mc[i, 1, 3] * y3
                  + Mc[i, 1, 4] * y4 + Mc[i, 1, 5] * y5)
            m2 = (Mc[i, 2, 0] * y0 + Mc[i, 2, 1] * y1 + Mc[i, 2, 2] * y2 + Mc[i, 2, 3] * y3
                  + Mc[i, 2, 4] * y4 + Mc[i, 2, 5] * y5)
            m3 = (Mc[i, 3, 0] * y0 + Mc[i, 3, 1] * y1 + Mc[i, 3, 2] * y2 + Mc[i, 3, 3] * y3
                  + Mc[i, 3, 4] * y4 + Mc[i, 3, 5] * y5)
            m4 = (Mc[i, 4, 0] * y0 + Mc[i, 4, 1] * y1 + Mc[i, 4, 2] * y2 + Mc[i, 4, 3] * y3
                  + Mc[i, 4, 4] * y4 + Mc[i, 4, 5] * y5)
            m5 = (Mc[i, 5, 0] * y0 + Mc[i, 5, 1] * y1 + Mc[i, 5, 2] * y2 + Mc[i, 5, 3] * y3
                  + Mc[i, 5, 4] * y4 + Mc[i, 5, 5] * y5)
            g0, g1, g2, n0, n1, n2 = _fx_scalar(E, tree.r, i, m0, m1, m2, m3, m4, m5)
            Mc[p, 0, c] += g0
            Mc[p, 1, c] += g1
            Mc[p, 2, c] += g2
            Mc[p, 3, c] += n0
            Mc[p, 4, c] += n1
            Mc[p, 5, c] += n2


@njit(**_OPTS)
def _added_mass_joint_loads(tree, E, ma, rho, a, Ab, Fb, tau):
    """Joint torques ``tau`` (n_j,) less the joint rows of the added-mass generalized force
    of the fuselage acceleration ``a`` (6,): ``-sum_b J_b^T rho M_a,b X_b0 a`` (scratch
    ``Ab``, ``Fb`` (n_b, 6) are overwritten)."""
    nb = tree.mass.shape[0]
    for x in range(6):
        Ab[0, x] = a[x]
    for i in range(1, nb):
        p = tree.parent[i]
        Ab[i, 0], Ab[i, 1], Ab[i, 2], Ab[i, 3], Ab[i, 4], Ab[i, 5] = _mx6(
            E, tree.r, i, Ab[p, 0], Ab[p, 1], Ab[p, 2], Ab[p, 3], Ab[p, 4], Ab[p, 5])
    for i in range(nb):
        for r_ in range(6):
            t = 0.0
            for c in range(6):
                t += ma[i, r_, c] * Ab[i, c]
            Fb[i, r_] = -rho * t
    for i in range(nb - 1, 0, -1):
        g = tree.s[i, 0] * Fb[i, 3] + tree.s[i, 1] * Fb[i, 4] + tree.s[i, 2] * Fb[i, 5]
        tau[i - 1] -= g
        _fx_add_rows(E, tree.r, i, Fb, i, Fb, tree.parent[i])


def _evaluate_py(t, x, u, P, W, xdot, aux):
    """Shared body of the RHS and the output function (fills xdot and aux).

    One pass: actuators -> prescribed joint motion -> joint rotations (once) -> body twists
    (once, reused by the RNEA) -> aerodynamic wrenches -> their generalized force (force
    transforms tip to root) -> composite inertias (the fuselage block M_bb of the CRBA) and
    the recursive Newton-Euler bias with the prescribed joint accelerations -> fuselage rows
    solved by Cholesky -> kinematics. The joint rows of M and the joint torques are only
    formed when ``aux`` is requested. The multibody steps are the kernels of
    :mod:`ornithopter.multibody.kernels` (Featherstone 2008, ch. 5-6, 9), called with the
    workspace ``W``; nothing is allocated (unless a regression surface is active).
    """
    (E, M, cm, ch, cI, V, A, F, b, rhs, invd, vd, theta, thd, v, Fw, wind_b, C, ext,
     A0, Mc, Vr) = W
    tree = P.tree
    nb = tree.mass.shape[0]
    nj = nb - 1
    ns = P.servo.shape[0]
    n = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
    q0, q1, q2, q3 = x[3] / n, x[4] / n, x[5] / n, x[6] / n
    # actuators: flapping drive, crank waveform, servos (ornithopter.actuators)
    f = x[N_BASE]
    phi = x[N_BASE + 1]
    fdot, phidot = drive_derivative_k(P.drive, f, u[0])
    wa, wr_, wacc = crank_wing_k(phi, f, fdot, P.wave_mean, P.wave_a, P.wave_b)
    xdot[N_BASE] = fdot
    xdot[N_BASE + 1] = phidot
    for k in range(nj):
        theta[k] = 0.0
        thd[k] = 0.0
        vd[6 + k] = 0.0
    for k in range(P.wing_joints.shape[0]):
        j = P.wing_joints[k]
        theta[j] = wa
        thd[j] = wr_
        vd[6 + j] = wacc
    for i in range(ns):
        j = P.servo_joint[i]
        xs = x[N_BASE + 2 + 2 * i]
        vs = x[N_BASE + 3 + 2 * i]
        rate, vsdot, acc = servo_derivative_k(P.servo[i], xs, vs, u[1 + i])
        xdot[N_BASE + 2 + 2 * i] = rate
        xdot[N_BASE + 3 + 2 * i] = vsdot
        theta[j] = xs
        thd[j] = rate
        vd[6 + j] = acc
    for i in range(6):
        v[i] = x[7 + i]
        vd[i] = 0.0
    for k in range(nj):
        v[6 + k] = thd[k]
    # kinematics of the tree
    _joint_rotations_i(tree, theta, 0, E)
    _velocities(tree, E, v, V)
    # wind in each body's axes (skipped in still air)
    w0, w1, w2 = wind_at3_k(P.wind_t0, P.wind_dt, P.wind, t)
    g0, g1, g2 = wind_at3_k(P.wind_t0, P.wind_dt, P.wind_rates, t)
    _dcm_nb(q0, q1, q2, q3, C)
    Vs = V  # the twists the aerodynamic surfaces see
    if g0 == 0.0 and g1 == 0.0 and g2 == 0.0:
        if w0 == 0.0 and w1 == 0.0 and w2 == 0.0:
            for i in range(nb):
                wind_b[i, 0] = 0.0
                wind_b[i, 1] = 0.0
                wind_b[i, 2] = 0.0
        else:
            # the wind in body i's axes: E_i (E_p (... E_1 w_b)) down the tree
            wind_b[0, 0] = C[0, 0] * w0 + C[1, 0] * w1 + C[2, 0] * w2
            wind_b[0, 1] = C[0, 1] * w0 + C[1, 1] * w1 + C[2, 1] * w2
            wind_b[0, 2] = C[0, 2] * w0 + C[1, 2] * w1 + C[2, 2] * w2
            for i in range(1, nb):
                p = tree.parent[i]
                for r_ in range(3):
                    wind_b[i, r_] = (E[i, r_, 0] * wind_b[p, 0] + E[i, r_, 1] * wind_b[p, 1]
                                     + E[i, r_, 2] * wind_b[p, 2])
    else:
        # rotating air (rotary gusts): the air moves rigidly, velocity w + w_air x r about
        # the root origin, i.e. the twist [w; w_air] at the root, carried down the tree by
        # the same motion transforms as the body twists. Body i's surfaces then see the
        # twist [v_i; omega_i - w_air_i] and the wind w_i + w_air_i x p_i at its origin.
        Vr[0, 0] = C[0, 0] * w0 + C[1, 0] * w1 + C[2, 0] * w2
        Vr[0, 1] = C[0, 1] * w0 + C[1, 1] * w1 + C[2, 1] * w2
        Vr[0, 2] = C[0, 2] * w0 + C[1, 2] * w1 + C[2, 2] * w2
        Vr[0, 3] = C[0, 0] * g0 + C[1, 0] * g1 + C[2, 0] * g2
        Vr[0, 4] = C[0, 1] * g0 + C[1, 1] * g1 + C[2, 1] * g2
        Vr[0, 5] = C[0, 2] * g0 + C[1, 2] * g1 + C[2, 2] * g2
        for i in range(1, nb):
            p = tree.parent[i]
            Vr[i, 0], Vr[i, 1], Vr[i, 2], Vr[i, 3], Vr[i, 4], Vr[i, 5] = _mx6(
                E, tree.r, i, Vr[p, 0], Vr[p, 1], Vr[p, 2], Vr[p, 3], Vr[p, 4], Vr[p, 5])
        for i in range(nb):
            for r_ in range(3):
                wind_b[i, r_] = Vr[i, r_]
                Vr[i, r_] = V[i, r_]
                Vr[i, 3 + r_] = V[i, 3 + r_] - Vr[i, 3 + r_]
        Vs = Vr
    rho = P.density if P.density >= 0.0 else isa_density_k(-x[2])
    phase = phi - math.floor(phi)
    for i in range(nb):
        for c in range(6):
            Fw[i, c] = 0.0
    aero_wrenches_add_k(P.aero, Vs, wind_b, rho, phase, wa, wr_, Fw)
    added = P.added_mass.shape[0] > 0
    if added:
        # added mass, the part known before the solve: wrenches -M_a A0 at zero fuselage
        # acceleration, and the composite M_a of the tree at the fuselage (module notes)
        _added_mass_known(tree, E, P.added_mass, rho, v, vd, V, A0, Mc, Fw)
    # generalized aerodynamic force sum_b J_b^T w_b (force transforms, tip to root)
    for i in range(nb - 1, 0, -1):
        ext[5 + i] = tree.s[i, 0] * Fw[i, 3] + tree.s[i, 1] * Fw[i, 4] + tree.s[i, 2] * Fw[i, 5]
        _fx_add_rows(E, tree.r, i, Fw, i, Fw, tree.parent[i])
    for c in range(6):
        ext[c] = Fw[0, c]
    # prescribed dynamics: M_bb a = ext_b - (M [0; theta_dd] + C v + g)_b
    _composite_i(tree, E, M, cm, ch, cI)
    _rnea_core_i(tree, E, q0, q1, q2, q3, v, vd, 1.0, V, A, F, b, True)
    for c in range(6):
        rhs[c] = ext[c] - b[c]
    if added:
        for r_ in range(6):
            for c in range(6):
                M[r_, c] += Mc[0, r_, c]
    ok = _cholesky_solve_i(M, rhs, 6, xdot[7:13], invd)
    if not ok:
        for c in range(6):
            xdot[7 + c] = np.nan
    # kinematics: r_dot = C_nb nu, q_dot = q (x) (0, w) / 2 scaled by |q| (keeps the norm)
    uu, vv, ww = x[7], x[8], x[9]
    for i in range(3):
        xdot[i] = C[i, 0] * uu + C[i, 1] * vv + C[i, 2] * ww
    wx, wy, wz = x[10], x[11], x[12]
    xdot[3] = 0.5 * (-q1 * wx - q2 * wy - q3 * wz) * n
    xdot[4] = 0.5 * (q0 * wx + q2 * wz - q3 * wy) * n
    xdot[5] = 0.5 * (q0 * wy + q3 * wx - q1 * wz) * n
    xdot[6] = 0.5 * (q0 * wz + q1 * wy - q2 * wx) * n
    if aux.shape[0] > 0:
        for c in range(6):
            aux[c] = xdot[7 + c]
            aux[6 + c] = ext[c]
        aux[12] = wa
        aux[13] = wr_
        aux[14] = rho
        # joint torques the actuators supply (springs and dampers included); the joint
        # rows M_jb of the mass matrix are only needed here
        _crba_joints_i(tree, E, M, ch, cI)
        for k in range(nj):
            tq = b[6 + k] - ext[6 + k] + tree.stiffness[k] * theta[k] \
                + tree.damping[k] * v[6 + k]
            for c in range(6):
                tq += M[6 + k, c] * xdot[7 + c]
            aux[15 + k] = tq
        if added:
            # the added-mass load of the fuselage acceleration on the joints
            _added_mass_joint_loads(tree, E, P.added_mass, rho, xdot[7:13], A0, Fw, aux[15:])


_evaluate = njit(**_OPTS)(_evaluate_py)
_evaluate_i = njit(inline="always", **_OPTS)(_evaluate_py)


@njit(**_OPTS)
def flight_rhs_k(t, x, u, P):
    """State derivative x_dot (n_x,) of the flight model; arguments ``(t, x, u, params)``."""
    xdot = np.empty(x.shape[0])
    W0 = _workspace(P.tree.mass.shape[0])
    Pb, W = _borrowed(P, W0)
    _evaluate(t, borrow(x), borrow(u), Pb, W, borrow(xdot), np.empty(0))
    keep_alive(W0)
    return xdot


@njit(**_OPTS)
def flight_outputs_k(t, x, u, P):
    """Auxiliary outputs (``AUX_NAMES`` then the joint torques [N m]) at one instant."""
    xdot = np.empty(x.shape[0])
    aux = np.empty(15 + P.tree.mass.shape[0] - 1)
    W0 = _workspace(P.tree.mass.shape[0])
    Pb, W = _borrowed(P, W0)
    _evaluate(t, borrow(x), borrow(u), Pb, W, borrow(xdot), borrow(aux))
    keep_alive(W0)
    keep_alive(xdot)
    return aux


@njit(**_OPTS)
def rk4_k(x0, t0, dt, n_steps, U, P):
    """Classical fixed-step RK4 of :func:`flight_rhs_k` (compiled loop).

    ``U`` holds the inputs on the half-step grid, shape (2 n_steps + 1, n_u): row 2k at
    t0 + k dt, row 2k + 1 at the midpoint. The quaternion is renormalised after each step.
    Returns the states (n_steps + 1, n_x) and a flag that is False if the state became
    non-finite (the rest of the array is then NaN).
    """
    nx = x0.shape[0]
    X = np.empty((n_steps + 1, nx))
    X[0] = x0
    # the loop works on borrowed views (no reference counting); their owners stay alive
    # until keep_alive below
    own = np.empty((6, nx))
    W0 = _workspace(P.tree.mass.shape[0])
    noaux0 = np.empty(0)
    Pb, W = _borrowed(P, W0)
    S = borrow(own)
    Ub = borrow(U)
    noaux = borrow(noaux0)
    x, xt, k1, k2, k3, k4 = S[0], S[1], S[2], S[3], S[4], S[5]
    K = S[2:6]
    for i in range(nx):
        x[i] = x0[i]
    ok = True
    h2 = 0.5 * dt
    h6 = dt / 6.0
    for k in range(n_steps):
        t = t0 + k * dt
        # the four stages share one (inlined) evaluation site
        for st in range(4):
            if st == 0:
                for i in range(nx):
                    xt[i] = x[i]
                ts = t
                row = 2 * k
            elif st == 3:
                for i in range(nx):
                    xt[i] = x[i] + dt * k3[i]
                ts = t + dt
                row = 2 * k + 2
            else:
                kp = K[st - 1]
                for i in range(nx):
                    xt[i] = x[i] + h2 * kp[i]
                ts = t + h2
                row = 2 * k + 1
            _evaluate_i(ts, xt, Ub[row], Pb, W, K[st], noaux)
        finite = True
        for i in range(nx):
            x[i] += h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            if not math.isfinite(x[i]):
                finite = False
        n = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
        for i in range(3, 7):
            x[i] /= n
        if not finite:
            X[k + 1:] = np.nan
            ok = False
            break
        for i in range(nx):
            X[k + 1, i] = x[i]
    keep_alive(W0)
    keep_alive(own)
    keep_alive(noaux0)
    return X, ok


@njit(**_OPTS)
def outputs_k(T, X, U, P):
    """:func:`flight_outputs_k` at every row of ``X`` (inputs ``U`` on the same rows)."""
    n = X.shape[0]
    m = 15 + P.tree.mass.shape[0] - 1
    out = np.empty((n, m))
    W0 = _workspace(P.tree.mass.shape[0])
    xdot0 = np.empty(X.shape[1])
    Pb, W = _borrowed(P, W0)
    xdot = borrow(xdot0)
    Xb = borrow(X)
    Ub = borrow(U)
    ob = borrow(out)
    for k in range(n):
        _evaluate(T[k], Xb[k], Ub[k], Pb, W, xdot, ob[k])
    keep_alive(W0)
    keep_alive(xdot0)
    return out


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class FlightModel:
    """A vehicle that flies: multibody dynamics, aerodynamics and actuators (SPEC section 4).

    Parameters
    ----------
    vehicle : Vehicle, optional
        The vehicle (default: ``load_vehicle()``, the embedded Slow Hawk II class).
    surfaces : sequence of str, optional
        Aerodynamic surfaces to use (default: those marked active in the file, i.e. the
        strip wings and the flat-plate tail; name the regression surfaces to fly the
        identified-model structure instead).
    density : float, optional
        Air density [kg/m^3]; default: ISA density at the current altitude.

    Attributes
    ----------
    system : MultibodySystem
    aero : AeroModel
    actuators : ActuatorModel
    sensors : tuple
        Sensor specifications (:func:`ornithopter.sensors.validate_sensors`).
    params : FlightParams
        The packed parameters handed to the compiled RHS (still air).

    Examples
    --------
    >>> import ornithopter as orn
    >>> model = orn.FlightModel()
    >>> model.input_names
    ('throttle', 'elevator', 'rudder')
    """

    vehicle: Vehicle = field(default_factory=load_vehicle)
    surfaces: tuple[str, ...] | None = None
    density: float | None = None
    system: MultibodySystem = field(init=False, repr=False, compare=False)
    aero: AeroModel = field(init=False, repr=False, compare=False)
    actuators: ActuatorModel = field(init=False, repr=False, compare=False)
    sensors: tuple = field(init=False, repr=False, compare=False)
    params: FlightParams = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        veh = self.vehicle
        if not isinstance(veh, Vehicle):
            raise ModelError(f"vehicle must be a Vehicle, got {type(veh).__name__}")
        if self.surfaces is not None:
            object.__setattr__(self, "surfaces", tuple(self.surfaces))
        if self.density is not None and not (np.isfinite(self.density) and self.density >= 0):
            raise ModelError(f"density must be a non-negative number, got {self.density!r}")
        system = MultibodySystem(veh)
        aero = build_aero(veh, surfaces=self.surfaces)
        act = validate_actuators(veh)
        sensors = validate_sensors(veh)
        wings = []
        for role in ("wing_right", "wing_left"):
            try:
                wings.append(veh.joint_index(role))
            except KeyError:
                raise ModelError(f"vehicle {veh.name!r} has no joint with role {role!r}, "
                                 "which the flapping drive needs") from None
        am = aero.added_mass(rho=1.0)
        params = FlightParams(
            tree=system.tree,
            aero=aero.tables,
            drive=act.drive_params,
            wave_mean=float(act.mean),
            wave_a=act.wave_a,
            wave_b=act.wave_b,
            servo=act.servo_params,
            servo_joint=_ro(np.array([s.joint for s in act.servos], dtype=np.int64)),
            wing_joints=_ro(np.array(wings, dtype=np.int64)),
            density=-1.0 if self.density is None else float(self.density),
            wind_t0=0.0,
            wind_dt=1.0,
            wind=_ro(np.zeros((1, 3))),
            added_mass=_ro(am) if np.any(am != 0.0) else _NO_ADDED_MASS,
        )
        object.__setattr__(self, "system", system)
        object.__setattr__(self, "aero", aero)
        object.__setattr__(self, "actuators", act)
        object.__setattr__(self, "sensors", sensors)
        object.__setattr__(self, "params", params)

    # ------------------------------------------------------------------ names and sizes
    @property
    def n_x(self) -> int:
        """Number of states."""
        return N_BASE + self.actuators.n_states

    @property
    def n_u(self) -> int:
        """Number of inputs."""
        return 1 + len(self.actuators.servos)

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the states, in order (module docstring)."""
        return ("x", "y", "z", "q0", "q1", "q2", "q3", "u", "v", "w", "p", "q", "r",
                *self.actuators.state_names)

    @property
    def input_names(self) -> tuple[str, ...]:
        """``("throttle", <servo inputs>...)``."""
        return ("throttle", *(s.input for s in self.actuators.servos))

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Name of each joint (its body's name)."""
        return tuple(b.name for b in self.vehicle.bodies[1:])

    def servo_joint_channel(self, i: int) -> str:
        """Log channel of servo ``i``'s joint angle (``tail_pitch`` / ``tail_roll`` / role)."""
        return self.actuators.servos[i].role or self.actuators.servos[i].name

    def params_with_wind(self, wind: WindField | None) -> FlightParams:
        """The model's parameters with a wind table (None: still air).

        ``wind.rates`` (the air's angular velocity, rotary gusts) fills
        ``FlightParams.wind_rates``; a field without rates, or with rates that are all zero,
        gets the default one-row zero table, which the RHS skips. A
        :class:`~ornithopter.aero.wind.DrydenGusts` is flown through its ``field``.
        """
        if wind is None:
            return self.params
        if isinstance(wind, DrydenGusts):
            raise ModelError("wind must be a WindField; fly DrydenGusts through its .field "
                             "(the translational gusts with the air's rotation)")
        if not isinstance(wind, WindField):
            raise ModelError(f"wind must be a WindField, got {type(wind).__name__}")
        rates = _NO_RATES
        if wind.rates is not None and np.any(wind.rates != 0.0):
            rates = _ro(np.asarray(wind.rates, dtype=float))
        return self.params._replace(wind_t0=float(wind.t0), wind_dt=float(wind.dt),
                                    wind=_ro(np.asarray(wind.values, dtype=float)),
                                    wind_rates=rates)

    # ------------------------------------------------------------------ evaluation
    def _check_xu(self, x: object, u: object) -> tuple[np.ndarray, np.ndarray]:
        xa = np.ascontiguousarray(x, dtype=float)
        ua = np.ascontiguousarray(u, dtype=float)
        if xa.shape != (self.n_x,) or not np.all(np.isfinite(xa)):
            raise ModelError(f"x must be finite with shape ({self.n_x},), got {xa.shape}")
        if ua.shape != (self.n_u,) or not np.all(np.isfinite(ua)):
            raise ModelError(f"u must be finite with shape ({self.n_u},), got {ua.shape}")
        if np.linalg.norm(xa[3:7]) < 1e-9:
            raise ModelError("the attitude quaternion x[3:7] is zero")
        return xa, ua

    def rhs(self, t: float, x: np.ndarray, u: np.ndarray,
            params: FlightParams | None = None) -> np.ndarray:
        """State derivative dx/dt (n_x,) at time t [s], state x, inputs u.

        Parameters
        ----------
        t : float
            Time [s] (used for the wind table).
        x : (n_x,)
            State (``state_names``).
        u : (n_u,)
            Inputs (``input_names``): throttle [0-1], servo commands [rad].
        params : FlightParams, optional
            Default: ``self.params`` (still air).
        """
        xa, ua = self._check_xu(x, u)
        return flight_rhs_k(float(t), xa, ua, self.params if params is None else params)

    def outputs(self, t: float, x: np.ndarray, u: np.ndarray,
                params: FlightParams | None = None) -> dict[str, float]:
        """Auxiliary outputs at one instant: accelerations, aero loads, joint torques."""
        xa, ua = self._check_xu(x, u)
        aux = flight_outputs_k(float(t), xa, ua, self.params if params is None else params)
        names = (*AUX_NAMES, *(f"tau_{n}" for n in self.joint_names))
        return dict(zip(names, (float(a) for a in aux), strict=True))

    # ------------------------------------------------------------------ states
    def throttle_for_frequency(self, frequency: float) -> float:
        """Throttle [0-1] whose steady flapping frequency is ``frequency`` [Hz]."""
        d = self.actuators.drive
        th = (float(frequency) - d.offset) / d.gain
        if not (0.0 <= th <= 1.0) or not (d.min_frequency <= frequency <= d.max_frequency):
            raise ModelError(f"flapping frequency {frequency} Hz is outside the drive's range "
                             f"[{d.min_frequency}, {min(d.max_frequency, d.offset + d.gain)}]")
        return th

    def initial_state(self, *, airspeed: float = 4.0, pitch: float = 0.0,
                      alpha: float | None = None, altitude: float = 10.0,
                      throttle: float | None = None, servo_u: np.ndarray | None = None,
                      phase: float = 0.0) -> np.ndarray:
        """A wings-level starting state flying straight north.

        Parameters
        ----------
        airspeed : float
            Airspeed [m/s] of the reference point.
        pitch : float
            Pitch angle [rad].
        alpha : float, optional
            Angle of attack [rad]; default equal to ``pitch`` (level flight path).
        altitude : float
            Height [m] (z = -altitude).
        throttle : float, optional
            Sets the starting flapping frequency; default: the vehicle's stroke frequency.
        servo_u : (n_s,), optional
            Starting servo positions [rad] (default 0).
        phase : float
            Starting crank (stroke) phase [-].
        """
        if throttle is None:
            throttle = self.throttle_for_frequency(self.vehicle.stroke.frequency)
        a = pitch if alpha is None else float(alpha)
        x = np.zeros(self.n_x)
        x[2] = -float(altitude)
        x[3] = math.cos(pitch / 2.0)
        x[5] = math.sin(pitch / 2.0)
        x[7] = airspeed * math.cos(a)
        x[9] = airspeed * math.sin(a)
        x[N_BASE:] = self.actuators.steady_state(throttle=throttle, servo_u=servo_u, phase=phase)
        return x

    def joint_state(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles theta (n_j,) [rad] and rates (n_j,) [rad/s] prescribed by state x."""
        xa, ua = self._check_xu(x, u)
        _d, wing, servo = self.actuators.derivatives(xa[N_BASE:], throttle=ua[0],
                                                     servo_u=ua[1:])
        nj = self.system.n_j
        theta = np.zeros(nj)
        thd = np.zeros(nj)
        for j in self.params.wing_joints:
            theta[j], thd[j] = wing[0], wing[1]
        for i, j in enumerate(self.params.servo_joint):
            theta[j], thd[j] = servo[i, 0], servo[i, 1]
        return theta, thd


def warm() -> None:
    """Compile the flight-model kernels."""
    model = FlightModel()
    x = model.initial_state()
    u = np.array([model.throttle_for_frequency(model.vehicle.stroke.frequency), 0.0, 0.0])
    U = np.tile(u, (3, 1))
    X, _ = rk4_k(x, 0.0, 1e-3, 1, U, model.params)
    outputs_k(np.zeros(2), X, U[:2], model.params)
    # the same with a wind table (gusts, turbulence) and through simulate()'s chunked path
    from ornithopter.aero.wind import constant_wind
    from ornithopter.sim.simulation import simulate

    simulate(model, 0.002, x0=x, wind=constant_wind([1.0, 0.0, 0.0]), sensors=False,
             progress=lambda f: None)
