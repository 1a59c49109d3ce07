"""Hand-made and seeded random vehicle trees, and random states, for the oracle tests."""

from __future__ import annotations

import dataclasses

import numpy as np

from ornithopter.vehicle import Body, Joint, Stroke, Vehicle

from .common import rodrigues

__all__ = [
    "chain_pose",
    "hand_chain",
    "random_inertia",
    "random_rotation",
    "random_state",
    "random_tree",
    "single_body",
    "with_springs",
]


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly distributed proper rotation matrix (from a random unit quaternion)."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def random_inertia(rng: np.random.Generator, scale: float) -> np.ndarray:
    """A random full inertia tensor [kg m^2] obeying the triangle inequality."""
    # principal moments from a random point mass distribution: always physical
    a, b, c = rng.uniform(0.2, 1.0, size=3)
    principal = scale * np.array([b + c, a + c, a + b])
    rot = random_rotation(rng)
    return rot @ np.diag(principal) @ rot.T


def single_body(rng: np.random.Generator | None = None) -> Vehicle:
    """A fuselage alone, with an offset CoM and a full inertia tensor."""
    rng = np.random.default_rng(11) if rng is None else rng
    body = Body("fuselage", -1, 0.7, rng.uniform(-0.05, 0.05, 3), random_inertia(rng, 5e-3))
    return Vehicle("single", (body,), Stroke(4.0, 0.5))


def random_tree(seed: int, n_bodies: int = 6, *, massless_links: int = 1) -> Vehicle:
    """A random tree: random parents, hinge axes, origins, rotations and mass properties.

    ``massless_links`` bodies (mass 0, inertia 0) get exactly one child each, as the
    tail link of the default vehicle does.
    """
    rng = np.random.default_rng(seed)
    bodies = [Body("b0", -1, rng.uniform(0.2, 0.5), rng.uniform(-0.03, 0.03, 3),
                   random_inertia(rng, 3e-3))]
    massless = set(rng.choice(np.arange(1, n_bodies - 1), size=massless_links, replace=False))
    pending_child: dict[int, bool] = {}
    for i in range(1, n_bodies):
        # a massless link's only child is the next body; otherwise any massive body
        parent = None
        for j, open_ in pending_child.items():
            if open_:
                parent = j
                pending_child[j] = False
                break
        if parent is None:
            candidates = [j for j in range(i) if j not in massless]
            parent = int(rng.choice(candidates))
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        joint = Joint(axis=axis, origin=rng.uniform(-0.2, 0.2, 3),
                      rotation=random_rotation(rng))
        if i in massless:
            bodies.append(Body(f"b{i}", parent, 0.0, np.zeros(3), np.zeros((3, 3)), joint))
            pending_child[i] = True
        else:
            bodies.append(Body(f"b{i}", parent, rng.uniform(0.01, 0.1),
                               rng.uniform(-0.15, 0.15, 3), random_inertia(rng, 2e-4), joint))
    return Vehicle(f"random{seed}", tuple(bodies), Stroke(4.0, 0.5))


def with_springs(veh: Vehicle, stiffness, damping) -> Vehicle:
    """A copy of ``veh`` whose joints have the given springs [N m/rad] and dampers."""
    n = veh.n_joints
    k = np.broadcast_to(np.asarray(stiffness, float), (n,))
    c = np.broadcast_to(np.asarray(damping, float), (n,))
    bodies = [veh.bodies[0]]
    for idx, b in enumerate(veh.bodies[1:]):
        joint = dataclasses.replace(b.joint, stiffness=float(k[idx]), damping=float(c[idx]))
        bodies.append(dataclasses.replace(b, joint=joint))
    return dataclasses.replace(veh, bodies=tuple(bodies))


def random_state(rng: np.random.Generator, n_j: int, *, speed: float = 1.0
                 ) -> tuple[np.ndarray, np.ndarray]:
    """A random generalized position and quasi-velocity (unit quaternion, q0 either sign).

    Speeds are of flight magnitude: ~5 m/s, ~3 rad/s body rates, ~20 rad/s joint rates
    (times ``speed``); joint angles in [-1.2, 1.2] rad.
    """
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    p = np.concatenate([rng.normal(scale=3.0, size=3), q, rng.uniform(-1.2, 1.2, n_j)])
    v = np.concatenate([rng.normal(scale=5.0, size=3), rng.normal(scale=3.0, size=3),
                        rng.normal(scale=20.0, size=n_j)]) * speed
    return p, v


def chain_pose(veh: Vehicle, theta: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and origin of body ``i`` in the fuselage frame, straight from DESIGN.md.

    Orientation in the parent: Rot(axis, theta) @ rotation; origin: the joint origin in the
    parent frame.
    """
    if i == 0:
        return np.eye(3), np.zeros(3)
    b = veh.bodies[i]
    r_p, o_p = chain_pose(veh, theta, b.parent)
    rot = rodrigues(b.joint.axis, theta[i - 1]) @ np.asarray(b.joint.rotation, float)
    return r_p @ rot, o_p + r_p @ np.asarray(b.joint.origin, float)


def hand_chain() -> Vehicle:
    """A hand-made 4-body chain with a massless link, offsets in every axis, quarter-turn
    frame rotations and a product of inertia (axis-aligned, so Kane's derivation stays small).
    """
    rx90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    rz90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    fus = Body("fuselage", -1, 0.4, [0.01, -0.02, 0.03],
               [[2e-3, 1e-4, 0.0], [1e-4, 3e-3, 0.0], [0.0, 0.0, 4e-3]])
    arm = Body("arm", 0, 0.05, [0.1, 0.02, -0.01],
               [[1e-4, 0.0, 2e-5], [0.0, 4e-4, 0.0], [2e-5, 0.0, 4.5e-4]],
               Joint(axis=[0.0, 0.0, 1.0], origin=[0.05, 0.1, -0.02], rotation=rx90))
    link = Body("link", 1, 0.0, np.zeros(3), np.zeros((3, 3)),
                Joint(axis=[0.0, 1.0, 0.0], origin=[0.2, 0.0, 0.01], rotation=np.eye(3)))
    tip = Body("tip", 2, 0.02, [0.0, 0.05, 0.01],
               [[5e-5, 0.0, 0.0], [0.0, 2e-5, -5e-6], [0.0, -5e-6, 6e-5]],
               Joint(axis=[-1.0, 0.0, 0.0], origin=[0.0, 0.03, 0.0], rotation=rz90))
    return Vehicle("hand_chain", (fus, arm, link, tip), Stroke(4.0, 0.5))
