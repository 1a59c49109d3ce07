"""Compiled (numba) kernels of the multibody core.

Every kernel takes ``tree`` (a :class:`Tree`, the packed arrays of a
:class:`~ornithopter.multibody.MultibodySystem`, ``sys.tree``) so that other compiled code
(the flight model's right-hand side) can call them without Python overhead.

Conventions
-----------
* Spatial vectors are **linear first**: a motion (twist) ``[v; w]`` is the velocity of the
  frame origin and the angular velocity, a force (wrench) ``[f; n]`` is the force and the
  moment about the frame origin, both in the frame's own axes (Featherstone, "Rigid Body
  Dynamics Algorithms", 2008, ch. 2, with the linear and angular blocks swapped).
* Body ``i > 0`` hangs from ``parent[i]`` by joint ``k = i - 1``. The parent-to-child
  coordinate rotation is ``E_i = R_rel^T`` with ``R_rel = Rot(a, theta) @ rotation``
  (DESIGN.md), so ``E_i = E0 - sin(theta) E1 + (1 - cos(theta)) E2`` with
  ``E0 = rotation^T``, ``E1 = rotation^T [a]x``, ``E2 = rotation^T [a]x^2`` (Rodrigues).
  The joint's motion subspace in child coordinates is ``S_i = [0; s_i]`` with the constant
  ``s_i = rotation^T a``.
* The motion transform parent -> child is ``v' = E (v + w x r)``, ``w' = E w`` and its
  force transpose child -> parent is ``f = E^T f'``, ``n = E^T n' + r x E^T f'``
  (Featherstone 2008, ch. 2), with ``r`` the joint origin in the parent frame.
* The fuselage quasi-velocities ``v[0:6] = [u v w p q r]`` are its twist in body axes; their
  time derivatives are exactly its spatial acceleration in body coordinates, which is why
  the floating-base RNEA/CRBA below solve the Boltzmann-Hamel equations in these
  quasi-velocities (Featherstone 2008, ch. 9; Grauer & Hubbard 2013, ch. 3).
* Gravity (``tree.gravity`` [m/s^2] along +z NED) enters as a fictitious upward acceleration
  of the base (Featherstone 2008, ch. 5).
"""

from __future__ import annotations

from math import cos, sin, sqrt
from typing import NamedTuple

import numpy as np
from numba import njit

# The hot kernels: no Python division checks, FMA contraction allowed, NaN/inf semantics kept.
_OPTS = {"cache": True, "error_model": "numpy", "fastmath": {"contract", "arcp", "nsz"}}

__all__ = [
    "Tree",
    "bias_k",
    "body_jacobians_k",
    "body_poses_k",
    "body_velocities_k",
    "coriolis_k",
    "forward_dynamics_k",
    "generalized_force_k",
    "gravity_k",
    "jacobian_derivatives_k",
    "mass_matrix_k",
    "prescribed_dynamics_k",
    "rollout_k",
]


class Tree(NamedTuple):
    """Packed, read-only description of a body tree (``MultibodySystem.tree``).

    Attributes
    ----------
    parent : int64 (n_b,)
        Parent index of each body (-1 for the fuselage); parents precede children.
    r : (n_b, 3)
        Joint origin of each body in its parent's frame [m] (zeros for the fuselage).
    a : (n_b, 3)
        Unit joint axis in the parent's frame [-].
    s : (n_b, 3)
        Unit joint axis in the child's frame, ``rotation^T a`` [-].
    E0, E1, E2 : (n_b, 3, 3)
        Rodrigues terms of the parent-to-child rotation (module docstring) [-].
    mass : (n_b,)
        Body masses [kg].
    com : (n_b, 3)
        CoM in the body frame [m].
    h : (n_b, 3)
        First mass moment ``mass * com`` [kg m].
    Ic : (n_b, 3, 3)
        Inertia about the CoM, body axes [kg m^2].
    Io : (n_b, 3, 3)
        Inertia about the body frame origin, body axes [kg m^2].
    stiffness, damping : (n_j,)
        Joint springs [N m/rad] (rest angle 0) and dampers [N m s/rad].
    gravity : float
        Gravitational acceleration along +z NED [m/s^2].
    """

    parent: np.ndarray
    r: np.ndarray
    a: np.ndarray
    s: np.ndarray
    E0: np.ndarray
    E1: np.ndarray
    E2: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    h: np.ndarray
    Ic: np.ndarray
    Io: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    gravity: float


# ----------------------------------------------------------------------------------------
# small inline helpers (3-vectors and 3x3 matrices, written out to avoid allocation)
# ----------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


def _joint_rotations_py(tree, pos, off, E):
    """Fill E[i] = parent-to-child rotation of every body (E[0] = identity); the joint
    angles are ``pos[off:off + n_j]``."""
    nb = tree.mass.shape[0]
    for x in range(3):
        for y in range(3):
            E[0, x, y] = 1.0 if x == y else 0.0
    for i in range(1, nb):
        th = pos[off + i - 1]
        sn = sin(th)
        c1 = 1.0 - cos(th)
        for x in range(3):
            for y in range(3):
                E[i, x, y] = tree.E0[i, x, y] - sn * tree.E1[i, x, y] + c1 * tree.E2[i, x, y]


_joint_rotations = njit(**_OPTS)(_joint_rotations_py)
_joint_rotations_i = njit(inline="always", **_OPTS)(_joint_rotations_py)


