"""The vehicle tree as a MuJoCo model, and state conversions between MuJoCo and us.

MuJoCo (E. Todorov, T. Erez, Y. Tassa, "MuJoCo: a physics engine for model-based control",
IROS 2012; XML reference at mujoco.readthedocs.io) is the peer library of SPEC §3 and
issue 2: an independent recursive multibody implementation.

Model choices (all in ``mjcf_from_vehicle``):

* The MuJoCo world frame IS the NED frame, and gravity is set along +z (down) with
  magnitude 9.80665 m/s^2, so no ENU mapping is needed.
* The fuselage has a free joint at its frame origin (the reference point). MuJoCo's
  free-joint qpos is [position (world), quaternion (w, x, y, z), body to world], i.e.
  [r_ned, q_nb] exactly; its qvel is [linear velocity of the body frame origin in WORLD
  axes, angular velocity in BODY axes]. ``to_mujoco`` / ``from_mujoco`` convert.
* Each hinge: the child body sits at the joint origin with ``quat`` = the file's
  ``rotation``; MuJoCo's hinge axis is given in the child's frame, ``rotation^T axis``, so
  the child's orientation is ``rotation Rot(rotation^T axis, theta) = Rot(axis, theta)
  rotation`` as in DESIGN.md.
* MuJoCo refuses massless moving bodies, so a chain of massless links is merged into the
  first massive descendant as several joints in one body (MuJoCo applies a body's joints
  in order, each in the frame left by the previous one); the anchors and axes are
  transformed so that the kinematics are exactly those of the chain (derivation in
  ``_merge_chain``).
* Explicit inertials with ``fullinertia`` (the tensor's own off-diagonal elements),
  joint springs (``stiffness``, reference 0) and ``damping``, no armature, no friction,
  no limits, contacts and constraints disabled, RK4, one thread (``mujoco.rollout`` is
  given a single MjData).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ornithopter.vehicle import Vehicle

from .common import G0, dcm_from_quat, quat_from_matrix

__all__ = ["MujocoOracle", "mjcf_from_vehicle", "mujoco_oracle"]


def _fmt(a) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(a))


def _se3(rot, pos):
    t = np.eye(4)
    t[:3, :3] = rot
    t[:3, 3] = pos
    return t


def _merge_chain(veh: Vehicle, chain: list[int]):
    """Body placement and joints of a MuJoCo body standing for a chain of our bodies.

    ``chain`` = [i_1, ..., i_n]: bodies i_1..i_{n-1} massless, each the only child of the
    previous; i_n the massive body. Our chain is G_1 H_1 ... G_n H_n with constant
    G_k = (rotation_k, origin_k) and hinge rotations H_k = Rot(b_k, theta_k) about frame
    k's origin, b_k = rotation_k^T axis_k. With S_k = G_1...G_k and K = S_n,
    G_1 H_1 ... G_n H_n = K * prod_k (E_k^-1 H_k E_k), E_k = S_k^-1 K = G_{k+1}...G_n, and
    E_k^-1 H_k E_k is a rotation about the point E_k^-1(0) with axis R(E_k)^T b_k, both
    expressed in the final body frame -- exactly MuJoCo's sequential body joints.
    Returns (pos, rot) of the MuJoCo body in the parent frame and [(anchor, axis, k)].
    """
    gs = []
    for i in chain:
        j = veh.bodies[i].joint
        gs.append(_se3(np.asarray(j.rotation, float), np.asarray(j.origin, float)))
    big_k = np.eye(4)
    for g in gs:
        big_k = big_k @ g
    joints = []
    for idx, i in enumerate(chain):
        j = veh.bodies[i].joint
        b = np.asarray(j.rotation, float).T @ np.asarray(j.axis, float)
        e = np.eye(4)
        for g in gs[idx + 1:]:
            e = e @ g
        e_inv = np.linalg.inv(e)
        anchor = e_inv[:3, 3]
        axis = e[:3, :3].T @ b
        joints.append((anchor, axis / np.linalg.norm(axis), i - 1))
    return big_k[:3, 3], big_k[:3, :3], joints


def mjcf_from_vehicle(veh: Vehicle, *, timestep: float = 1e-3, integrator: str = "RK4",
                      gravity: bool = True) -> tuple[str, list[int]]:
    """An MJCF string for ``veh`` and the MuJoCo dof order of our joints.

    Returns
    -------
    xml : str
        The model.
    joint_order : list of int
        ``joint_order[m]`` is our joint index of MuJoCo hinge ``m`` (MuJoCo numbers the
        joints depth first, which may differ from our tree order).
    """
    bodies = veh.bodies
    if bodies[0].mass <= 0.0:
        raise ValueError("the fuselage must have mass")
    children: dict[int, list[int]] = {i: [] for i in range(len(bodies))}
    for i, b in enumerate(bodies[1:], start=1):
        children[b.parent].append(i)

    def massless(i):
        b = bodies[i]
        return b.mass == 0.0 and not np.any(np.asarray(b.inertia) != 0.0)

    joint_order: list[int] = []

    def inertial(b) -> str:
        inn = np.asarray(b.inertia, float)
        full = [inn[0, 0], inn[1, 1], inn[2, 2], inn[0, 1], inn[0, 2], inn[1, 2]]
        return (f'<inertial pos="{_fmt(b.com)}" mass="{float(b.mass)!r}" '
                f'fullinertia="{_fmt(full)}"/>')

    def emit(i_first: int, depth: int) -> str:
        chain = [i_first]
        while massless(chain[-1]):
            kids = children[chain[-1]]
            if len(kids) != 1:
                raise ValueError(f"massless body {bodies[chain[-1]].name!r} needs exactly one "
                                 "child for the MuJoCo oracle")
            chain.append(kids[0])
        pos, rot, joints = _merge_chain(veh, chain)
        last = chain[-1]
        b = bodies[last]
        pad = "  " * depth
        lines = [f'{pad}<body name="{b.name}" pos="{_fmt(pos)}" '
                 f'quat="{_fmt(quat_from_matrix(rot))}">']
        for anchor, axis, k in joints:
            jb = bodies[k + 1].joint
            joint_order.append(k)
            lines.append(f'{pad}  <joint name="j{k}" type="hinge" pos="{_fmt(anchor)}" '
                         f'axis="{_fmt(axis)}" stiffness="{jb.stiffness!r}" '
                         f'damping="{jb.damping!r}" springref="0" armature="0" '
                         f'frictionloss="0" limited="false"/>')
        lines.append(f"{pad}  {inertial(b)}")
        for c in children[last]:
            lines.append(emit(c, depth + 1))
        lines.append(f"{pad}</body>")
        return "\n".join(lines)

    inner = "\n".join(emit(c, 3) for c in children[0])
    gz = G0 if gravity else 0.0
    xml = f"""<mujoco model="{veh.name or 'vehicle'}">
  <compiler angle="radian" autolimits="false"/>
  <option timestep="{timestep!r}" integrator="{integrator}" gravity="0 0 {gz!r}"
          density="0" viscosity="0">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
    <body name="{bodies[0].name}">
      <freejoint name="root"/>
      {inertial(bodies[0])}
{inner}
    </body>
  </worldbody>
