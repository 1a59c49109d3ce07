"""Kane's method in ``sympy.physics.mechanics`` for a Vehicle tree: a second derivation.

The equations of motion of the tree are derived symbolically with Kane's method
(T. R. Kane and D. A. Levinson, *Dynamics: Theory and Applications*, McGraw-Hill 1985,
ch. 6: ``Fr + Fr* = 0`` with the partial velocities of every body), using the SAME
generalized speeds as ``ornithopter.multibody``:

    v = [u, v, w (velocity of the fuselage frame origin, fuselage axes),
         p, q, r (fuselage angular velocity, fuselage axes),
         theta_dot (joint rates, tree order)]

so that sympy's mass matrix and forcing are directly comparable with ours:
``M(theta) v_dot = forcing(theta, down, v, tau, k, c)`` where ``forcing = -(C v + g) + tau
- k theta - c theta_dot``.

The fuselage has no coordinates here: its angular velocity and the velocity of its origin
are declared directly in terms of the speeds, and the attitude enters only through the
direction of gravity in fuselage axes, ``down = C_nb^T e_z`` (the third row of C_nb, DESIGN.md
convention, computed by ``common.dcm_from_quat``). All mass properties and geometry are
substituted as numbers BEFORE the equations are formed (otherwise the expressions explode);
joint stiffness, damping and torques stay symbolic (they enter linearly), so one derivation
serves every spring setting. The lambdified functions are cached per vehicle geometry.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import sympy as sm
import sympy.physics.mechanics as me

from ornithopter.vehicle import Vehicle

from .common import G0, dcm_from_quat

__all__ = ["KaneModel", "KanePrescribed", "kane_model", "vehicle_key"]


@dataclass(frozen=True)
class KanePrescribed:
    """Result of ``KaneModel.prescribed_dynamics``: fuselage accelerations and joint torques."""

    vdot_fuselage: np.ndarray
    torques: np.ndarray

    def __iter__(self):
        return iter((self.vdot_fuselage, self.torques))


@dataclass(frozen=True)
class KaneModel:
    """The lambdified Kane equations of one vehicle tree.

    Attributes
    ----------
    n_j : int
        Number of joints.
    stiffness, damping : ndarray, shape (n_j,)
        The vehicle's joint springs [N m/rad] and dampers [N m s/rad].
    build_seconds : float
        Wall time spent deriving and lambdifying [s].
    """

    n_j: int
    stiffness: np.ndarray
    damping: np.ndarray
    build_seconds: float
    _mass: Callable
    _forcing: Callable
    _jac: Callable
    _poses: Callable
    _kinetic: Callable
    _momenta: Callable
    masses: np.ndarray
    coms: np.ndarray

    @property
    def n_v(self) -> int:
        return 6 + self.n_j

    def _split(self, p):
        p = np.asarray(p, dtype=float)
        down = dcm_from_quat(p[3:7])[2, :]
        return p[7:], down

    def mass_matrix(self, p) -> np.ndarray:
        """Kane's mass matrix at generalized position ``p`` [kg, kg m, kg m^2]."""
        theta, _ = self._split(p)
        return np.asarray(self._mass(*theta), dtype=float).reshape(self.n_v, self.n_v)

    def forcing(self, p, v, tau=None, *, springs: bool = True) -> np.ndarray:
        """Kane's forcing vector: ``-(C v + g) + tau`` minus the joint spring/damper loads."""
        theta, down = self._split(p)
        v = np.asarray(v, dtype=float)
        tau = np.zeros(self.n_j) if tau is None else np.asarray(tau, dtype=float)
        k = self.stiffness if springs else np.zeros(self.n_j)
        c = self.damping if springs else np.zeros(self.n_j)
        out = self._forcing(*theta, *down, *v, *tau, *k, *c)
        return np.asarray(out, dtype=float).reshape(self.n_v)

    def bias(self, p, v) -> np.ndarray:
        """``C(p, v) v + g(p)`` [N, N m]: minus the forcing without springs or torques."""
        return -self.forcing(p, v, springs=False)

    def forward_dynamics(self, p, v, tau=None, *, external=None) -> np.ndarray:
        """Accelerations v_dot with every joint free (springs and dampers included)."""
        f = self.forcing(p, v, tau)
        if external is not None:
            f = f + np.asarray(external, dtype=float)
        return np.linalg.solve(self.mass_matrix(p), f)

    @property
    def n_b(self) -> int:
        return 1 + self.n_j

    def _jacobians(self, p) -> np.ndarray:
        theta, _ = self._split(p)
        return np.asarray(self._jac(*theta), dtype=float).reshape(self.n_b, 9, self.n_v)

    def body_jacobian(self, p, i: int) -> np.ndarray:
        """(6, n_v): CoM velocity and angular velocity of body ``i``, in its own axes.

        The rows are Kane's partial velocities (coefficients of the generalized speeds).
        """
        return self._jacobians(p)[i, :6]

    def point_jacobian(self, p, i: int, point) -> np.ndarray:
        """(3, n_v): velocity of a point fixed on body ``i`` (body ``i`` axes and frame)."""
        jac = self._jacobians(p)[i]
        pt = np.asarray(point, dtype=float)
        skew = np.array([[0.0, -pt[2], pt[1]], [pt[2], 0.0, -pt[0]], [-pt[1], pt[0], 0.0]])
        return jac[6:9] - skew @ jac[3:6]

    def body_poses(self, p) -> tuple[np.ndarray, np.ndarray]:
        """Rotation (n_b, 3, 3) and origin (n_b, 3) of every body frame in fuselage axes."""
        theta, _ = self._split(p)
        out = np.asarray(self._poses(*theta), dtype=float).reshape(self.n_b, 3, 4)
        return out[:, :, :3], out[:, :, 3]

    def kinetic_energy(self, p, v) -> float:
        """sympy's kinetic energy sum of 1/2 m v_G^2 + 1/2 w . I w over the bodies [J]."""
        theta, _ = self._split(p)
        return float(self._kinetic(*theta, *np.asarray(v, dtype=float)))

    def momentum(self, p, v) -> tuple[np.ndarray, np.ndarray]:
        """Linear momentum and angular momentum about the system CoM, both in NED.

        sympy gives P and H about the fuselage origin O in fuselage axes; about the system
        CoM C, H_C = H_O - r_C x P (r_C from O), then both are rotated by C_nb.
        """
        p = np.asarray(p, dtype=float)
        theta, _ = self._split(p)
        out = np.asarray(self._momenta(*theta, *np.asarray(v, dtype=float)), dtype=float)
        lin, ang_o = out.reshape(2, 3)
        rot, org = self.body_poses(p)
        r_c = self.masses @ (np.einsum("bij,bj->bi", rot, self.coms) + org) / self.masses.sum()
        c_nb = dcm_from_quat(p[3:7])
        return c_nb @ lin, c_nb @ (ang_o - np.cross(r_c, lin))

    def potential_energy(self, p) -> float:
        """-sum m g z_G (NED z of each CoM) + sum 1/2 k theta^2 [J]."""
        p = np.asarray(p, dtype=float)
        rot, org = self.body_poses(p)
        c_nb = dcm_from_quat(p[3:7])
        z = p[2] + (c_nb @ (np.einsum("bij,bj->bi", rot, self.coms) + org).T)[2]
        return float(-G0 * self.masses @ z + 0.5 * self.stiffness @ p[7:] ** 2)

    def prescribed_dynamics(self, p, v, theta_dd, *, external=None) -> KanePrescribed:
        """Fuselage accelerations and joint torques for prescribed joint accelerations.

        Rows of ``M v_dot = f + [0; tau]``: the six fuselage rows give v_dot_f, the joint
        rows then give tau = M_jf v_dot_f + M_jj theta_dd - f_j (springs included in f).
        """
        m = self.mass_matrix(p)
        f = self.forcing(p, v)
        if external is not None:
            f = f + np.asarray(external, dtype=float)
        thdd = np.asarray(theta_dd, dtype=float)
        vdf = np.linalg.solve(m[:6, :6], f[:6] - m[:6, 6:] @ thdd)
        tau = m[6:, :6] @ vdf + m[6:, 6:] @ thdd - f[6:]
        return KanePrescribed(vdf, tau)