@njit(cache=True, inline="always")
def _mx_rows(E, r, i, S, sp, D, dp):
    """D[dp] = X_i S[sp] for twists stored as rows [v; w] (parent -> child)."""
    w0, w1, w2 = S[sp, 3], S[sp, 4], S[sp, 5]
    c0, c1, c2 = _cross(w0, w1, w2, r[i, 0], r[i, 1], r[i, 2])
    t0 = S[sp, 0] + c0
    t1 = S[sp, 1] + c1
    t2 = S[sp, 2] + c2
    for x in range(3):
        D[dp, x] = E[i, x, 0] * t0 + E[i, x, 1] * t1 + E[i, x, 2] * t2
        D[dp, 3 + x] = E[i, x, 0] * w0 + E[i, x, 1] * w1 + E[i, x, 2] * w2


@njit(cache=True, inline="always")
def _fx_scalar(E, r, i, f0, f1, f2, n0, n1, n2):
    """X_i^T [f; n] (child -> parent wrench) on scalars; returns six scalars."""
    g0 = E[i, 0, 0] * f0 + E[i, 1, 0] * f1 + E[i, 2, 0] * f2
    g1 = E[i, 0, 1] * f0 + E[i, 1, 1] * f1 + E[i, 2, 1] * f2
    g2 = E[i, 0, 2] * f0 + E[i, 1, 2] * f1 + E[i, 2, 2] * f2
    m0 = E[i, 0, 0] * n0 + E[i, 1, 0] * n1 + E[i, 2, 0] * n2
    m1 = E[i, 0, 1] * n0 + E[i, 1, 1] * n1 + E[i, 2, 1] * n2
    m2 = E[i, 0, 2] * n0 + E[i, 1, 2] * n1 + E[i, 2, 2] * n2
    c0, c1, c2 = _cross(r[i, 0], r[i, 1], r[i, 2], g0, g1, g2)
    return g0, g1, g2, m0 + c0, m1 + c1, m2 + c2


@njit(cache=True, inline="always")
def _fx_add_rows(E, r, i, S, sp, D, dp):
    """D[dp] += X_i^T S[sp] for wrenches stored as rows [f; n]."""
    g0, g1, g2, m0, m1, m2 = _fx_scalar(E, r, i, S[sp, 0], S[sp, 1], S[sp, 2], S[sp, 3],
                                        S[sp, 4], S[sp, 5])
    D[dp, 0] += g0
    D[dp, 1] += g1
    D[dp, 2] += g2
    D[dp, 3] += m0
    D[dp, 4] += m1
    D[dp, 5] += m2


@njit(cache=True, inline="always")
def _motion_xform(E, i, r, v, w, out_v, out_w):
    """[out_v; out_w] = X_i [v; w] (parent -> child twist)."""
    c0, c1, c2 = _cross(w[0], w[1], w[2], r[i, 0], r[i, 1], r[i, 2])
    t0 = v[0] + c0
    t1 = v[1] + c1
    t2 = v[2] + c2
    for x in range(3):
        out_v[x] = E[i, x, 0] * t0 + E[i, x, 1] * t1 + E[i, x, 2] * t2
        out_w[x] = E[i, x, 0] * w[0] + E[i, x, 1] * w[1] + E[i, x, 2] * w[2]


# ----------------------------------------------------------------------------------------
# kinematics
# ----------------------------------------------------------------------------------------


@njit(cache=True)
def body_poses_k(tree, theta):
    """Rotation (n_b, 3, 3) [body -> fuselage axes] and origin (n_b, 3) [m, fuselage axes].

    Forward kinematics along the tree: ``R_i = R_p Rot(a, theta) rotation``,
    ``o_i = o_p + R_p r_i`` (DESIGN.md "Joints").
    """
    nb = tree.mass.shape[0]
    E = np.empty((nb, 3, 3))
    _joint_rotations(tree, theta, 0, E)
    R = np.zeros((nb, 3, 3))
    o = np.zeros((nb, 3))
    for x in range(3):
        R[0, x, x] = 1.0
    for i in range(1, nb):
        p = tree.parent[i]
        for x in range(3):
            o[i, x] = o[p, x] + R[p, x, 0] * tree.r[i, 0] + R[p, x, 1] * tree.r[i, 1] \
                + R[p, x, 2] * tree.r[i, 2]
            for y in range(3):
                # R_rel = E^T, so R_i = R_p E_i^T
                R[i, x, y] = R[p, x, 0] * E[i, y, 0] + R[p, x, 1] * E[i, y, 1] \
                    + R[p, x, 2] * E[i, y, 2]
    return R, o


@njit(cache=True, inline="always")
def _velocities(tree, E, v, V):
    """V[i] = [v_i; w_i], twist of body frame i in its own axes."""
    nb = tree.mass.shape[0]
    for x in range(6):
        V[0, x] = v[x]
    for i in range(1, nb):
        p = tree.parent[i]
        _mx_rows(E, tree.r, i, V, p, V, i)
        qd = v[5 + i]
        for x in range(3):
            V[i, 3 + x] += tree.s[i, x] * qd


@njit(cache=True)
def body_velocities_k(tree, theta, v):
    """Twist (n_b, 6) of every body frame, [origin velocity [m/s]; angular [rad/s]], own axes."""
    nb = tree.mass.shape[0]
    E = np.empty((nb, 3, 3))
    _joint_rotations(tree, theta, 0, E)
    V = np.empty((nb, 6))
    _velocities(tree, E, v, V)
    return V


