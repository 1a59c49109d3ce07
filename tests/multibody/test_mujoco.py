"""MultibodySystem against MuJoCo, a peer multibody library (SPEC §3, issue 2 item 7).

The MuJoCo model is built from the vehicle data (tests/oracles/mjcf.py: free-joint
fuselage, the file's hinges, explicit full inertials, joint springs and dampers, contacts
off, gravity 9.80665 m/s^2 along the NED z axis). MuJoCo's state is converted to ours
(its free-joint linear velocity is in world axes). Checks: accelerations and mass matrix at
100 random states to 1e-10 relative; generalized forces of body wrenches against
``mj_applyFT``; a 1 s free-joint trajectory with springs (RK4 in both, dt = 1 ms) to 1e-8.
"""

from __future__ import annotations

import numpy as np
import pytest

import ornithopter as orn
from oracles.common import dcm_from_quat, relative_error
from oracles.mjcf import mujoco_oracle
from oracles.trees import chain_pose, random_state, random_tree, with_springs
from ornithopter.multibody import rollout

mujoco = pytest.importorskip("mujoco")

N_STATES = 100


def _default_springs():
    veh = orn.load_vehicle()
    n = veh.n_joints
    return with_springs(veh, np.linspace(0.9, 0.05, n), np.linspace(0.004, 1e-4, n))


CASES = {
    "default": orn.load_vehicle,
    "default_springs": _default_springs,
    "random_tree": lambda: with_springs(random_tree(21, 7, massless_links=2), 0.2, 0.002),
}


@pytest.fixture(scope="module", params=list(CASES))
def pair(request):
    veh = CASES[request.param]()
    return orn.MultibodySystem(veh), mujoco_oracle(veh), request.param


def test_accelerations_and_mass_matrix(pair):
    sys, mo, name = pair
    rng = np.random.default_rng(sum(map(ord, name)) + 1)
    d = mo.new_data()
    w_a = w_m = 0.0
    for _ in range(N_STATES):
        p, v = random_state(rng, sys.n_j)
        tau = rng.normal(scale=0.05, size=sys.n_j)
        w_a = max(w_a, relative_error(sys.forward_dynamics(p, v, tau), mo.forward(p, v, tau, d)))
        w_m = max(w_m, relative_error(sys.mass_matrix(p), mo.mass_matrix(p, d)))
    assert w_a < 1e-10, w_a
    assert w_m < 1e-10, w_m


def test_generalized_force_of_body_wrenches(pair):
    """sum_b J_b^T [F; M] equals MuJoCo's projection of the same world-frame wrenches.

    Power is coordinate invariant: qfrc_mj . qvel = Q . v with qvel = T v, so Q = T^T qfrc.
    Massless links are merged into their child in the MuJoCo model, so they carry no load.
    """
    sys, mo, _ = pair
    veh = sys.vehicle
    rng = np.random.default_rng(7)
    d = mo.new_data()
    for _ in range(10):
        p, v = random_state(rng, sys.n_j)
        wrenches = rng.normal(size=(sys.n_b, 6))
        d.qpos[:], d.qvel[:] = mo.to_mujoco(p, v)
        mujoco.mj_forward(mo.model, d)  # mj_applyFT needs the CoM quantities too
        c_nb = dcm_from_quat(p[3:7])
        qfrc = np.zeros(mo.model.nv)
        for i, b in enumerate(veh.bodies):
            if b.mass == 0.0:
                wrenches[i] = 0.0
                continue
            rot, org = chain_pose(veh, p[7:], i)
            bid = mujoco.mj_name2id(mo.model, mujoco.mjtObj.mjOBJ_BODY, b.name)
            mujoco.mj_applyFT(mo.model, d, c_nb @ rot @ wrenches[i, :3],
                              c_nb @ rot @ wrenches[i, 3:], p[:3] + c_nb @ org, bid, qfrc)
        ours = sys.generalized_force(p, wrenches)
        assert relative_error(ours, mo.velocity_map(p).T @ qfrc) < 1e-12


def test_one_second_trajectory_with_springs():
    """Free joints with springs and dampers, gravity, 1 s of RK4 at dt = 1 ms in both."""
    veh = _default_springs()
    sys = orn.MultibodySystem(veh)
    mo = mujoco_oracle(veh, timestep=1e-3, integrator="RK4")
    n = sys.n_j
    p0 = np.concatenate([[0.0, 0.0, -10.0], [np.cos(0.1), 0.0, np.sin(0.1), 0.0],
                         np.linspace(0.5, -0.2, n)])
    v0 = np.concatenate([[5.0, 0.2, 0.5], [0.3, -0.5, 0.2], np.linspace(-4.0, 2.0, n)])
    ours = rollout(sys, p0, v0, dt=1e-3, n_steps=1000)

    d = mo.new_data()
    d.qpos[:], d.qvel[:] = mo.to_mujoco(p0, v0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(mo.model, spec))
    mujoco.mj_getState(mo.model, d, state0, spec)
    from mujoco import rollout as mj_rollout

    states, _ = mj_rollout.rollout(mo.model, d, state0[None, :], nstep=1000)
    nq = mo.model.nq
    # FULLPHYSICS layout: time, qpos, qvel, act, ...
    qpos = states[0, :, 1:1 + nq]
    qvel = states[0, :, 1 + nq:1 + nq + mo.model.nv]
    w_p = w_v = 0.0
    for k in (99, 499, 999):
        p_m, v_m = mo.from_mujoco(qpos[k], qvel[k])
        q_ours = ours.p[k + 1, 3:7] * np.sign(ours.p[k + 1, 3] * p_m[3])
        w_p = max(w_p, relative_error(np.r_[ours.p[k + 1, :3], q_ours, ours.p[k + 1, 7:]], p_m))
        w_v = max(w_v, relative_error(ours.v[k + 1], v_m))
    # the motion really is non-trivial: the wings swing through their springs
    assert np.ptp(ours.p[:, 7]) > 0.3
    assert w_p < 1e-8, w_p
    assert w_v < 1e-8, w_v
