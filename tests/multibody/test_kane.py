"""MultibodySystem against an independent derivation: Kane's method in sympy (SPEC §3).

The oracle (tests/oracles/kane.py) derives the equations of the same tree with Kane's
method and the same generalized speeds; here M, the bias forces C v + g, C v alone, the
free-joint accelerations (with springs, dampers, joint torques and external forces) and
the prescribed-joint solution are compared at >= 50 seeded random states to 1e-9 relative.
"""

from __future__ import annotations

import numpy as np
import pytest

import ornithopter as orn
from oracles.common import relative_error
from oracles.kane import kane_model
from oracles.trees import hand_chain, random_state, with_springs

N_STATES = 50
TOL = 1e-9


def _cases():
    default = orn.load_vehicle()
    return {
        "default": default,
        "default_springs": with_springs(default, np.linspace(0.9, 0.05, default.n_joints),
                                        np.linspace(0.004, 1e-4, default.n_joints)),
        "hand_chain": with_springs(hand_chain(), [0.3, 0.0, 0.1], [0.0, 0.002, 0.001]),
    }


CASES = _cases()


@pytest.fixture(scope="module", params=list(CASES))
def pair(request):
    veh = CASES[request.param]
    return orn.MultibodySystem(veh), kane_model(veh), request.param


def _states(name: str, n_j: int):
    rng = np.random.default_rng(sum(map(ord, name)))
    for _ in range(N_STATES):
        p, v = random_state(rng, n_j)
        tau = rng.normal(scale=0.05, size=n_j)
        ext = rng.normal(scale=0.2, size=6 + n_j)
        theta_dd = rng.normal(scale=200.0, size=n_j)
        yield p, v, tau, ext, theta_dd


def test_mass_matrix(pair):
    sys, km, name = pair
    worst = max(relative_error(sys.mass_matrix(p), km.mass_matrix(p))
                for p, *_ in _states(name, sys.n_j))
    assert worst < TOL, worst


def test_bias_forces(pair):
    """C(p, v) v + g(p), and the split: g = bias at v = 0, C v = the rest."""
    sys, km, name = pair
    zero = np.zeros(sys.n_v)
    w_bias = w_grav = w_cor = 0.0
    for p, v, *_ in _states(name, sys.n_j):
        kb = km.bias(p, v)
        kg = km.bias(p, zero)
        w_bias = max(w_bias, relative_error(sys.coriolis(p, v) + sys.gravity(p), kb))
        w_grav = max(w_grav, relative_error(sys.gravity(p), kg))
        w_cor = max(w_cor, relative_error(sys.coriolis(p, v), kb - kg))
        w_cor = max(w_cor, relative_error(sys.coriolis_matrix(p, v) @ v, kb - kg))
    assert max(w_bias, w_grav, w_cor) < TOL, (w_bias, w_grav, w_cor)


def test_forward_dynamics(pair):
    """All joints free; the vehicle's springs and dampers, joint torques, external forces."""
    sys, km, name = pair
    worst = 0.0
    for p, v, tau, ext, _ in _states(name, sys.n_j):
        worst = max(worst, relative_error(sys.forward_dynamics(p, v), km.forward_dynamics(p, v)))
        worst = max(worst, relative_error(sys.forward_dynamics(p, v, tau, external=ext),
                                          km.forward_dynamics(p, v, tau, external=ext)))
    assert worst < TOL, worst


def test_prescribed_dynamics(pair):
    sys, km, name = pair
    w_a = w_t = 0.0
    for p, v, _, ext, thdd in _states(name, sys.n_j):
        vdf, tau = sys.prescribed_dynamics(p, v, thdd, external=ext)
        kvdf, ktau = km.prescribed_dynamics(p, v, thdd, external=ext)
        w_a = max(w_a, relative_error(vdf, kvdf))
        w_t = max(w_t, relative_error(tau, ktau))
    assert max(w_a, w_t) < TOL, (w_a, w_t)


def test_kinematics(pair):
    """Body poses, body Jacobians (CoM) and point Jacobians against Kane's partial velocities."""
    sys, km, name = pair
    rng = np.random.default_rng(3)
    w_pose = w_jac = w_pt = 0.0
    for p, *_ in list(_states(name, sys.n_j))[:20]:
        poses = sys.body_poses(p)
        k_rot, k_org = km.body_poses(p)
        w_pose = max(w_pose, float(np.max(np.abs(poses.rotation - k_rot))),
                     float(np.max(np.abs(poses.origin - k_org))))
        for i in range(sys.n_b):
            w_jac = max(w_jac, relative_error(sys.body_jacobian(p, i), km.body_jacobian(p, i)))
            point = rng.uniform(-0.3, 0.3, 3)
            w_pt = max(w_pt, relative_error(sys.point_jacobian(p, i, point),
                                            km.point_jacobian(p, i, point)))
    assert w_pose < 1e-13, w_pose
    assert max(w_jac, w_pt) < TOL, (w_jac, w_pt)


def test_energies(pair):
    """Kinetic energy (sympy's sum over bodies) and potential energy (gravity + springs)."""
    sys, km, name = pair
    w_t = w_u = 0.0
    for p, v, *_ in _states(name, sys.n_j):
        t_ref = km.kinetic_energy(p, v)
        w_t = max(w_t, abs(sys.kinetic_energy(p, v) - t_ref) / abs(t_ref))
        u_ref = km.potential_energy(p)
        w_u = max(w_u, abs(sys.potential_energy(p) - u_ref) / max(abs(u_ref), 1.0))
    assert max(w_t, w_u) < TOL, (w_t, w_u)


def test_momentum(pair):
    """Linear momentum and angular momentum about the system CoM (NED) against sympy's."""
    sys, km, name = pair
    w = 0.0
    for p, v, *_ in list(_states(name, sys.n_j))[:20]:
        lin, ang = sys.momentum(p, v)
        k_lin, k_ang = km.momentum(p, v)
        w = max(w, relative_error(lin, k_lin), relative_error(ang, k_ang))
    assert w < TOL, w