@njit(cache=True)
def body_jacobians_k(tree, theta):
    """Frame-origin Jacobians J (n_b, 6, n_v): twist of body i in its axes = J[i] @ v.

    Recursion ``J_0 = I_6``, ``J_i = X_i J_p + S_i e_(5+i)`` (Featherstone 2008, ch. 3).
    """
    nb = tree.mass.shape[0]
    nv = nb + 5
    E = np.empty((nb, 3, 3))
    _joint_rotations(tree, theta, 0, E)
    J = np.zeros((nb, 6, nv))
    for x in range(6):
        J[0, x, x] = 1.0
    col_v = np.empty(3)
    col_w = np.empty(3)
    out_v = np.empty(3)
    out_w = np.empty(3)
    for i in range(1, nb):
        p = tree.parent[i]
        for c in range(nv):
            for x in range(3):
                col_v[x] = J[p, x, c]
                col_w[x] = J[p, 3 + x, c]
            _motion_xform(E, i, tree.r, col_v, col_w, out_v, out_w)
            for x in range(3):
                J[i, x, c] = out_v[x]
                J[i, 3 + x, c] = out_w[x]
        for x in range(3):
            J[i, 3 + x, 5 + i] += tree.s[i, x]
    return J


@njit(cache=True)
def jacobian_derivatives_k(tree, theta):
    """dJ (n_b, n_j, 6, n_v): partial derivative of ``body_jacobians_k`` by each joint angle.

    From ``dX_i/dtheta_i = -crm(S_i) X_i`` (Featherstone 2008, ch. 2-4, for a revolute joint):
    ``dJ_i/dtheta_k = X_i dJ_p/dtheta_k - [k = i - 1] crm(S_i) J_i``, with
    ``crm([0; s]) [v; w] = [s x v; s x w]``.
    """
    nb = tree.mass.shape[0]
    nj = nb - 1
    nv = nb + 5
    E = np.empty((nb, 3, 3))
    _joint_rotations(tree, theta, 0, E)
    J = body_jacobians_k(tree, theta)
    dJ = np.zeros((nb, nj, 6, nv))
    col_v = np.empty(3)
    col_w = np.empty(3)
    out_v = np.empty(3)
    out_w = np.empty(3)
    for i in range(1, nb):
        p = tree.parent[i]
        for k in range(nj):
            for c in range(nv):
                for x in range(3):
                    col_v[x] = dJ[p, k, x, c]
                    col_w[x] = dJ[p, k, 3 + x, c]
                _motion_xform(E, i, tree.r, col_v, col_w, out_v, out_w)
                for x in range(3):
                    dJ[i, k, x, c] = out_v[x]
                    dJ[i, k, 3 + x, c] = out_w[x]
        k = i - 1
        s0, s1, s2 = tree.s[i, 0], tree.s[i, 1], tree.s[i, 2]
        for c in range(nv):
            a0, a1, a2 = _cross(s0, s1, s2, J[i, 0, c], J[i, 1, c], J[i, 2, c])
            b0, b1, b2 = _cross(s0, s1, s2, J[i, 3, c], J[i, 4, c], J[i, 5, c])
            dJ[i, k, 0, c] -= a0
            dJ[i, k, 1, c] -= a1
            dJ[i, k, 2, c] -= a2
            dJ[i, k, 3, c] -= b0
            dJ[i, k, 4, c] -= b1
            dJ[i, k, 5, c] -= b2
    return dJ


# ----------------------------------------------------------------------------------------
# composite-rigid-body algorithm (mass matrix)
# ----------------------------------------------------------------------------------------