def vehicle_key(veh: Vehicle) -> str:
    """A hash of the numbers that enter the derivation (masses, geometry, tree) [-]."""
    h = hashlib.sha256()
    for b in veh.bodies:
        h.update(repr((b.parent, b.mass)).encode())
        for arr in (b.com, b.inertia):
            h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
        if b.joint is not None:
            for arr in (b.joint.axis, b.joint.origin, b.joint.rotation):
                h.update(np.ascontiguousarray(arr, dtype=float).tobytes())
    return h.hexdigest()


_CACHE: dict[str, KaneModel] = {}


def kane_model(veh: Vehicle) -> KaneModel:
    """The Kane equations of ``veh`` (derived once per geometry, then cached in memory)."""
    key = vehicle_key(veh)
    model = _CACHE.get(key)
    if model is None:
        model = _derive(veh)
        _CACHE[key] = model
    stiffness = np.array([b.joint.stiffness for b in veh.bodies[1:]], dtype=float)
    damping = np.array([b.joint.damping for b in veh.bodies[1:]], dtype=float)
    return dataclasses.replace(model, stiffness=stiffness, damping=damping)


def _num(x: float) -> sm.Expr:
    """Exact integers stay exact (keeps axis-aligned trees sparse); others as Floats."""
    x = float(x)
    if x == round(x) and abs(x) < 1e6:
        return sm.Integer(int(x))
    return sm.Float(x, 17)


