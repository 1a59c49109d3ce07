"""The multibody system of a vehicle: kinematics, mass properties and dynamics.

Generalized positions ``p = [r_ned (3), q_nb (4), theta (n_j)]`` and quasi-velocities
``v = [u, v, w, p, q, r (fuselage, body axes), theta_dot (n_j)]`` (SPEC.md section 3;
Grauer & Hubbard 2013, ch. 3). The equations of motion are the Boltzmann-Hamel equations
in matrix form,

    M(theta) v_dot + C(p, v) v + g(p) = tau + a(p, v),

with ``M = sum_b J_b^T diag(m_b I_3, I_b) J_b``. The fast paths are the compiled
composite-rigid-body and recursive Newton-Euler algorithms of :mod:`.kernels`
(Featherstone, "Rigid Body Dynamics Algorithms", 2008); two slower, independent derivations
of ``C v`` (from the Hamel coefficients, and by Newton-Euler projection of the body
Jacobians) are kept for verification.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from math import isfinite

import numpy as np

from ornithopter.errors import ModelError
from ornithopter.multibody import kernels as _k
from ornithopter.vehicle.model import Vehicle

__all__ = [
    "GRAVITY",
    "BodyPoses",
    "MassProperties",
    "Momentum",
    "MultibodySystem",
    "PrescribedResult",
]

#: Standard gravity [m/s^2] (along +z NED; DESIGN.md).
GRAVITY = 9.80665


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _skew(x: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


def _dcm(q: np.ndarray) -> np.ndarray:
    """C_nb of a unit quaternion (scalar first, Hamilton; DESIGN.md)."""
    q0, q1, q2, q3 = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (q2 * q2 + q3 * q3), 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)],
        [2 * (q1 * q2 + q0 * q3), 1 - 2 * (q1 * q1 + q3 * q3), 2 * (q2 * q3 - q0 * q1)],
        [2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1 * q1 + q2 * q2)],
    ])


@dataclass(frozen=True)
class BodyPoses:
    """Frames of every body relative to the fuselage frame.

    Attributes
    ----------
    rotation : ndarray (n_b, 3, 3)
        Columns are each body's axes in fuselage axes (body -> fuselage) [-].
    origin : ndarray (n_b, 3)
        Each body frame's origin in fuselage axes [m].
    """

    rotation: np.ndarray
    origin: np.ndarray


@dataclass(frozen=True)
class MassProperties:
    """Composite mass properties of the whole vehicle at one configuration.

    Attributes
    ----------
    mass : float
        Total mass [kg].
    com : ndarray (3,)
        Composite CoM in fuselage axes, from the fuselage origin [m].
    inertia : ndarray (3, 3)
        Composite inertia about the composite CoM, fuselage axes [kg m^2].
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Momentum:
    """Linear momentum [kg m/s] and angular momentum about the system CoM [kg m^2/s], NED.

    Attributes
    ----------
    linear : numpy.ndarray, shape (3,)
        Linear momentum, NED [kg m/s].
    angular : numpy.ndarray, shape (3,)
        Angular momentum about the system CoM, NED [kg m^2/s].
    """

    linear: np.ndarray
    angular: np.ndarray

    def __iter__(self) -> Iterator[np.ndarray]:
        return iter((self.linear, self.angular))


@dataclass(frozen=True)
class PrescribedResult:
    """Result of prescribed-joint dynamics.

    Attributes
    ----------
    vdot_fuselage : ndarray (6,)
        Fuselage quasi-accelerations [u_dot, v_dot, w_dot [m/s^2], p_dot, q_dot, r_dot
        [rad/s^2]] in body axes.
    joint_torques : ndarray (n_j,)
        Torques the actuators must supply [N m] (springs and dampers included).
    """

    vdot_fuselage: np.ndarray
    joint_torques: np.ndarray

    def __iter__(self) -> Iterator[np.ndarray]:
        return iter((self.vdot_fuselage, self.joint_torques))