def _composite_py(tree, E, M, cm, ch, cI):
    """First half of the CRBA: composite inertias and the fuselage block M[0:6, 0:6].

    Composite inertias are carried as (mass, first moment h, inertia about the frame
    origin) and shifted with the rigid-body inertia transform of Featherstone (2008, ch. 2),
    ``I_B = I_A - (h x d x + d x h x) - m d x d x`` for the origin moved by ``d``, which
    stays valid for massless links. With prescribed joints this block is all the fuselage
    rows need (the coupling enters through the RNEA with the joint accelerations).
    """
    nb = tree.mass.shape[0]
    for i in range(nb):
        cm[i] = tree.mass[i]
        for x in range(3):
            ch[i, x] = tree.h[i, x]
            for y in range(3):
                cI[i, x, y] = tree.Io[i, x, y]
    for i in range(nb - 1, 0, -1):
        p = tree.parent[i]
        m = cm[i]
        # rotate into parent axes: h' = E^T h, I' = E^T I E
        hp0 = E[i, 0, 0] * ch[i, 0] + E[i, 1, 0] * ch[i, 1] + E[i, 2, 0] * ch[i, 2]
        hp1 = E[i, 0, 1] * ch[i, 0] + E[i, 1, 1] * ch[i, 1] + E[i, 2, 1] * ch[i, 2]
        hp2 = E[i, 0, 2] * ch[i, 0] + E[i, 1, 2] * ch[i, 1] + E[i, 2, 2] * ch[i, 2]
        d0, d1, d2 = tree.r[i, 0], tree.r[i, 1], tree.r[i, 2]
        dd = d0 * d0 + d1 * d1 + d2 * d2
        hd = hp0 * d0 + hp1 * d1 + hp2 * d2
        hv = (hp0, hp1, hp2)
        dv = (d0, d1, d2)
        for x in range(3):
            # T = I E (column x of E^T I E is E^T (I E[:, x]))
            t0 = cI[i, 0, 0] * E[i, 0, x] + cI[i, 0, 1] * E[i, 1, x] + cI[i, 0, 2] * E[i, 2, x]
            t1 = cI[i, 1, 0] * E[i, 0, x] + cI[i, 1, 1] * E[i, 1, x] + cI[i, 1, 2] * E[i, 2, x]
            t2 = cI[i, 2, 0] * E[i, 0, x] + cI[i, 2, 1] * E[i, 1, x] + cI[i, 2, 2] * E[i, 2, x]
            for y in range(x, 3):
                t = E[i, 0, y] * t0 + E[i, 1, y] * t1 + E[i, 2, y] * t2
                # -(h^ d^ + d^ h^) = 2 (h.d) I - d h^T - h d^T;  -m d^ d^ = m (dd I - d d^T)
                if x == y:
                    t += 2.0 * hd + m * dd
                t -= dv[x] * hv[y] + hv[x] * dv[y] + m * dv[x] * dv[y]
                cI[p, x, y] += t
                if y != x:
                    cI[p, y, x] += t
        ch[p, 0] += hp0 + m * d0
        ch[p, 1] += hp1 + m * d1
        ch[p, 2] += hp2 + m * d2
        cm[p] += m
    # base block [[m I, -h^], [h^, I_o]]
    h0, h1, h2 = ch[0, 0], ch[0, 1], ch[0, 2]
    for x in range(6):
        for y in range(6):
            M[x, y] = 0.0
    for x in range(3):
        M[x, x] = cm[0]
        for y in range(3):
            M[3 + x, 3 + y] = cI[0, x, y]
    M[0, 4] = h2
    M[0, 5] = -h1
    M[1, 3] = -h2
    M[1, 5] = h0
    M[2, 3] = h1
    M[2, 4] = -h0
    for x in range(3):
        for y in range(3):
            M[3 + y, x] = M[x, 3 + y]


_composite_i = njit(inline="always", **_OPTS)(_composite_py)


def _crba_joints_py(tree, E, M, ch, cI):
    """Second half of the CRBA: the joint rows and columns of M, from the composite
    inertias ``ch``, ``cI`` of :func:`_composite_py` (Featherstone 2008, ch. 6)."""
    nb = tree.mass.shape[0]
    nv = nb + 5
    for i in range(1, nb):
        k = 5 + i
        for c in range(6, nv):
            M[k, c] = 0.0
            M[c, k] = 0.0
    for i in range(1, nb):
        k = 5 + i
        s0, s1, s2 = tree.s[i, 0], tree.s[i, 1], tree.s[i, 2]
        # F = Ic_i S_i = [s x h; I_o s]
        f0, f1, f2 = _cross(s0, s1, s2, ch[i, 0], ch[i, 1], ch[i, 2])
        n0 = cI[i, 0, 0] * s0 + cI[i, 0, 1] * s1 + cI[i, 0, 2] * s2
        n1 = cI[i, 1, 0] * s0 + cI[i, 1, 1] * s1 + cI[i, 1, 2] * s2
        n2 = cI[i, 2, 0] * s0 + cI[i, 2, 1] * s1 + cI[i, 2, 2] * s2
        M[k, k] = s0 * n0 + s1 * n1 + s2 * n2
        j = i
        while tree.parent[j] > 0:
            f0, f1, f2, n0, n1, n2 = _fx_scalar(E, tree.r, j, f0, f1, f2, n0, n1, n2)
            j = tree.parent[j]
            val = tree.s[j, 0] * n0 + tree.s[j, 1] * n1 + tree.s[j, 2] * n2
            M[k, 5 + j] = val
            M[5 + j, k] = val
        f0, f1, f2, n0, n1, n2 = _fx_scalar(E, tree.r, j, f0, f1, f2, n0, n1, n2)
        M[0, k] = f0
        M[1, k] = f1
        M[2, k] = f2
        M[3, k] = n0
        M[4, k] = n1
        M[5, k] = n2
        M[k, 0] = f0
        M[k, 1] = f1
        M[k, 2] = f2
        M[k, 3] = n0
        M[k, 4] = n1
        M[k, 5] = n2


_crba_joints_i = njit(inline="always", **_OPTS)(_crba_joints_py)


def _crba_py(tree, E, M, cm, ch, cI):
    """Mass matrix by the composite-rigid-body algorithm (Featherstone 2008, ch. 6 and 9):
    :func:`_composite_py` then :func:`_crba_joints_py`."""
    _composite_i(tree, E, M, cm, ch, cI)
    _crba_joints_i(tree, E, M, ch, cI)


_crba = njit(**_OPTS)(_crba_py)
_crba_i = njit(inline="always", **_OPTS)(_crba_py)


@njit(cache=True)
def mass_matrix_k(tree, theta):
    """Mass matrix M(theta) (n_v, n_v) [kg, kg m, kg m^2] by the CRBA."""
    nb = tree.mass.shape[0]
    nv = nb + 5
    E = np.empty((nb, 3, 3))
    _joint_rotations(tree, theta, 0, E)
    M = np.empty((nv, nv))
    _crba(tree, E, M, np.empty(nb), np.empty((nb, 3)), np.empty((nb, 3, 3)))
    return M


