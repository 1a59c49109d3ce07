"""Multibody dynamics of the vehicle's body tree (SPEC.md section 3).

Kinematics (poses, Jacobians), mass properties and the Boltzmann-Hamel equations of motion
``M(p) v_dot + C(p, v) v + g(p) = tau + a`` in the fuselage's body-axis quasi-velocities,
with compiled kernels in :mod:`ornithopter.multibody.kernels`.
"""

from __future__ import annotations

from ornithopter.multibody.rollout import Trajectory, rollout
from ornithopter.multibody.system import (
    GRAVITY,
    BodyPoses,
    MassProperties,
    Momentum,
    MultibodySystem,
    PrescribedResult,
    pack_tree,
)

__all__ = [
    "GRAVITY",
    "BodyPoses",
    "MassProperties",
    "Momentum",
    "MultibodySystem",
    "PrescribedResult",
    "Trajectory",
    "pack_tree",
    "rollout",
    "warm",
]


def warm() -> None:
    """Compile (and cache) every kernel on the default vehicle."""
    import numpy as np

    from ornithopter.multibody import kernels as k
    from ornithopter.vehicle import load_vehicle

    sys_ = MultibodySystem(load_vehicle())
    t = sys_.tree
    th = np.zeros(sys_.n_j)
    v = np.zeros(sys_.n_v)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    k.body_poses_k(t, th)
    k.body_velocities_k(t, th, v)
    k.body_jacobians_k(t, th)
    k.jacobian_derivatives_k(t, th)
    k.mass_matrix_k(t, th)
    k.bias_k(t, q, th, v)
    k.coriolis_k(t, th, v)
    k.gravity_k(t, q, th)
    k.generalized_force_k(t, th, np.zeros((sys_.n_b, 6)))
    k.forward_dynamics_k(t, q, th, v, th, v)
    k.prescribed_dynamics_k(t, q, th, v, th, v)
    p = np.r_[0.0, 0.0, 0.0, q, th]
    sys_.kinematics(p, v)
    rollout(sys_, p, v, dt=1e-3, n_steps=2)
    rollout(sys_, p, v, dt=1e-3, n_steps=2, tau=np.zeros((2, sys_.n_j)))