def _vec(frame: me.ReferenceFrame, xyz) -> me.Vector:
    x, y, z = (float(c) for c in xyz)
    return _num(x) * frame.x + _num(y) * frame.y + _num(z) * frame.z


def _derive(veh: Vehicle) -> KaneModel:
    import time

    t0 = time.perf_counter()
    n_j = veh.n_joints
    theta = list(me.dynamicsymbols(f"th0:{n_j}")) if n_j else []
    thetad = list(me.dynamicsymbols(f"thd0:{n_j}")) if n_j else []
    uf = list(me.dynamicsymbols("u0:6"))
    speeds = uf + thetad
    down = sm.symbols("dx dy dz")
    tau = sm.symbols(f"tau0:{n_j}") if n_j else ()
    kk = sm.symbols(f"k0:{n_j}") if n_j else ()
    cc = sm.symbols(f"c0:{n_j}") if n_j else ()

    n_frame = me.ReferenceFrame("N")
    fus = me.ReferenceFrame("B0")
    fus.set_ang_vel(n_frame, uf[3] * fus.x + uf[4] * fus.y + uf[5] * fus.z)
    origin_n = me.Point("ON")
    origin_n.set_vel(n_frame, 0)
    o0 = me.Point("O0")
    o0.set_vel(n_frame, uf[0] * fus.x + uf[1] * fus.y + uf[2] * fus.z)
    frames = [fus]
    origins = [o0]
    com_points = []
    down_vec = down[0] * fus.x + down[1] * fus.y + down[2] * fus.z

    bodies = []
    loads = []
    for i, b in enumerate(veh.bodies):
        if i > 0:
            jnt = b.joint
            k = i - 1
            parent = frames[b.parent]
            # Rot(axis, theta) about the parent-frame axis, then the constant rotation
            hinge = me.ReferenceFrame(f"H{i}")
            hinge.orient_axis(parent, _vec(parent, jnt.axis), theta[k])
            hinge.set_ang_vel(parent, thetad[k] * _vec(parent, jnt.axis))
            rot = np.asarray(jnt.rotation, dtype=float)
            if np.array_equal(rot, np.eye(3)):
                child = hinge
            else:
                # columns of ``rotation`` = the child's axes in the hinge frame
                child = me.ReferenceFrame(f"B{i}")
                child.orient_explicit(hinge, sm.Matrix(3, 3, [_num(x) for x in rot.ravel()]))
            o = origins[b.parent].locatenew(f"O{i}", _vec(parent, jnt.origin))
            o.v2pt_theory(origins[b.parent], n_frame, parent)
            frames.append(child)
            origins.append(o)
            torque = (tau[k] - kk[k] * theta[k] - cc[k] * thetad[k]) * _vec(parent, jnt.axis)
            loads.append((child, torque))
            loads.append((parent, -torque))
        frame, o = frames[i], origins[i]
        if b.mass > 0.0 or np.any(np.asarray(b.inertia) != 0.0):
            g = o.locatenew(f"G{i}", _vec(frame, b.com))
            g.v2pt_theory(o, n_frame, frame)
            com_points.append(g)
            inn = np.asarray(b.inertia, dtype=float)
            dyad = me.inertia(frame, *(_num(inn[a, c]) for a, c in
                                       ((0, 0), (1, 1), (2, 2), (0, 1), (1, 2), (2, 0))))
            bodies.append(me.RigidBody(f"R{i}", g, frame, _num(b.mass), (dyad, g)))
            loads.append((g, _num(b.mass * G0) * down_vec))
        else:
            com_points.append(o)

    kd = [sm.diff(th, me.dynamicsymbols._t) - thd for th, thd in zip(theta, thetad)]
    q_ind = theta
    if n_j == 0:
        # KanesMethod needs a coordinate; a dummy one with q' = 0 enters nothing
        dummy = me.dynamicsymbols("qdummy")
        q_ind, kd = [dummy], [sm.diff(dummy, me.dynamicsymbols._t)]
    kane = me.KanesMethod(n_frame, q_ind=q_ind, u_ind=speeds, kd_eqs=kd)
    kane.kanes_equations(bodies, loads)
    mass = kane.mass_matrix
    forcing = kane.forcing

    # kinematics: partial velocities (CoM, angular, frame origin) in each body's own axes
    rows = []
    pose_rows = []
    for i, frame in enumerate(frames):
        comps = []
        for vec in (com_points[i].vel(n_frame), frame.ang_vel_in(n_frame),
                    origins[i].vel(n_frame)):
            comps.extend(vec.to_matrix(frame))
        rows.append(sm.Matrix(comps).jacobian(speeds))
        rot = fus.dcm(frame)
        org = origins[i].pos_from(o0).to_matrix(fus)
        pose_rows.append(rot.row_join(org))
    jac = sm.Matrix.vstack(*rows)
    poses = sm.Matrix.vstack(*pose_rows)
    kinetic = me.kinetic_energy(n_frame, *bodies)
    momenta = me.linear_momentum(n_frame, *bodies).to_matrix(fus).col_join(
        me.angular_momentum(o0, n_frame, *bodies).to_matrix(fus))

    th_s = sm.symbols(f"x0:{n_j}") if n_j else ()
    v_s = sm.symbols(f"v0:{6 + n_j}")
    sub = dict(zip(theta, th_s)) | dict(zip(speeds, v_s))
    mass = me.msubs(mass, sub)
    forcing = me.msubs(forcing, sub)
    jac = me.msubs(jac, sub)
    poses = me.msubs(poses, sub)
    kinetic = me.msubs(kinetic, sub)
    momenta = me.msubs(momenta, sub)
    f_mass = sm.lambdify(list(th_s), mass, modules="numpy", cse=True)
    f_forcing = sm.lambdify([*th_s, *down, *v_s, *tau, *kk, *cc], forcing,
                            modules="numpy", cse=True)
    f_jac = sm.lambdify(list(th_s), jac, modules="numpy", cse=True)
    f_poses = sm.lambdify(list(th_s), poses, modules="numpy", cse=True)
    f_kin = sm.lambdify([*th_s, *v_s], kinetic, modules="numpy", cse=True)
    f_mom = sm.lambdify([*th_s, *v_s], momenta, modules="numpy", cse=True)
    masses = np.array([b.mass for b in veh.bodies], dtype=float)
    coms = np.array([np.asarray(b.com, dtype=float) for b in veh.bodies])
    return KaneModel(n_j, np.zeros(n_j), np.zeros(n_j), time.perf_counter() - t0,
                     f_mass, f_forcing, f_jac, f_poses, f_kin, f_mom, masses, coms)