</mujoco>
"""
    return xml, joint_order


@dataclass(frozen=True)
class MujocoOracle:
    """A compiled MuJoCo model of a vehicle plus the conversions to our coordinates.

    Attributes
    ----------
    model : mujoco.MjModel
    xml : str
    joint_order : ndarray of int
        Our joint index of each MuJoCo hinge dof.
    """

    model: object
    xml: str
    joint_order: np.ndarray

    @property
    def n_j(self) -> int:
        return len(self.joint_order)

    def new_data(self):
        import mujoco

        return mujoco.MjData(self.model)

    def to_mujoco(self, p, v) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) of our state (p, v): world-axis linear velocity, hinge reordering."""
        p = np.asarray(p, float)
        v = np.asarray(v, float)
        c_nb = dcm_from_quat(p[3:7])
        qpos = np.concatenate([p[:3], p[3:7] / np.linalg.norm(p[3:7]), p[7:][self.joint_order]])
        qvel = np.concatenate([c_nb @ v[:3], v[3:6], v[6:][self.joint_order]])
        return qpos, qvel

    def from_mujoco(self, qpos, qvel) -> tuple[np.ndarray, np.ndarray]:
        """Our (p, v) of MuJoCo's (qpos, qvel)."""
        qpos = np.asarray(qpos, float)
        qvel = np.asarray(qvel, float)
        c_nb = dcm_from_quat(qpos[3:7])
        theta = np.empty(self.n_j)
        theta[self.joint_order] = qpos[7:]
        thd = np.empty(self.n_j)
        thd[self.joint_order] = qvel[6:]
        return (np.concatenate([qpos[:3], qpos[3:7], theta]),
                np.concatenate([c_nb.T @ qvel[:3], qvel[3:6], thd]))

    def acc_from_mujoco(self, qpos, qvel, qacc) -> np.ndarray:
        """Our v_dot from MuJoCo's qacc.

        MuJoCo's free-joint linear acceleration is d/dt of the world-axis velocity,
        a_w = C_nb (nu_dot + omega x nu), so nu_dot = C_nb^T a_w - omega x nu; the angular
        part is the body-axis omega_dot in both.
        """
        c_nb = dcm_from_quat(np.asarray(qpos, float)[3:7])
        _, v = self.from_mujoco(qpos, qvel)
        out = np.empty(6 + self.n_j)
        out[:3] = c_nb.T @ np.asarray(qacc)[:3] - np.cross(v[3:6], v[:3])
        out[3:6] = np.asarray(qacc)[3:6]
        out[6:][self.joint_order] = np.asarray(qacc)[6:]
        return out

    def velocity_map(self, p) -> np.ndarray:
        """T (n_v, n_v) with qvel = T v (in our joint order on the MuJoCo side reordered)."""
        n_v = 6 + self.n_j
        t = np.zeros((n_v, n_v))
        t[:3, :3] = dcm_from_quat(np.asarray(p, float)[3:7])
        t[3:6, 3:6] = np.eye(3)
        for m, k in enumerate(self.joint_order):
            t[6 + m, 6 + k] = 1.0
        return t

    def forward(self, p, v, tau=None, data=None) -> np.ndarray:
        """Our v_dot at (p, v) computed by ``mj_forward`` (joint torques ``tau`` optional)."""
        import mujoco

        d = self.new_data() if data is None else data
        d.qpos[:], d.qvel[:] = self.to_mujoco(p, v)
        d.qfrc_applied[:] = 0.0
        if tau is not None:
            d.qfrc_applied[6:] = np.asarray(tau, float)[self.joint_order]
        mujoco.mj_forward(self.model, d)
        return self.acc_from_mujoco(d.qpos, d.qvel, d.qacc)

    def mass_matrix(self, p, data=None) -> np.ndarray:
        """Our M(p) from MuJoCo's: kinetic energy is invariant, so M = T^T M_mj T."""
        import mujoco

        d = self.new_data() if data is None else data
        qpos, _ = self.to_mujoco(p, np.zeros(6 + self.n_j))
        d.qpos[:] = qpos
        mujoco.mj_forward(self.model, d)
        full = np.zeros((self.model.nv, self.model.nv))
        mujoco.mj_fullM(self.model, d, full)
        t = self.velocity_map(p)
        return t.T @ full @ t


def mujoco_oracle(veh: Vehicle, *, timestep: float = 1e-3, integrator: str = "RK4",
                  gravity: bool = True) -> MujocoOracle:
    """Compile ``veh`` into MuJoCo (see the module docstring for the modelling choices)."""
    import mujoco

    xml, order = mjcf_from_vehicle(veh, timestep=timestep, integrator=integrator,
                                   gravity=gravity)
    model = mujoco.MjModel.from_xml_string(xml)
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return MujocoOracle(model, xml, np.array(order, dtype=int))