def pack_tree(veh: Vehicle, *, gravity: float = GRAVITY) -> _k.Tree:
    """Pack a vehicle's body tree into the arrays the compiled kernels use.

    Parameters
    ----------
    veh : Vehicle
        The vehicle; bodies in tree order (parents first), bodies[0] the fuselage.
    gravity : float
        Gravitational acceleration [m/s^2] along +z NED.

    Returns
    -------
    Tree
        Read-only arrays (see :class:`ornithopter.multibody.kernels.Tree`).

    Raises
    ------
    ModelError
        If the tree is not in tree order, a joint is missing or its axis is zero, a mass is
        negative, or a massless body has no child.
    """
    if not isinstance(veh, Vehicle):
        raise ModelError(f"expected a Vehicle, got {type(veh).__name__}")
    bodies = veh.bodies
    nb = len(bodies)
    if nb < 1 or bodies[0].parent != -1:
        raise ModelError("bodies[0] must be the fuselage (parent -1)")
    parent = np.full(nb, -1, dtype=np.int64)
    r = np.zeros((nb, 3))
    a = np.zeros((nb, 3))
    s = np.zeros((nb, 3))
    E0 = np.zeros((nb, 3, 3))
    E1 = np.zeros((nb, 3, 3))
    E2 = np.zeros((nb, 3, 3))
    E0[0] = np.eye(3)
    mass = np.zeros(nb)
    com = np.zeros((nb, 3))
    Ic = np.zeros((nb, 3, 3))
    stiffness = np.zeros(nb - 1)
    damping = np.zeros(nb - 1)
    for i, b in enumerate(bodies):
        if b.mass < 0 or not np.isfinite(b.mass):
            raise ModelError(f"body {b.name!r}: mass must be >= 0, got {b.mass}")
        mass[i] = b.mass
        com[i] = b.com
        Ic[i] = 0.5 * (b.inertia + b.inertia.T)
        if i == 0:
            continue
        if not 0 <= b.parent < i:
            raise ModelError(f"body {b.name!r}: parent {b.parent} does not precede it")
        if b.joint is None:
            raise ModelError(f"body {b.name!r}: every body after the fuselage needs a joint")
        parent[i] = b.parent
        ax = np.asarray(b.joint.axis, dtype=float)
        nrm = np.linalg.norm(ax)
        if not nrm > 0:
            raise ModelError(f"body {b.name!r}: zero joint axis")
        ax = ax / nrm
        rot = np.asarray(b.joint.rotation, dtype=float)
        if not (np.abs(rot.T @ rot - np.eye(3)).max() < 1e-9 and np.linalg.det(rot) > 0):
            raise ModelError(f"body {b.name!r}: joint rotation is not a proper rotation matrix")
        A = _skew(ax)
        a[i] = ax
        s[i] = rot.T @ ax
        r[i] = b.joint.origin
        E0[i] = rot.T
        E1[i] = rot.T @ A
        E2[i] = rot.T @ A @ A
        stiffness[i - 1] = b.joint.stiffness
        damping[i - 1] = b.joint.damping
    for i, b in enumerate(bodies):
        if i > 0 and b.mass == 0 and not np.any(parent == i):
            raise ModelError(f"body {b.name!r}: a massless body must have a child")
    h = mass[:, None] * com
    Io = np.array([Ic[i] + mass[i] * (com[i] @ com[i] * np.eye(3) - np.outer(com[i], com[i]))
                   for i in range(nb)])
    return _k.Tree(
        parent=_ro(parent), r=_ro(r), a=_ro(a), s=_ro(s), E0=_ro(E0), E1=_ro(E1), E2=_ro(E2),
        mass=_ro(mass), com=_ro(com), h=_ro(h), Ic=_ro(Ic), Io=_ro(Io),
        stiffness=_ro(stiffness), damping=_ro(damping), gravity=float(gravity),
    )