# ----------------------------------------------------------------------------------------
# recursive Newton-Euler (bias forces, inverse dynamics)
# ----------------------------------------------------------------------------------------


def _rnea_core_py(tree, E, q0, q1, q2, q3, v, vd, grav, V, A, F, out, v_known):
    """Inverse dynamics: out = M vd + C(v) v + grav * g (Featherstone 2008, ch. 5 and 9).

    ``vd`` holds the quasi-acceleration (fuselage spatial acceleration in body coordinates
    and joint accelerations); ``grav`` is 1.0 to include gravity, 0.0 to leave it out;
    ``q0..q3`` is the attitude quaternion q_nb (need not be unit). With ``v_known`` the
    body twists ``V`` already hold :func:`_velocities` of ``v`` (the same arithmetic as the
    forward pass here, which then skips them).
    """
    nb = tree.mass.shape[0]
    # gravity in fuselage axes: g_b = C_nb^T [0, 0, g] = g * (third row of C_nb)
    inv = grav * tree.gravity / (q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    for x in range(6):
        if not v_known:
            V[0, x] = v[x]
        A[0, x] = vd[x]
    A[0, 0] -= 2.0 * (q1 * q3 - q0 * q2) * inv
    A[0, 1] -= 2.0 * (q2 * q3 + q0 * q1) * inv
    A[0, 2] -= (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * inv
    for i in range(nb):
        if i > 0:
            p = tree.parent[i]
            _mx_rows(E, tree.r, i, A, p, A, i)
            qd = v[5 + i]
            qdd = vd[5 + i]
            s0, s1, s2 = tree.s[i, 0], tree.s[i, 1], tree.s[i, 2]
            if not v_known:
                _mx_rows(E, tree.r, i, V, p, V, i)
                V[i, 3] += s0 * qd
                V[i, 4] += s1 * qd
                V[i, 5] += s2 * qd
            # a_i = X a_p + S qdd + V_i x (S qd)
            c0, c1, c2 = _cross(V[i, 0], V[i, 1], V[i, 2], s0, s1, s2)
            d0, d1, d2 = _cross(V[i, 3], V[i, 4], V[i, 5], s0, s1, s2)
            A[i, 0] += c0 * qd
            A[i, 1] += c1 * qd
            A[i, 2] += c2 * qd
            A[i, 3] += s0 * qdd + d0 * qd
            A[i, 4] += s1 * qdd + d1 * qd
            A[i, 5] += s2 * qdd + d2 * qd
        m = tree.mass[i]
        if m == 0.0:
            for x in range(6):
                F[i, x] = 0.0
            continue
        h0, h1, h2 = tree.h[i, 0], tree.h[i, 1], tree.h[i, 2]
        vv0, vv1, vv2 = V[i, 0], V[i, 1], V[i, 2]
        w0, w1, w2 = V[i, 3], V[i, 4], V[i, 5]
        # momentum I V = [m v - h x w; h x v + Io w]
        c0, c1, c2 = _cross(h0, h1, h2, w0, w1, w2)
        p0 = m * vv0 - c0
        p1 = m * vv1 - c1
        p2 = m * vv2 - c2
        c0, c1, c2 = _cross(h0, h1, h2, vv0, vv1, vv2)
        l0 = c0 + tree.Io[i, 0, 0] * w0 + tree.Io[i, 0, 1] * w1 + tree.Io[i, 0, 2] * w2
        l1 = c1 + tree.Io[i, 1, 0] * w0 + tree.Io[i, 1, 1] * w1 + tree.Io[i, 1, 2] * w2
        l2 = c2 + tree.Io[i, 2, 0] * w0 + tree.Io[i, 2, 1] * w1 + tree.Io[i, 2, 2] * w2
        # I a
        a0, a1, a2 = A[i, 0], A[i, 1], A[i, 2]
        b0, b1, b2 = A[i, 3], A[i, 4], A[i, 5]
        c0, c1, c2 = _cross(h0, h1, h2, b0, b1, b2)
        e0, e1, e2 = _cross(h0, h1, h2, a0, a1, a2)
        # V x* (I V) = [w x p; w x l + v x p]
        x0, x1, x2 = _cross(w0, w1, w2, p0, p1, p2)
        y0, y1, y2 = _cross(w0, w1, w2, l0, l1, l2)
        z0, z1, z2 = _cross(vv0, vv1, vv2, p0, p1, p2)
        F[i, 0] = m * a0 - c0 + x0
        F[i, 1] = m * a1 - c1 + x1
        F[i, 2] = m * a2 - c2 + x2
        F[i, 3] = e0 + tree.Io[i, 0, 0] * b0 + tree.Io[i, 0, 1] * b1 + tree.Io[i, 0, 2] * b2 \
            + y0 + z0
        F[i, 4] = e1 + tree.Io[i, 1, 0] * b0 + tree.Io[i, 1, 1] * b1 + tree.Io[i, 1, 2] * b2 \
            + y1 + z1
        F[i, 5] = e2 + tree.Io[i, 2, 0] * b0 + tree.Io[i, 2, 1] * b1 + tree.Io[i, 2, 2] * b2 \
            + y2 + z2
    for i in range(nb - 1, 0, -1):
        out[5 + i] = tree.s[i, 0] * F[i, 3] + tree.s[i, 1] * F[i, 4] + tree.s[i, 2] * F[i, 5]
        _fx_add_rows(E, tree.r, i, F, i, F, tree.parent[i])
    for x in range(6):
        out[x] = F[0, x]


_rnea_core_i = njit(inline="always", **_OPTS)(_rnea_core_py)


def _rnea_py(tree, E, q0, q1, q2, q3, v, vd, grav, V, A, F, out):
    """:func:`_rnea_core_py` computing the body twists ``V`` itself."""
    _rnea_core_i(tree, E, q0, q1, q2, q3, v, vd, grav, V, A, F, out, False)


_rnea = njit(**_OPTS)(_rnea_py)
_rnea_i = njit(inline="always", **_OPTS)(_rnea_py)


@njit(cache=True)
def bias_k(tree, q_nb, theta, v):
    """Bias forces C(p, v) v + g(p) (n_v,) [N, N m] by the RNEA (springs not included)."""
    nb = tree.mass.shape[0]
    nv = nb + 5
    E = np.empty((nb, 3, 3))
    _joint_rotations(tree, theta, 0, E)
    out = np.empty(nv)
    _rnea(tree, E, q_nb[0], q_nb[1], q_nb[2], q_nb[3], v, np.zeros(nv), 1.0,
          np.empty((nb, 6)), np.empty((nb, 6)), np.empty((nb, 6)), out)
    return out


@njit(cache=True)
def coriolis_k(tree, theta, v):
    """C(p, v) v (n_v,) [N, N m] by the RNEA without gravity."""
    nb = tree.mass.shape[0]
    nv = nb + 5
    E = np.empty((nb, 3, 3))
    _joint_rotations(tree, theta, 0, E)
    out = np.empty(nv)
    _rnea(tree, E, 1.0, 0.0, 0.0, 0.0, v, np.zeros(nv), 0.0, np.empty((nb, 6)),
          np.empty((nb, 6)), np.empty((nb, 6)), out)
    return out


@njit(cache=True)
def gravity_k(tree, q_nb, theta):
    """Generalized gravity g(p) (n_v,) [N, N m] (the gradient of the gravity potential)."""
    nb = tree.mass.shape[0]
    nv = nb + 5
    E = np.empty((nb, 3, 3))
    _joint_rotations(tree, theta, 0, E)
    out = np.empty(nv)
    z = np.zeros(nv)
    _rnea(tree, E, q_nb[0], q_nb[1], q_nb[2], q_nb[3], z, z, 1.0, np.empty((nb, 6)),
          np.empty((nb, 6)), np.empty((nb, 6)), out)
    return out


@njit(cache=True)
def generalized_force_k(tree, theta, wrenches):
    """Generalized force sum_b J_b^T [F_b; M_b] (n_v,) of body wrenches (n_b, 6).

    Each wrench is in its body's axes with the moment about the body frame origin [N, N m];
    accumulated tip to root by the force transforms (the transpose of the Jacobian
    recursion).
    """
    nb = tree.mass.shape[0]
    nv = nb + 5
    E = np.empty((nb, 3, 3))
    _joint_rotations(tree, theta, 0, E)
    F = np.empty((nb, 6))
    for i in range(nb):
        for x in range(6):
            F[i, x] = wrenches[i, x]
    out = np.empty(nv)
    for i in range(nb - 1, 0, -1):
        out[5 + i] = tree.s[i, 0] * F[i, 3] + tree.s[i, 1] * F[i, 4] + tree.s[i, 2] * F[i, 5]
        _fx_add_rows(E, tree.r, i, F, i, F, tree.parent[i])
    for x in range(6):
        out[x] = F[0, x]
    return out


# ----------------------------------------------------------------------------------------
# forward and prescribed dynamics
# ----------------------------------------------------------------------------------------


def _cholesky_solve_py(M, b, n, x, invd):
    """Solve M x = b for symmetric positive definite M (leading n x n block) in place.

    M's lower triangle is overwritten by its Cholesky factor (Golub & Van Loan, "Matrix
    Computations", sec. 4.2); ``invd`` receives the reciprocal pivots. Returns False when
    a pivot is not positive (M not positive definite).
    """
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= M[j, k] * M[j, k]
        if not d > 0.0:
            return False
        d = sqrt(d)
        M[j, j] = d
        inv = 1.0 / d
        invd[j] = inv
        for i in range(j + 1, n):
            t = M[i, j]
            for k in range(j):
                t -= M[i, k] * M[j, k]
            M[i, j] = t * inv
    for i in range(n):
        t = b[i]
        for k in range(i):
            t -= M[i, k] * x[k]
        x[i] = t * invd[i]
    for i in range(n - 1, -1, -1):
        t = x[i]
        for k in range(i + 1, n):
            t -= M[k, i] * x[k]
        x[i] = t * invd[i]
    return True


_cholesky_solve = njit(**_OPTS)(_cholesky_solve_py)
_cholesky_solve_i = njit(inline="always", **_OPTS)(_cholesky_solve_py)


@njit(**_OPTS)
def _forward(tree, pos, v, tau, external, E, M, cm, ch, cI, V, A, F, zero, b, rhs, invd,
             out):
    """Free-joint forward dynamics into ``out`` (workspace arrays supplied by the caller).

    ``pos`` is the full generalized position (q_nb at 3:7, theta from 7).
    """
    nb = tree.mass.shape[0]
    nv = nb + 5
    _joint_rotations(tree, pos, 7, E)
    _crba(tree, E, M, cm, ch, cI)
    _rnea(tree, E, pos[3], pos[4], pos[5], pos[6], v, zero, 1.0, V, A, F, b)
    for x in range(6):
        rhs[x] = external[x] - b[x]
    for k in range(nb - 1):
        rhs[6 + k] = (tau[k] + external[6 + k] - b[6 + k] - tree.stiffness[k] * pos[7 + k]
                      - tree.damping[k] * v[6 + k])
    return _cholesky_solve(M, rhs, nv, out, invd)


@njit(inline="always", **_OPTS)
def _forward_i(tree, pos, v, tau, external, E, M, cm, ch, cI, V, A, F, zero, b, rhs, invd,
             out):
    """``_forward`` with every step inlined (for the RK4 loop, where call overhead matters).

    ``pos`` is the full generalized position (q_nb at 3:7, theta from 7).
    """
    nb = tree.mass.shape[0]
    nv = nb + 5
    _joint_rotations_i(tree, pos, 7, E)
    _crba_i(tree, E, M, cm, ch, cI)
    _rnea_i(tree, E, pos[3], pos[4], pos[5], pos[6], v, zero, 1.0, V, A, F, b)
    for x in range(6):
        rhs[x] = external[x] - b[x]
    for k in range(nb - 1):
        rhs[6 + k] = (tau[k] + external[6 + k] - b[6 + k] - tree.stiffness[k] * pos[7 + k]
                      - tree.damping[k] * v[6 + k])
    return _cholesky_solve_i(M, rhs, nv, out, invd)


@njit(inline="always", **_OPTS)
def _workspace(nb):
    """All scratch arrays of one dynamics evaluation, carved out of a single allocation."""
    nv = nb + 5
    sizes = (9 * nb, nv * nv, nb, 3 * nb, 9 * nb, 6 * nb, 6 * nb, 6 * nb, nv, nv, nv, nv,
             nv + 1, nv)
    tot = 0
    for z in sizes:
        tot += z
    buf = np.empty(tot)
    o = 0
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
    zero = buf[o:o + nv]
    zero[:] = 0.0
    o += nv
    b = buf[o:o + nv]
    o += nv
    rhs = buf[o:o + nv]
    o += nv
    invd = buf[o:o + nv]
    o += nv
    pos = buf[o:o + nv + 1]
    o += nv + 1
    vd = buf[o:o + nv]
    return E, M, cm, ch, cI, V, A, F, zero, b, rhs, invd, pos, vd


@njit(**_OPTS)
def forward_dynamics_k(tree, q_nb, theta, v, tau, external):
    """v_dot (n_v,) with all joints free: solves M v_dot = tau + external - C v - g - K theta
    - D theta_dot by CRBA + RNEA + Cholesky (Featherstone 2008, ch. 6). NaN if M is not
    positive definite."""
    nb = tree.mass.shape[0]
    nv = nb + 5
    E, M, cm, ch, cI, V, A, F, zero, b, rhs, invd, pos, _vd = _workspace(nb)
    out = np.empty(nv)
    for x in range(4):
        pos[3 + x] = q_nb[x]
    for x in range(nb - 1):
        pos[7 + x] = theta[x]
    ok = _forward_i(tree, pos, v, tau, external, E, M, cm, ch, cI, V, A, F, zero, b, rhs,
                    invd, out)
    if not ok:
        out[:] = np.nan
    return out


@njit(**_OPTS)
def prescribed_dynamics_k(tree, q_nb, theta, v, theta_dd, external):
    """Fuselage v_dot (6,) and joint torques (n_j,) for prescribed joint motion.

    With ``vd = [a; theta_dd]`` the fuselage rows ``M_bb a = external_b - (M_bj theta_dd +
    b_b)`` are solved (Cholesky of the composite inertia M_bb), and the joint rows give the
    actuator torques ``tau = M_jb a + M_jj theta_dd + b_j + K theta + D theta_dot -
    external_j`` (springs and dampers are overcome by the actuators), so that feeding tau
    to ``forward_dynamics_k`` returns the same accelerations. NaN if M_bb is not positive
    definite.
    """
    nb = tree.mass.shape[0]
    nj = nb - 1
    E, M, cm, ch, cI, V, A, F, _zero, b, rhs, invd, _pos, vd = _workspace(nb)
    _joint_rotations_i(tree, theta, 0, E)
    _crba_i(tree, E, M, cm, ch, cI)
    for x in range(6):
        vd[x] = 0.0
    for k in range(nj):
        vd[6 + k] = theta_dd[k]
    _rnea_i(tree, E, q_nb[0], q_nb[1], q_nb[2], q_nb[3], v, vd, 1.0, V, A, F, b)
    # b = M [0; theta_dd] + C v + g
    for x in range(6):
        rhs[x] = external[x] - b[x]
    a = np.empty(6)
    tau = np.empty(nj)
    # factor the leading 6 x 6 block in place; the joint rows M[6:, 0:6] stay intact
    ok = _cholesky_solve_i(M, rhs, 6, a, invd)
    if not ok:
        a[:] = np.nan
        tau[:] = np.nan
        return a, tau
    for k in range(nj):
        t = b[6 + k] - external[6 + k] + tree.stiffness[k] * theta[k] \
            + tree.damping[k] * v[6 + k]
        for x in range(6):
            t += M[6 + k, x] * a[x]
        tau[k] = t
    return a, tau


# ----------------------------------------------------------------------------------------
# fixed-step RK4 rollout (free joints)
# ----------------------------------------------------------------------------------------


def _pdot_py(p, v, nj, out):
    """Kinematics p_dot = Phi(p) v: r_dot = C_nb nu, q_dot = q (x) (0, w) / 2, theta_dot."""
    q0, q1, q2, q3 = p[3], p[4], p[5], p[6]
    inv = 1.0 / (q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    u, vv, w = v[0], v[1], v[2]
    out[0] = ((q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3) * u + 2.0 * (q1 * q2 - q0 * q3) * vv
              + 2.0 * (q1 * q3 + q0 * q2) * w) * inv
    out[1] = (2.0 * (q1 * q2 + q0 * q3) * u + (q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3) * vv
              + 2.0 * (q2 * q3 - q0 * q1) * w) * inv
    out[2] = (2.0 * (q1 * q3 - q0 * q2) * u + 2.0 * (q2 * q3 + q0 * q1) * vv
              + (q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3) * w) * inv
    wx, wy, wz = v[3], v[4], v[5]
    out[3] = 0.5 * (-q1 * wx - q2 * wy - q3 * wz)
    out[4] = 0.5 * (q0 * wx + q2 * wz - q3 * wy)
    out[5] = 0.5 * (q0 * wy + q3 * wx - q1 * wz)
    out[6] = 0.5 * (q0 * wz + q1 * wy - q2 * wx)
    for k in range(nj):
        out[7 + k] = v[6 + k]


_pdot = njit(**_OPTS)(_pdot_py)
_pdot_i = njit(inline="always", **_OPTS)(_pdot_py)


@njit(**_OPTS)
def rollout_k(tree, p0, v0, dt, n_steps, tau, external):
    """Fixed-step classical RK4 of the free-joint dynamics; returns (P, Vel, ok).

    ``tau`` is (n_steps, n_j) and ``external`` (n_steps, n_v), each held constant over a
    step. The quaternion is renormalised after every step. ``ok`` is False if the mass
    matrix lost positive definiteness (the remaining rows are NaN). All work arrays are
    allocated once, outside the step loop.
    """
    nb = tree.mass.shape[0]
    nv = nb + 5
    nj = nb - 1
    npos = nv + 1
    P = np.empty((n_steps + 1, npos))
    Vel = np.empty((n_steps + 1, nv))
    for x in range(npos):
        P[0, x] = p0[x]
    for x in range(nv):
        Vel[0, x] = v0[x]
    # workspace
    E = np.empty((nb, 3, 3))
    M = np.empty((nv, nv))
    cm = np.empty(nb)
    ch = np.empty((nb, 3))
    cI = np.empty((nb, 3, 3))
    Vb = np.empty((nb, 6))
    Ab = np.empty((nb, 6))
    Fb = np.empty((nb, 6))
    zero = np.zeros(nv)
    b = np.empty(nv)
    rhs = np.empty(nv)
    invd = np.empty(nv)
    kp = np.empty((4, npos))
    kv = np.empty((4, nv))
    kpt = np.empty(npos)
    kvt = np.empty(nv)
    ps = np.empty(npos)
    vs = np.empty(nv)
    tn = np.empty(nj)
    en = np.empty(nv)
    cs = np.array([0.0, 0.5 * dt, 0.5 * dt, dt])
    c6 = dt / 6.0
    for n in range(n_steps):
        for x in range(nj):
            tn[x] = tau[n, x]
        for x in range(nv):
            en[x] = external[n, x]
        ok = True
        for st in range(4):
            c = cs[st]
            if st == 0:
                for x in range(npos):
                    ps[x] = P[n, x]
                for x in range(nv):
                    vs[x] = Vel[n, x]
            else:
                for x in range(npos):
                    ps[x] = P[n, x] + c * kp[st - 1, x]
                for x in range(nv):
                    vs[x] = Vel[n, x] + c * kv[st - 1, x]
            _pdot_i(ps, vs, nj, kpt)
            ok &= _forward_i(tree, ps, vs, tn, en, E, M, cm, ch, cI, Vb, Ab, Fb, zero, b, rhs,
                             invd, kvt)
            for x in range(npos):
                kp[st, x] = kpt[x]
            for x in range(nv):
                kv[st, x] = kvt[x]
        if not ok:
            for m in range(n + 1, n_steps + 1):
                for x in range(npos):
                    P[m, x] = np.nan
                for x in range(nv):
                    Vel[m, x] = np.nan
            return P, Vel, False
        for x in range(npos):
            P[n + 1, x] = P[n, x] + c6 * (kp[0, x] + 2.0 * kp[1, x] + 2.0 * kp[2, x] + kp[3, x])
        for x in range(nv):
            Vel[n + 1, x] = Vel[n, x] + c6 * (kv[0, x] + 2.0 * kv[1, x] + 2.0 * kv[2, x]
                                              + kv[3, x])
        qn = 1.0 / sqrt(P[n + 1, 3] ** 2 + P[n + 1, 4] ** 2 + P[n + 1, 5] ** 2
                        + P[n + 1, 6] ** 2)
        for x in range(3, 7):
            P[n + 1, x] *= qn
    return P, Vel, True
