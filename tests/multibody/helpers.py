"""Shared helpers of the multibody tests (fixtures are in conftest.py).

Small hand-made vehicles, random states and an independent finite-difference route to body
velocities (perturbations taken on the manifold), straight from the Vehicle data.
"""

from __future__ import annotations

import numpy as np

import ornithopter as orn
from ornithopter.vehicle.model import Body, Joint, Stroke, Vehicle


def random_inertia(rng: np.random.Generator, scale: float = 1e-3) -> np.ndarray:
    """A random physical inertia tensor (principal moments obey the triangle inequality)."""
    a, b = rng.uniform(0.5, 1.5, size=2)
    c = rng.uniform(abs(a - b) + 0.05, a + b - 0.05)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return scale * Q @ np.diag([a, b, c]) @ Q.T


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return Q * np.sign(np.linalg.det(Q))


def single_body_vehicle(seed: int = 0, *, com=None) -> Vehicle:
    rng = np.random.default_rng(seed)
    com = rng.normal(scale=0.05, size=3) if com is None else com
    body = Body("fuselage", -1, 0.7, com, random_inertia(rng, 2e-3))
    return Vehicle("single", (body,), Stroke(frequency=4.0, amplitude=0.5))


def chain_vehicle(seed: int = 0, *, stiffness: float = 0.0, damping: float = 0.0) -> Vehicle:
    """Fuselage + a branch of two links (the first massless) + a second single-link branch;
    arbitrary axes, origins and zero-angle rotations."""
    rng = np.random.default_rng(seed)

    def joint(**kw):
        return Joint(axis=rng.normal(size=3), origin=rng.normal(scale=0.2, size=3),
                     rotation=random_rotation(rng), stiffness=stiffness * rng.uniform(0.5, 1.5),
                     damping=damping, **kw)

    bodies = (
        Body("fuselage", -1, 0.4, rng.normal(scale=0.02, size=3), random_inertia(rng, 4e-3)),
        Body("link", 0, 0.0, np.zeros(3), np.zeros((3, 3)), joint()),
        Body("arm", 1, 0.05, rng.normal(scale=0.1, size=3), random_inertia(rng, 5e-4), joint()),
        Body("flap", 0, 0.03, rng.normal(scale=0.1, size=3), random_inertia(rng, 3e-4), joint()),
        Body("tip", 3, 0.01, rng.normal(scale=0.1, size=3), random_inertia(rng, 1e-4), joint()),
    )
    return Vehicle("chain", bodies, Stroke(frequency=4.0, amplitude=0.5))


def systems():
    """The systems most tests run on: the default vehicle, a random chain, a single body."""
    return [orn.MultibodySystem(orn.load_vehicle()), orn.MultibodySystem(chain_vehicle(3)),
            orn.MultibodySystem(single_body_vehicle(2))]


def random_state(sys, rng: np.random.Generator, *, vscale: float = 1.0):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    p = np.r_[rng.normal(size=3), q, rng.uniform(-1.0, 1.0, size=sys.n_j)]
    v = vscale * rng.normal(size=sys.n_v)
    return p, v


# ---------------------------------------------------------------- independent kinematics
def dcm(q):
    q0, q1, q2, q3 = np.asarray(q) / np.linalg.norm(q)
    return np.array([
        [q0**2 + q1**2 - q2**2 - q3**2, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)],
        [2 * (q1 * q2 + q0 * q3), q0**2 - q1**2 + q2**2 - q3**2, 2 * (q2 * q3 - q0 * q1)],
        [2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0**2 - q1**2 - q2**2 + q3**2],
    ])


def qmul(a, b):
    a0, a1, a2, a3 = a
    b0, b1, b2, b3 = b
    return np.array([a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
                     a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                     a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
                     a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0])


def qexp(rv):
    ang = np.linalg.norm(rv)
    if ang == 0:
        return np.array([1.0, 0, 0, 0])
    return np.r_[np.cos(ang / 2), np.sin(ang / 2) * rv / ang]


def advance(p, v, h, n_j):
    """A curve through p with tangent Phi(p) v: body-axis twist applied on the manifold."""
    q = p[3:7]
    return np.r_[p[0:3] + h * dcm(q) @ v[0:3], qmul(q, qexp(h * v[3:6])), p[7:] + h * v[6:]]


def joint_rot(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def world_poses(veh, p):
    """Body -> NED rotations and body-origin NED positions, straight from the Vehicle data
    (DESIGN.md joint convention), without the package's kinematics."""
    C = dcm(p[3:7])
    Rs, os_ = [C], [np.asarray(p[0:3], float)]
    for i, b in enumerate(veh.bodies[1:], start=1):
        j = b.joint
        Rp, op = Rs[b.parent], os_[b.parent]
        Rs.append(Rp @ joint_rot(j.axis, p[6 + i]) @ j.rotation)
        os_.append(op + Rp @ j.origin)
    return np.array(Rs), np.array(os_)


def fd_velocities(veh, p, v, h=1e-6):
    """Velocities by central differences of world poses: (omega_b, v_origin_b) in body axes."""
    nj = len(veh.bodies) - 1
    Rp, op = world_poses(veh, advance(p, v, h, nj))
    Rm, om = world_poses(veh, advance(p, v, -h, nj))
    R0, _ = world_poses(veh, p)
    w, vo = [], []
    for b in range(len(veh.bodies)):
        dR = (Rp[b] - Rm[b]) / (2 * h)
        W = R0[b].T @ dR
        w.append(np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]]) / 2)
        vo.append(R0[b].T @ (op[b] - om[b]) / (2 * h))
    return np.array(w), np.array(vo)
