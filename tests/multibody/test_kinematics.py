"""Kinematics, mass matrix, mass properties, energies, momentum and generalized forces,
each checked against an independent route (finite differences of poses built straight from
the Vehicle data, direct sums over bodies, the parallel-axis theorem)."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

import ornithopter as orn
from ornithopter.errors import ModelError
from ornithopter.multibody import kernels as mbk

from .helpers import (
    chain_vehicle,
    dcm,
    fd_velocities,
    random_state,
    single_body_vehicle,
    systems,
    world_poses,
)

SYSTEMS = systems()
IDS = ["default", "chain", "single"]


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_body_poses_match_vehicle_data(sys):
    rng = np.random.default_rng(10)
    p, _ = random_state(sys, rng)
    p[0:3] = 0.0
    p[3:7] = [1.0, 0.0, 0.0, 0.0]
    poses = sys.body_poses(p)
    R, o = world_poses(sys.vehicle, p)
    np.testing.assert_allclose(poses.rotation, R, atol=1e-14)
    np.testing.assert_allclose(poses.origin, o, atol=1e-14)


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_jacobians_match_finite_differences_on_the_manifold(sys):
    rng = np.random.default_rng(11)
    veh = sys.vehicle
    for _ in range(5):
        p, v = random_state(sys, rng)
        w_fd, vo_fd = fd_velocities(veh, p, v)
        V = sys.body_velocities(p, v)
        for b in range(sys.n_b):
            np.testing.assert_allclose(V[b, 3:6], w_fd[b], atol=1e-8)
            np.testing.assert_allclose(V[b, 0:3], vo_fd[b], atol=1e-8)
            J = sys.body_jacobian(p, b)
            vc_fd = vo_fd[b] + np.cross(w_fd[b], veh.bodies[b].com)
            np.testing.assert_allclose(J @ v, np.r_[vc_fd, w_fd[b]], atol=1e-8)
            pt = rng.normal(scale=0.3, size=3)
            np.testing.assert_allclose(sys.point_jacobian(p, b, pt) @ v,
                                       vo_fd[b] + np.cross(w_fd[b], pt), atol=1e-8)


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_mass_matrix_symmetric_positive_definite(sys):
    rng = np.random.default_rng(12)
    for _ in range(20):
        p, _ = random_state(sys, rng)
        M = sys.mass_matrix(p)
        np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15)
        assert np.linalg.eigvalsh(M)[0] > 0
        np.linalg.cholesky(M)


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_kinetic_energy_equals_sum_over_bodies(sys):
    """T = v^T M v / 2 (CRBA) against sum m |v_c|^2/2 + w.I w/2 with finite-difference
    velocities, and M against sum J_b^T diag(m I, I_b) J_b (SPEC.md section 3)."""
    rng = np.random.default_rng(13)
    veh = sys.vehicle
    for _ in range(5):
        p, v = random_state(sys, rng)
        w_fd, vo_fd = fd_velocities(veh, p, v)
        T = 0.0
        for b, body in enumerate(veh.bodies):
            vc = vo_fd[b] + np.cross(w_fd[b], body.com)
            T += 0.5 * body.mass * vc @ vc + 0.5 * w_fd[b] @ body.inertia @ w_fd[b]
        assert sys.kinetic_energy(p, v) == pytest.approx(T, rel=1e-8)
        M = np.zeros((sys.n_v, sys.n_v))
        for b, body in enumerate(veh.bodies):
            J = sys.body_jacobian(p, b)
            G = np.zeros((6, 6))
            G[0:3, 0:3] = body.mass * np.eye(3)
            G[3:6, 3:6] = body.inertia
            M += J.T @ G @ J
        np.testing.assert_allclose(sys.mass_matrix(p), M, rtol=0, atol=1e-14)


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_mass_properties_parallel_axis(sys):
    """Composite CoM from world poses; fuselage block of M = [[m I, -m c^], [m c^, I_o]] with
    I_o = I_cm + m (|c|^2 I - c c^T) (parallel-axis theorem)."""
    rng = np.random.default_rng(14)
    veh = sys.vehicle
    for _ in range(5):
        p, _ = random_state(sys, rng)
        mp = sys.mass_properties(p)
        p0 = p.copy()
        p0[0:7] = [0, 0, 0, 1, 0, 0, 0]
        R, o = world_poses(veh, p0)
        m = sum(b.mass for b in veh.bodies)
        c = sum(b.mass * (o[i] + R[i] @ b.com) for i, b in enumerate(veh.bodies)) / m
        assert mp.mass == pytest.approx(m, rel=1e-14)
        np.testing.assert_allclose(mp.com, c, atol=1e-14)
        M = sys.mass_matrix(p)
        cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
        np.testing.assert_allclose(M[0:3, 3:6], -m * cx, atol=1e-14)
        Io = mp.inertia + m * (c @ c * np.eye(3) - np.outer(c, c))
        np.testing.assert_allclose(M[3:6, 3:6], Io, atol=1e-14)
        np.testing.assert_allclose(mp.inertia, mp.inertia.T)
        assert np.linalg.eigvalsh(mp.inertia)[0] > 0


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_momentum_matches_generalized_momentum(sys):
    """Sum over bodies (NED, about the CoM) against P = M v: L = C_nb P_nu and
    H_cm = C_nb (P_w - c x P_nu)."""
    rng = np.random.default_rng(15)
    for _ in range(5):
        p, v = random_state(sys, rng)
        P = sys.mass_matrix(p) @ v
        c = sys.mass_properties(p).com
        C = dcm(p[3:7])
        lin, ang = sys.momentum(p, v)
        np.testing.assert_allclose(lin, C @ P[0:3], atol=1e-13)
        np.testing.assert_allclose(ang, C @ (P[3:6] - np.cross(c, P[0:3])), atol=1e-13)


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_gravity_is_gradient_of_potential(sys):
    """g_r = dV/dh along the curve with v = e_r (on the manifold), minus the springs."""
    from .helpers import advance

    rng = np.random.default_rng(16)
    h = 1e-6
    for _ in range(3):
        p, _ = random_state(sys, rng)
        g = sys.gravity(p)
        K = np.array([b.joint.stiffness for b in sys.vehicle.bodies[1:]])
        for r in range(sys.n_v):
            e = np.zeros(sys.n_v)
            e[r] = 1.0
            dV = (sys.potential_energy(advance(p, e, h, sys.n_j))
                  - sys.potential_energy(advance(p, e, -h, sys.n_j))) / (2 * h)
            if r >= 6:
                dV -= K[r - 6] * p[7 + r - 6]
            assert g[r] == pytest.approx(dV, abs=1e-7)


def test_potential_energy_of_springs_and_height():
    veh = chain_vehicle(4, stiffness=0.3)
    sys = orn.MultibodySystem(veh)
    rng = np.random.default_rng(17)
    p, _ = random_state(sys, rng)
    R, o = world_poses(veh, p)
    zc = [(o[i] + R[i] @ b.com)[2] for i, b in enumerate(veh.bodies)]
    Vg = -9.80665 * sum(b.mass * z for b, z in zip(veh.bodies, zc, strict=True))
    Vs = sum(0.5 * b.joint.stiffness * th**2 for b, th in zip(veh.bodies[1:], p[7:],
                                                               strict=True))
    assert sys.potential_energy(p) == pytest.approx(Vg + Vs, rel=1e-12)


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_generalized_force_by_virtual_power(sys):
    """v . Q = sum_b (F_b . v_o,b + M_b . w_b) with finite-difference body velocities."""
    rng = np.random.default_rng(18)
    for _ in range(3):
        p, v = random_state(sys, rng)
        W = rng.normal(size=(sys.n_b, 6))
        Q = sys.generalized_force(p, W)
        w_fd, vo_fd = fd_velocities(sys.vehicle, p, v)
        power = sum(W[b, 0:3] @ vo_fd[b] + W[b, 3:6] @ w_fd[b] for b in range(sys.n_b))
        assert v @ Q == pytest.approx(power, rel=1e-7)
        J = sys.frame_jacobians(p)
        np.testing.assert_allclose(Q, np.einsum("bij,bi->j", J, W), atol=1e-13)


def test_default_vehicle_has_massless_link_and_expected_sizes(default_sys):
    veh = default_sys.vehicle
    assert default_sys.n_b == len(veh.bodies)
    assert default_sys.n_p == 7 + veh.n_joints and default_sys.n_v == 6 + veh.n_joints
    assert any(b.mass == 0 for b in veh.bodies)
    p = np.r_[0, 0, 0, 1, 0, 0, 0, np.zeros(default_sys.n_j)]
    assert default_sys.mass_properties(p).mass == pytest.approx(veh.total_mass)


def test_single_body_mass_matrix_closed_form():
    veh = single_body_vehicle(5)
    b = veh.bodies[0]
    sys = orn.MultibodySystem(veh)
    M = sys.mass_matrix(np.r_[0, 0, 0, 1.0, 0, 0, 0])
    c = b.com
    cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    ref = np.block([[b.mass * np.eye(3), -b.mass * cx],
                    [b.mass * cx, b.inertia - b.mass * cx @ cx]])
    np.testing.assert_allclose(M, ref, atol=1e-15)


def test_inputs_are_validated(default_sys):
    s = default_sys
    p = np.r_[0, 0, 0, 1, 0, 0, 0, np.zeros(s.n_j)]
    v = np.zeros(s.n_v)
    with pytest.raises(ModelError):
        s.mass_matrix(p[:-1])
    with pytest.raises(ModelError):
        s.mass_matrix(np.r_[p[:-1], np.nan])
    with pytest.raises(ModelError):
        s.mass_matrix(np.r_[0, 0, 0, 0, 0, 0, 0, np.zeros(s.n_j)])
    with pytest.raises(ModelError):
        s.kinetic_energy(p, v[:-1])
    with pytest.raises(ModelError):
        s.body_jacobian(p, s.n_b)
    with pytest.raises(ModelError):
        s.body_jacobian(p, 1.0)
    with pytest.raises(ModelError):
        s.point_jacobian(p, 1, [0.0, 1.0])
    with pytest.raises(ModelError):
        s.generalized_force(p, np.zeros((s.n_b, 5)))
    with pytest.raises(ModelError):
        orn.MultibodySystem("not a vehicle")
    with pytest.raises(TypeError):
        s.forward_dynamics(p, v, externl=v)


def test_inputs_are_not_mutated(default_sys):
    rng = np.random.default_rng(19)
    p, v = random_state(default_sys, rng)
    p0, v0 = p.copy(), v.copy()
    default_sys.forward_dynamics(p, v)
    default_sys.momentum(p, v)
    default_sys.prescribed_dynamics(p, v, np.ones(default_sys.n_j))
    np.testing.assert_array_equal(p, p0)
    np.testing.assert_array_equal(v, v0)


def test_system_is_immutable(default_sys):
    with pytest.raises(AttributeError):
        default_sys.n_j = 3
    with pytest.raises(AttributeError):
        default_sys._tree = None


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_velocity_maps_are_inverse_and_match_finite_differences(sys):
    from .helpers import advance

    rng = np.random.default_rng(20)
    p, v = random_state(sys, rng)
    Phi = sys.velocity_basis(p)
    Psi = sys.quasi_velocity_map(p)
    np.testing.assert_allclose(Psi @ Phi, np.eye(sys.n_v), atol=1e-14)
    np.testing.assert_allclose(Phi @ v, sys.kinematics(p, v), atol=1e-14)
    h = 1e-6
    pdot_fd = (advance(p, v, h, sys.n_j) - advance(p, v, -h, sys.n_j)) / (2 * h)
    np.testing.assert_allclose(sys.kinematics(p, v), pdot_fd, atol=1e-8)


@njit(cache=True)
def _use_kernels(tree, p, v, tau, thdd, ext, w):
    q, th = p[3:7], p[7:]
    M = mbk.mass_matrix_k(tree, th)
    b = mbk.bias_k(tree, q, th, v)
    vd = mbk.forward_dynamics_k(tree, q, th, v, tau, ext)
    a, t = mbk.prescribed_dynamics_k(tree, q, th, v, thdd, ext)
    V = mbk.body_velocities_k(tree, th, v)
    R, o = mbk.body_poses_k(tree, th)
    Q = mbk.generalized_force_k(tree, th, w)
    return M, b, vd, a, t, V, R, o, Q


def test_kernels_are_callable_from_compiled_code(default_sys):
    """The kernel contract: other njit code calls them with sys.tree."""
    s = default_sys
    rng = np.random.default_rng(21)
    p, v = random_state(s, rng)
    tau, thdd = rng.normal(size=s.n_j), rng.normal(size=s.n_j)
    ext, w = rng.normal(size=s.n_v), rng.normal(size=(s.n_b, 6))
    M, b, vd, a, t, V, R, o, Q = _use_kernels(s.tree, p, v, tau, thdd, ext, w)
    np.testing.assert_allclose(M, s.mass_matrix(p), atol=1e-15)
    np.testing.assert_allclose(b, s.coriolis(p, v) + s.gravity(p), atol=1e-13)
    np.testing.assert_allclose(vd, s.forward_dynamics(p, v, tau, external=ext), atol=1e-12)
    pr = s.prescribed_dynamics(p, v, thdd, external=ext)
    np.testing.assert_allclose(a, pr.vdot_fuselage, atol=1e-12)
    np.testing.assert_allclose(t, pr.joint_torques, atol=1e-12)
    np.testing.assert_allclose(V, s.body_velocities(p, v), atol=1e-15)
    poses = s.body_poses(p)
    np.testing.assert_allclose(R, poses.rotation, atol=1e-15)
    np.testing.assert_allclose(o, poses.origin, atol=1e-15)
    np.testing.assert_allclose(Q, s.generalized_force(p, w), atol=1e-14)