class MultibodySystem:
    """The multibody model of a vehicle's body tree (immutable; kernels compiled on first use).

    Parameters
    ----------
    veh : Vehicle
        The vehicle (bodies in tree order; bodies[0] is the fuselage).
    gravity : float, optional
        Gravitational acceleration along +z NED [m/s^2]; default 9.80665.

    Notes
    -----
    ``p = [r_ned (3) [m], q_nb (4), theta (n_j) [rad]]``, ``v = [u, v, w [m/s], p, q, r
    [rad/s] (fuselage, body axes), theta_dot (n_j) [rad/s]]``; ``n_p = 7 + n_j``,
    ``n_v = 6 + n_j`` (SPEC.md section 3, DESIGN.md "Public API"). The quaternion need not
    be exactly unit: every method uses ``q / |q|``.

    Examples
    --------
    >>> import numpy as np, ornithopter as orn
    >>> sys = orn.MultibodySystem(orn.load_vehicle())
    >>> p = np.r_[0, 0, 0, 1, 0, 0, 0, np.zeros(sys.n_j)]
    >>> bool(np.allclose(sys.mass_matrix(p), sys.mass_matrix(p).T))
    True
    """

    def __init__(self, veh: Vehicle, *, gravity: float = GRAVITY) -> None:
        if not (isinstance(gravity, (int, float)) and np.isfinite(gravity)):
            raise ModelError(f"gravity must be a finite number, got {gravity!r}")
        self._vehicle = veh
        self._tree = pack_tree(veh, gravity=float(gravity))
        self._nb = len(veh.bodies)
        self._nj = self._nb - 1
        self._np = 7 + self._nj
        self._nv = 6 + self._nj
        # writable (never written) so that every call presents the kernels the same types
        self._zero_j = np.zeros(self._nj)
        self._zero_v = np.zeros(self._nv)
        self._entry: dict[object, object] = {}  # kernel -> compiled entry point (a cache)
        self._frozen = True

    def __setattr__(self, name: str, value: object) -> None:
        if getattr(self, "_frozen", False):
            raise AttributeError("MultibodySystem is immutable")
        object.__setattr__(self, name, value)

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_entry"] = {}  # compiled entry points are process-local
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)

    # ---------------------------------------------------------------- sizes and data
    @property
    def vehicle(self) -> Vehicle:
        """The vehicle this system was built from."""
        return self._vehicle

    @property
    def tree(self) -> _k.Tree:
        """Packed read-only arrays for the compiled kernels (:class:`.kernels.Tree`)."""
        return self._tree

    @property
    def n_b(self) -> int:
        """Number of bodies."""
        return self._nb

    @property
    def n_j(self) -> int:
        """Number of joints."""
        return self._nj

    @property
    def n_p(self) -> int:
        """Number of generalized positions, 7 + n_j."""
        return self._np

    @property
    def n_v(self) -> int:
        """Number of quasi-velocities, 6 + n_j."""
        return self._nv

    @property
    def gravity_accel(self) -> float:
        """Gravitational acceleration along +z NED [m/s^2]."""
        return self._tree.gravity

    def __repr__(self) -> str:
        names = ", ".join(b.name for b in self._vehicle.bodies)
        return f"MultibodySystem({self._vehicle.name!r}: {names})"

    # ---------------------------------------------------------------- validation
    def _call(self, kern, *args):
        """Call a compiled kernel, skipping numba's type dispatch after the first call.

        The arguments always have the same types here (C-contiguous writable float64
        arrays, the tree), so the compiled entry point of the first call is reused; if numba
        does not expose it, the dispatcher is used.
        """
        ep = self._entry.get(kern)
        if ep is not None:
            return ep(*args)
        out = kern(*args)
        try:
            from numba import typeof

            ep = kern.overloads[tuple(typeof(a) for a in args)].entry_point
        except Exception:
            ep = kern
        self._entry[kern] = ep
        return out

    def _vec(self, x: object, n: int, name: str) -> np.ndarray:
        if type(x) is np.ndarray and x.dtype == np.float64 and x.flags.c_contiguous \
                and x.flags.writeable:
            arr = x
        else:
            arr = np.array(x, dtype=float)
        if arr.shape != (n,):
            raise ModelError(f"{name} must have shape ({n},), got {arr.shape}")
        if not isfinite(arr @ arr):  # one pass; NaN and inf propagate into the sum
            raise ModelError(f"{name} must be finite (and of a magnitude below 1e150)")
        return arr

    def _p(self, p: object) -> np.ndarray:
        arr = self._vec(p, self._np, "p")
        q0, q1, q2, q3 = arr[3:7].tolist()
        if not q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3 > 1e-12:
            raise ModelError("p[3:7] (the quaternion q_nb) must be non-zero")
        return arr

    def _pv(self, p: object, v: object) -> tuple[np.ndarray, np.ndarray]:
        """Checked generalized positions (n_p,) and quasi-velocities (n_v,)."""
        return self._p(p), self._vec(v, self._nv, "v")

    def _body(self, i: object) -> int:
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)):
            raise ModelError(f"body index must be an int, got {type(i).__name__}")
        if not 0 <= int(i) < self._nb:
            raise ModelError(f"body index {i} out of range 0..{self._nb - 1}")
        return int(i)

    # ---------------------------------------------------------------- kinematics
    def kinematics(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """p_dot = Phi(p) v (n_p,): r_dot = C_nb nu, q_dot = q (x) (0, w) / 2, theta_dot.

        Parameters
        ----------
        p : ndarray (n_p,)
            Generalized positions.
        v : ndarray (n_v,)
            Quasi-velocities.

        Returns
        -------
        ndarray (n_p,)
            Time derivative of p [m/s, 1/s, rad/s] (Grauer & Hubbard 2013, ch. 3).
        """
        p, v = self._pv(p, v)
        out = np.empty(self._np)
        _k._pdot(p, v, self._nj, out)
        return out

    def body_poses(self, p: np.ndarray) -> BodyPoses:
        """Rotation and origin of every body frame in fuselage axes.

        Parameters
        ----------
        p : ndarray (n_p,)
            Generalized positions (only theta matters).

        Returns
        -------
        BodyPoses
            ``rotation`` (n_b, 3, 3) body -> fuselage, ``origin`` (n_b, 3) [m].
        """
        p = self._p(p)
        R, o = _k.body_poses_k(self._tree, p[7:])
        return BodyPoses(rotation=_ro(R), origin=_ro(o))

    def body_velocities(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Twist (n_b, 6) of each body frame origin [m/s; rad/s] in the body's own axes."""
        p, v = self._pv(p, v)
        return _k.body_velocities_k(self._tree, p[7:], v)

    def body_jacobian(self, p: np.ndarray, i: int) -> np.ndarray:
        """Jacobian (6, n_v) of body i: ``[v_com; w] = J v`` in body i's own axes.

        Parameters
        ----------
        p : ndarray (n_p,)
            Generalized positions.
        i : int
            Body index.

        Returns
        -------
        ndarray (6, n_v)
            Rows 0-2 map v to the velocity of body i's CoM [m/s], rows 3-5 to its angular
            velocity [rad/s], both in body i's axes (SPEC.md section 3).
        """
        p = self._p(p)
        i = self._body(i)
        J = _k.body_jacobians_k(self._tree, p[7:])[i]
        c = self._tree.com[i]
        out = J.copy()
        out[0:3] -= _skew(c) @ J[3:6]
        return out

    def point_jacobian(self, p: np.ndarray, i: int, point: np.ndarray) -> np.ndarray:
        """Jacobian (3, n_v) of the velocity of a point fixed on body i, in body i's axes.

        Parameters
        ----------
        p : ndarray (n_p,)
            Generalized positions.
        i : int
            Body index.
        point : ndarray (3,)
            The point in body i's frame [m].

        Returns
        -------
        ndarray (3, n_v)
            ``v_point = J v`` [m/s], ``v_point = v_o + w x point``.
        """
        p = self._p(p)
        i = self._body(i)
        pt = self._vec(point, 3, "point")
        J = _k.body_jacobians_k(self._tree, p[7:])[i]
        return J[0:3] - _skew(pt) @ J[3:6]

    def frame_jacobians(self, p: np.ndarray) -> np.ndarray:
        """Frame-origin Jacobians (n_b, 6, n_v) of all bodies, own axes (see body_jacobian)."""
        p = self._p(p)
        return _k.body_jacobians_k(self._tree, p[7:])

    # ---------------------------------------------------------------- mass properties
    def mass_properties(self, p: np.ndarray) -> MassProperties:
        """Composite mass, CoM and inertia about the CoM, in fuselage axes.

        Parameters
        ----------
        p : ndarray (n_p,)
            Generalized positions (only theta matters).

        Returns
        -------
        MassProperties
            By summing each body's mass, CoM and its inertia rotated into fuselage axes and
            shifted with the parallel-axis theorem (Greenwood, "Advanced Dynamics", 2003).
        """
        p = self._p(p)
        R, o = _k.body_poses_k(self._tree, p[7:])
        t = self._tree
        m = float(t.mass.sum())
        if not m > 0:
            raise ModelError("the vehicle has no mass")
        x = o + np.einsum("bij,bj->bi", R, t.com)
        c = (t.mass[:, None] * x).sum(axis=0) / m
        d = x - c
        inertia = np.einsum("bij,bjk,blk->il", R, t.Ic, R)
        inertia += np.einsum("b,bij->ij", t.mass,
                             np.einsum("bk,bk->b", d, d)[:, None, None] * np.eye(3)
                             - np.einsum("bi,bj->bij", d, d))
        return MassProperties(mass=m, com=_ro(c), inertia=_ro(0.5 * (inertia + inertia.T)))

    def mass_matrix(self, p: np.ndarray) -> np.ndarray:
        """Mass matrix M(p) (n_v, n_v) [kg, kg m, kg m^2] by the compiled CRBA.

        ``M = sum_b J_b^T diag(m_b I_3, I_b) J_b`` (SPEC.md section 3), computed by the
        composite-rigid-body algorithm (Featherstone 2008, ch. 6). It depends on theta
        only.
        """
        p = self._p(p)
        return self._call(_k.mass_matrix_k, self._tree, p[7:])

    def kinetic_energy(self, p: np.ndarray, v: np.ndarray) -> float:
        """Kinetic energy T = v^T M v / 2 [J]."""
        p, v = self._pv(p, v)
        return float(0.5 * v @ self._call(_k.mass_matrix_k, self._tree, p[7:]) @ v)

    def potential_energy(self, p: np.ndarray) -> float:
        """Potential energy [J]: gravity ``-g sum_b m_b z_b`` (NED z down) plus joint springs
        ``sum_k K_k theta_k^2 / 2`` (rest angle 0)."""
        p = self._p(p)
        R, o = _k.body_poses_k(self._tree, p[7:])
        t = self._tree
        x = o + np.einsum("bij,bj->bi", R, t.com)
        z = p[2] + (_dcm(p[3:7]) @ x.T)[2]
        th = p[7:]
        return float(-t.gravity * (t.mass @ z) + 0.5 * (t.stiffness @ (th * th)))

    def momentum(self, p: np.ndarray, v: np.ndarray) -> Momentum:
        """Linear momentum and angular momentum about the system CoM, both in NED.

        Sums over bodies: ``L = sum m_b v_b``, ``H = sum (x_b - x_c) x m_b v_b + R_b I_b w_b``
        (Greenwood 2003), with body velocities from the body Jacobians.
        """
        p, v = self._pv(p, v)
        t = self._tree
        R, o = _k.body_poses_k(t, p[7:])
        V = _k.body_velocities_k(t, p[7:], v)
        Cn = _dcm(p[3:7])
        Rn = np.einsum("ij,bjk->bik", Cn, R)  # body -> NED
        vc = V[:, 0:3] + np.cross(V[:, 3:6], t.com)  # CoM velocity, body axes
        vn = np.einsum("bij,bj->bi", Rn, vc)
        xn = np.einsum("ij,bj->bi", Cn, o + np.einsum("bij,bj->bi", R, t.com))
        m = t.mass
        lin = (m[:, None] * vn).sum(axis=0)
        xc = (m[:, None] * xn).sum(axis=0) / m.sum()
        ang = np.cross(xn - xc, m[:, None] * vn).sum(axis=0)
        ang += np.einsum("bij,bjk,bk->i", Rn, t.Ic, V[:, 3:6])
        return Momentum(linear=lin, angular=ang)

    # ---------------------------------------------------------------- dynamics (compiled)
    def gravity(self, p: np.ndarray) -> np.ndarray:
        """Generalized gravity g(p) (n_v,) [N, N m], the term on the left of the equations.

        ``g = -sum_b J_b^T [m_b C_bn (0, 0, g_0); 0]``, the derivative of the gravity
        potential along each quasi-velocity direction (computed by the RNEA with the
        base accelerated upward, Featherstone 2008, ch. 5). Joint springs are not
        included here (they are in ``potential_energy`` and ``forward_dynamics``).
        """
        p = self._p(p)
        return self._call(_k.gravity_k, self._tree, p[3:7], p[7:])

    def coriolis(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(p, v) v (n_v,) [N, N m]: Coriolis, centrifugal and gyroscopic forces (compiled
        RNEA with zero acceleration and no gravity; Featherstone 2008, ch. 5 and 9)."""
        p, v = self._pv(p, v)
        return self._call(_k.coriolis_k, self._tree, p[7:], v)

    def bias(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(p, v) v + g(p) (n_v,) [N, N m] in one compiled RNEA pass."""
        p, v = self._pv(p, v)
        return self._call(_k.bias_k, self._tree, p[3:7], p[7:], v)

    def generalized_force(self, p: np.ndarray, wrenches: np.ndarray) -> np.ndarray:
        """Generalized force (n_v,) ``sum_b J_b^T [F_b; M_b]`` of loads on the bodies.

        Parameters
        ----------
        p : ndarray (n_p,)
            Generalized positions.
        wrenches : ndarray (n_b, 6)
            Per body ``[F; M]`` [N; N m] in that body's own axes, M about the body frame's
            origin; J_b is the Jacobian of the body frame origin.

        Returns
        -------
        ndarray (n_v,)
            For the ``external`` argument of ``forward_dynamics`` (SPEC.md section 3).
        """
        p = self._p(p)
        w = np.asarray(wrenches, dtype=float)
        if w.shape != (self._nb, 6):
            raise ModelError(f"wrenches must have shape ({self._nb}, 6), got {w.shape}")
        if not np.isfinite(w).all():
            raise ModelError("wrenches must be finite")
        return _k.generalized_force_k(self._tree, p[7:], w)

    def forward_dynamics(
        self,
        p: np.ndarray,
        v: np.ndarray,
        tau: np.ndarray | None = None,
        *,
        external: np.ndarray | None = None,
    ) -> np.ndarray:
        """Quasi-accelerations v_dot (n_v,) with all joints free.

        Solves ``M v_dot = tau + external - C v - g - K theta - D theta_dot`` (SPEC.md
        section 3) by the compiled CRBA, RNEA and a Cholesky factorisation (Featherstone
        2008, ch. 6).

        Parameters
        ----------
        p : ndarray (n_p,)
            Generalized positions.
        v : ndarray (n_v,)
            Quasi-velocities.
        tau : ndarray (n_j,), optional
            Joint torques [N m]; default zero.
        external : ndarray (n_v,), optional
            External generalized forces (e.g. aerodynamics, ``generalized_force``).

        Returns
        -------
        ndarray (n_v,)
            ``[u_dot, v_dot, w_dot [m/s^2], p_dot, q_dot, r_dot, theta_ddot [rad/s^2]]``.
            Joint limits of the vehicle file are not enforced here.

        Raises
        ------
        ModelError
            Bad shapes or non-finite inputs, or a mass matrix that is not positive
            definite.
        """
        p, v = self._pv(p, v)
        tau = self._zero_j if tau is None else self._vec(tau, self._nj, "tau")
        ext = self._zero_v if external is None else self._vec(external, self._nv, "external")
        out = self._call(_k.forward_dynamics_k, self._tree, p[3:7], p[7:], v, tau, ext)
        if not isfinite(out[0]):
            lam = np.linalg.eigvalsh(self.mass_matrix(p))[0]
            raise ModelError("mass matrix is not positive definite at this configuration "
                             f"(smallest eigenvalue {lam:.3e})")
        return out

    def prescribed_dynamics(
        self,
        p: np.ndarray,
        v: np.ndarray,
        theta_dd: np.ndarray,
        *,
        external: np.ndarray | None = None,
    ) -> PrescribedResult:
        """Fuselage accelerations and actuator torques for prescribed joint motion.

        The joint angles, rates (in ``p``, ``v``) and accelerations ``theta_dd`` are given;
        the six fuselage rows of ``M v_dot + C v + g = tau + external`` are solved for the
        fuselage quasi-accelerations and the joint rows give the torques the actuators must
        supply (including overcoming the file's springs and dampers, so that
        ``forward_dynamics(p, v, tau)`` reproduces ``[vdot_fuselage, theta_dd]``).

        Parameters
        ----------
        p : ndarray (n_p,)
            Generalized positions.
        v : ndarray (n_v,)
            Quasi-velocities.
        theta_dd : ndarray (n_j,)
            Joint accelerations [rad/s^2].
        external : ndarray (n_v,), optional
            External generalized forces.

        Returns
        -------
        PrescribedResult
            ``(vdot_fuselage (6,), joint_torques (n_j,))``, unpackable.
        """
        p, v = self._pv(p, v)
        thdd = self._vec(theta_dd, self._nj, "theta_dd")
        ext = self._zero_v if external is None else self._vec(external, self._nv, "external")
        a, tau = self._call(_k.prescribed_dynamics_k, self._tree, p[3:7], p[7:], v, thdd, ext)
        if not isfinite(a[0]):
            raise ModelError("the fuselage composite inertia is not positive definite")
        return PrescribedResult(vdot_fuselage=a, joint_torques=tau)

    # ---------------------------------------------------------------- Boltzmann-Hamel form
    def velocity_basis(self, p: np.ndarray) -> np.ndarray:
        """Phi(p) (n_p, n_v): ``p_dot = Phi(p) v`` (columns are the quasi-velocity fields).

        ``Phi = blockdiag(C_nb(q), Q(q) / 2, I)`` with ``Q(q) w = q (x) (0, w)``; C_nb uses
        the quadratic (unnormalised) formula of DESIGN.md, exact on unit quaternions.
        """
        p = self._p(p)
        return self._phi(p)

    def _phi(self, p: np.ndarray) -> np.ndarray:
        q0, q1, q2, q3 = p[3:7]
        Phi = np.zeros((self._np, self._nv))
        Phi[0:3, 0:3] = [
            [q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3),
             2 * (q1 * q3 + q0 * q2)],
            [2 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3,
             2 * (q2 * q3 - q0 * q1)],
            [2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1),
             q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3],
        ]
        Phi[3:7, 3:6] = 0.5 * np.array([[-q1, -q2, -q3], [q0, -q3, q2], [q3, q0, -q1],
                                        [-q2, q1, q0]])
        Phi[7:, 6:] = np.eye(self._nj)
        return Phi

    def quasi_velocity_map(self, p: np.ndarray) -> np.ndarray:
        """Psi(p) (n_v, n_p): ``v = Psi(p) p_dot``, the left inverse of ``velocity_basis``.

        ``nu = C_nb^T r_dot``, ``w = 2 Q(q)^T q_dot`` with ``Q(q) w = q (x) (0, w)``
        (``Q^T Q = I`` for unit q), ``theta_dot = theta_dot``; evaluated at ``q / |q|``
        (Grauer & Hubbard 2013, ch. 3).
        """
        p = np.array(self._p(p))
        p[3:7] /= np.linalg.norm(p[3:7])
        Phi = self._phi(p)
        Psi = np.zeros((self._nv, self._np))
        Psi[0:3, 0:3] = Phi[0:3, 0:3].T
        Psi[3:6, 3:7] = 4.0 * Phi[3:7, 3:6].T
        Psi[6:, 7:] = np.eye(self._nj)
        return Psi

    def hamel_coefficients(self, p: np.ndarray) -> np.ndarray:
        """Hamel coefficients Gamma (n_v, n_v, n_v) of the quasi-velocities at p.

        Index convention: ``Gamma[r, j, k]`` is the r-th component of the Lie bracket of the
        j-th and k-th quasi-velocity fields, ``[X_j, X_k] = sum_r Gamma[r, j, k] X_r`` with
        ``X_k`` the k-th column of ``Phi(p)`` and ``[X, Y] = (dY/dp) X - (dX/dp) Y``.
        ``Gamma`` is antisymmetric in (j, k). These are Hamel's transitivity coefficients
        of the Boltzmann-Hamel equations (Greenwood, "Advanced Dynamics", 2003); texts
        differ in their sign and index order, ours is fixed by the bracket above. For
        body-axis fuselage velocities they are the structure constants of se(3) and zero
        for the joint rates, independent of p.

        Computed from the definition: the derivatives of Phi, a polynomial of degree 2 in
        q, are exact central differences with unit step, and the bracket is expressed in
        the basis by least squares (it is tangent to the configuration manifold; a
        residual above 1e-9 raises ModelError).

        The equations of motion read (Hamel's form, Greenwood 2003, in this
        convention) ``d/dt(dT/dv_r) - sum_jk Gamma[k, j, r] v_j dT/dv_k - X_r(T) = Q_r``.
        """
        p = self._p(p)
        return self._hamel(p)

    def _hamel(self, p: np.ndarray) -> np.ndarray:
        p = p.copy()
        p[3:7] /= np.linalg.norm(p[3:7])  # evaluated on the unit sphere
        Phi = self._phi(p)
        n_p, n_v = self._np, self._nv
        dPhi = np.zeros((n_p, n_v, n_p))  # dPhi[:, k, i] = d(column k)/dp_i
        for i in range(3, 7):
            e = np.zeros(n_p)
            e[i] = 1.0
            dPhi[:, :, i] = 0.5 * (self._phi(p + e) - self._phi(p - e))
        # bracket[:, j, k] = dPhi_k . Phi_j - dPhi_j . Phi_k
        D = np.einsum("akn,nj->ajk", dPhi, Phi)  # (dX_k/dp) X_j
        br = D - D.transpose(0, 2, 1)
        sol, *_ = np.linalg.lstsq(Phi, br.reshape(n_p, -1), rcond=None)
        res = np.abs(Phi @ sol - br.reshape(n_p, -1)).max()
        if res > 1e-9 * max(1.0, float(np.abs(br).max())):
            raise ModelError(f"Lie bracket not in the span of the velocity fields "
                             f"(residual {res:.2e}); is the quaternion unit?")
        return sol.reshape(n_v, n_v, n_v)

    def _spatial_inertias(self) -> np.ndarray:
        t = self._tree
        G = np.zeros((self._nb, 6, 6))
        for b in range(self._nb):
            hx = _skew(t.h[b])
            G[b, 0:3, 0:3] = t.mass[b] * np.eye(3)
            G[b, 0:3, 3:6] = -hx
            G[b, 3:6, 0:3] = hx
            G[b, 3:6, 3:6] = t.Io[b]
        return G

    def mass_matrix_derivatives(self, p: np.ndarray) -> np.ndarray:
        """dM/dtheta (n_j, n_v, n_v), from the analytic Jacobian derivatives.

        ``dM/dtheta_k = sum_b dJ_b^T G_b J_b + J_b^T G_b dJ_b`` with ``G_b`` the spatial
        inertia about body b's frame origin and ``dJ_b = dJ_b/dtheta_k``
        (``kernels.jacobian_derivatives_k``). M does not depend on r or q.
        """
        p = self._p(p)
        return self._dM(p[7:])

    def _dM(self, theta: np.ndarray) -> np.ndarray:
        J = _k.body_jacobians_k(self._tree, theta)
        dJ = _k.jacobian_derivatives_k(self._tree, theta)
        G = self._spatial_inertias()
        A = np.einsum("bkxi,bxy,byj->kij", dJ, G, J)
        return A + A.transpose(0, 2, 1)

    def coriolis_hamel(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(p, v) v (n_v,) from the Boltzmann-Hamel equations (reference, numpy).

        ``(C v)_r = (M_dot v)_r - v^T (dM/dtheta_r) v / 2 - sum_jk Gamma[k, j, r] v_j P_k``
        with ``P = M v``, ``M_dot = sum_k dM/dtheta_k theta_dot_k`` and the last-but-one
        term only in the joint rows (Greenwood 2003; SPEC.md section 3).
        """
        p, v = self._pv(p, v)
        M = self._call(_k.mass_matrix_k, self._tree, p[7:])
        dM = self._dM(p[7:])
        G = self._hamel(p)
        P = M @ v
        out = np.einsum("kij,k,j->i", dM, v[6:], v)
        out[6:] -= 0.5 * np.einsum("i,kij,j->k", v, dM, v)
        out -= np.einsum("kjr,j,k->r", G, v, P)
        return out

    def coriolis_newton_euler(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(p, v) v (n_v,) by Newton-Euler projection (reference, numpy).

        ``sum_b J_b^T [m_b (J_dot_v,b v + w_b x v_b); I_b J_dot_w,b v + w_b x I_b w_b]`` with
        each body's CoM Jacobian J_b in its own axes and ``J_dot = sum_k dJ/dtheta_k
        theta_dot_k`` (Kane & Levinson, "Dynamics: Theory and Applications", 1985;
        SPEC.md section 3).
        """
        p, v = self._pv(p, v)
        t = self._tree
        Jo = _k.body_jacobians_k(t, p[7:])
        dJo = _k.jacobian_derivatives_k(t, p[7:])
        out = np.zeros(self._nv)
        for b in range(self._nb):
            cx = _skew(t.com[b])
            J = Jo[b].copy()
            J[0:3] -= cx @ Jo[b, 3:6]
            Jd = np.einsum("kxi,k->xi", dJo[b], v[6:])
            Jd[0:3] -= cx @ Jd[3:6]
            vb = J[0:3] @ v
            wb = J[3:6] @ v
            f = t.mass[b] * (Jd[0:3] @ v + np.cross(wb, vb))
            n = t.Ic[b] @ (Jd[3:6] @ v) + np.cross(wb, t.Ic[b] @ wb)
            out += J[0:3].T @ f + J[3:6].T @ n
        return out

    def coriolis_matrix(self, p: np.ndarray, v: np.ndarray) -> np.ndarray:
        """C(p, v) (n_v, n_v) built Christoffel-style, with ``C v = coriolis(p, v)`` and
        ``M_dot - 2 C`` skew-symmetric.

        ``C = C1 + C2``: ``C1_rk = sum_j (d_j M_rk + d_k M_rj - d_r M_jk) v_j / 2`` (Christoffel
        symbols of the first kind along the quasi-velocity fields, nonzero only for joint
        directions) and the skew gyroscopic part ``C2_rj = -sum_k Gamma[k, j, r] P_k`` with
        ``P = M v`` (Hamel term; cf. Featherstone 2008, ch. 9, and Greenwood 2003).
        """
        p, v = self._pv(p, v)
        nv = self._nv
        dM = np.zeros((nv, nv, nv))  # dM[j] = derivative along X_j
        dM[6:] = self._dM(p[7:])
        C1 = 0.5 * (np.einsum("jrk,j->rk", dM, v) + np.einsum("krj,j->rk", dM, v)
                    - np.einsum("rjk,j->rk", dM, v))
        P = self._call(_k.mass_matrix_k, self._tree, p[7:]) @ v
        C2 = -np.einsum("kjr,k->rj", self._hamel(p), P)
        return C1 + C2
