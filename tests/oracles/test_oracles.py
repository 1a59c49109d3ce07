"""The two oracles checked against closed forms, DESIGN.md's kinematics and each other.

Kane's method (sympy) and MuJoCo are independent derivations of the same tree equations;
they must agree to rounding before either is used to judge ``ornithopter.multibody``.
"""

from __future__ import annotations

import numpy as np
import pytest

import ornithopter as orn

from .common import G0, dcm_from_quat, relative_error
from .kane import kane_model
from .mjcf import mujoco_oracle
from .trees import (
    chain_pose,
    hand_chain,
    random_state,
    random_tree,
    single_body,
    with_springs,
)

mujoco = pytest.importorskip("mujoco")


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def test_single_body_kane_is_newton_euler():
    """One rigid body, speeds of a point offset from the CoM: the closed form.

    With c the CoM offset, nu the velocity of the reference point, v_G = nu + w x c:
    m (d/dt v_G + w x v_G) = F and I_G w_dot + w x I_G w + c x m(...) = M about the
    reference point (Greenwood, *Principles of Dynamics*, 2nd ed., sec. 7.7).
    """
    veh = single_body()
    b = veh.bodies[0]
    m, c, inn = b.mass, np.asarray(b.com), np.asarray(b.inertia)
    km = kane_model(veh)
    rng = np.random.default_rng(1)
    for _ in range(10):
        p, v = random_state(rng, 0)
        nu, w = v[:3], v[3:]
        # closed-form mass matrix about the reference point
        cx = _skew(c)
        m_ref = np.block([[m * np.eye(3), -m * cx], [m * cx, inn - m * cx @ cx]])
        # bias: m w x (nu + w x c); w x (I_ref w) + m c x (w x nu); gravity -m g down
        down = dcm_from_quat(p[3:7])[2]
        i_ref = inn - m * cx @ cx
        bias = np.concatenate([
            m * np.cross(w, nu + np.cross(w, c)) - m * G0 * down,
            np.cross(w, i_ref @ w) + m * np.cross(c, np.cross(w, nu)) - np.cross(c, m * G0 * down),
        ])
        assert relative_error(km.mass_matrix(p), m_ref) < 1e-13
        assert relative_error(km.bias(p, v), bias) < 1e-12


@pytest.mark.parametrize("seed", [3, 4])
def test_mujoco_body_poses_follow_design_convention(seed):
    """MuJoCo's body frames equal DESIGN.md's Rot(axis, theta) @ rotation composition."""
    veh = random_tree(seed, 6, massless_links=2)
    mo = mujoco_oracle(veh)
    d = mo.new_data()
    rng = np.random.default_rng(seed)
    for _ in range(5):
        p, v = random_state(rng, veh.n_joints)
        d.qpos[:], d.qvel[:] = mo.to_mujoco(p, v)
        mujoco.mj_kinematics(mo.model, d)
        c_nb = dcm_from_quat(p[3:7])
        for i, b in enumerate(veh.bodies):
            if b.mass == 0.0:
                continue  # merged into its child in the MuJoCo model
            rot, org = chain_pose(veh, p[7:], i)
            bid = mujoco.mj_name2id(mo.model, mujoco.mjtObj.mjOBJ_BODY, b.name)
            np.testing.assert_allclose(d.xmat[bid].reshape(3, 3), c_nb @ rot, atol=1e-13)
            np.testing.assert_allclose(d.xpos[bid], p[:3] + c_nb @ org, atol=1e-13)


def test_mujoco_free_joint_velocity_is_world_axes():
    """Our conversion matches MuJoCo's own reading of the free joint's qvel.

    The velocity of the fuselage origin in world axes from ``mj_objectVelocity`` (with
    flg_local=0) must be C_nb nu, its angular velocity C_nb omega.
    """
    veh = single_body()
    mo = mujoco_oracle(veh)
    d = mo.new_data()
    rng = np.random.default_rng(2)
    p, v = random_state(rng, 0)
    d.qpos[:], d.qvel[:] = mo.to_mujoco(p, v)
    mujoco.mj_forward(mo.model, d)
    res = np.zeros(6)
    mujoco.mj_objectVelocity(mo.model, d, mujoco.mjtObj.mjOBJ_XBODY, 1, res, 0)
    c_nb = dcm_from_quat(p[3:7])
    np.testing.assert_allclose(res[3:], c_nb @ v[:3], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(res[:3], c_nb @ v[3:6], rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("case", ["default", "hand_chain"])
def test_kane_and_mujoco_agree(case):
    """M, and accelerations with springs, dampers and joint torques, at 20 random states."""
    veh = orn.load_vehicle() if case == "default" else hand_chain()
    rng = np.random.default_rng(len(case))
    veh = with_springs(veh, rng.uniform(0.0, 0.3, veh.n_joints),
                       rng.uniform(0.0, 0.01, veh.n_joints))
    km = kane_model(veh)
    mo = mujoco_oracle(veh)
    d = mo.new_data()
    worst_m = worst_a = 0.0
    for _ in range(20):
        p, v = random_state(rng, veh.n_joints)
        tau = rng.normal(scale=0.05, size=veh.n_joints)
        worst_m = max(worst_m, relative_error(mo.mass_matrix(p, d), km.mass_matrix(p)))
        worst_a = max(worst_a, relative_error(mo.forward(p, v, tau, d),
                                              km.forward_dynamics(p, v, tau)))
    assert worst_m < 1e-12
    assert worst_a < 1e-11


def test_kane_prescribed_is_consistent_with_forward():
    """Prescribing the joint accelerations of a forward solution returns its torques."""
    veh = with_springs(orn.load_vehicle(), 0.2, 0.003)
    km = kane_model(veh)
    rng = np.random.default_rng(5)
    p, v = random_state(rng, veh.n_joints)
    tau = rng.normal(scale=0.05, size=veh.n_joints)
    vd = km.forward_dynamics(p, v, tau)
    vdf, tau_back = km.prescribed_dynamics(p, v, vd[6:])
    np.testing.assert_allclose(vdf, vd[:6], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(tau_back, tau, rtol=1e-9, atol=1e-13)


def test_oracle_comparison_detects_a_small_model_error():
    """The comparison can fail: moving one wing's CoM by 1 mm shows up far above 1e-9."""
    import dataclasses

    veh = orn.load_vehicle()
    wing = veh.bodies[1]
    moved = dataclasses.replace(wing, com=np.add(wing.com, [0.0, 1e-3, 0.0]))
    wrong = dataclasses.replace(veh, bodies=(veh.bodies[0], moved, *veh.bodies[2:]))
    km = kane_model(veh)
    mo = mujoco_oracle(wrong)
    rng = np.random.default_rng(9)
    p, v = random_state(rng, veh.n_joints)
    assert relative_error(mo.forward(p, v), km.forward_dynamics(p, v)) > 1e-6
    assert relative_error(mo.mass_matrix(p), km.mass_matrix(p)) > 1e-6
