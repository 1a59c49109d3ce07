"""Benchmark: the multibody engine against MuJoCo on the default vehicle (issue 2, item 7).

Same tree in both (tests/oracles/mjcf.py builds the MuJoCo model from the vehicle data:
free-joint fuselage, the file's hinges, explicit full inertials, contacts off, one
thread), all joints free with springs and dampers, gravity on. 10 s of motion at 1 kHz
with the classical RK4 in both:

* ours: ``ornithopter.multibody.rollout`` (the compiled RK4 loop);
* peer: ``mujoco.rollout.rollout`` (MuJoCo stepping in C, one MjData so one thread);
* secondary reference: ``mujoco.mj_step`` called from a Python loop.

Ratio = ours / peer per step (target <= 1.0). Also the single-call cost from Python of
``MultibodySystem.mass_matrix`` and ``forward_dynamics`` against ``mujoco.mj_forward``
(MuJoCo's full forward pass from Python: kinematics, CRB, bias, factorisation) plus
``mj_fullM`` for the mass matrix. Everything is warmed up first; best of several repeats.
The accuracy of the same comparison is asserted in tests/multibody/test_mujoco.py.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

from common import best_time, result  # noqa: E402

N_STEPS = 10_000
DT = 1e-3


def _setup():
    import ornithopter as orn
    from oracles.mjcf import mujoco_oracle
    from oracles.trees import with_springs

    veh = orn.load_vehicle()
    n = veh.n_joints
    veh = with_springs(veh, np.linspace(0.9, 0.05, n), np.linspace(0.004, 1e-4, n))
    sys_ = orn.MultibodySystem(veh)
    mo = mujoco_oracle(veh, timestep=DT, integrator="RK4")
    p0 = np.concatenate([[0.0, 0.0, -10.0], [np.cos(0.1), 0.0, np.sin(0.1), 0.0],
                         np.linspace(0.5, -0.2, n)])
    v0 = np.concatenate([[5.0, 0.2, 0.5], [0.3, -0.5, 0.2], np.linspace(-4.0, 2.0, n)])
    return sys_, mo, p0, v0


def run() -> dict:
    import mujoco
    from mujoco import rollout as mj_rollout

    from ornithopter.multibody import rollout

    sys_, mo, p0, v0 = _setup()
    model = mo.model
    data = mo.new_data()
    data.qpos[:], data.qvel[:] = mo.to_mujoco(p0, v0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state0, spec)
    state0 = state0[None, :]
    out = np.empty((1, N_STEPS, state0.shape[1]))

    def ours():
        rollout(sys_, p0, v0, dt=DT, n_steps=N_STEPS)

    def peer():
        mj_rollout.rollout(model, data, state0, nstep=N_STEPS, state=out)

    def py_loop():
        d = data
        mujoco.mj_setState(model, d, state0[0], spec)
        step = mujoco.mj_step
        for _ in range(N_STEPS):
            step(model, d)

    # warm up (numba compilation / caches, MuJoCo thread pool)
    rollout(sys_, p0, v0, dt=DT, n_steps=10)
    mj_rollout.rollout(model, data, state0, nstep=10)
    t_ours = best_time(ours, repeat=5)
    t_peer = best_time(peer, repeat=5)
    t_loop = best_time(py_loop, repeat=3)

    p, v = p0.copy(), v0.copy()
    d2 = mo.new_data()
    d2.qpos[:], d2.qvel[:] = mo.to_mujoco(p, v)
    full = np.zeros((model.nv, model.nv))

    def mj_mass():
        mujoco.mj_kinematics(model, d2)
        mujoco.mj_comPos(model, d2)
        mujoco.mj_crb(model, d2)
        mujoco.mj_fullM(model, d2, full)

    sys_.mass_matrix(p)
    sys_.forward_dynamics(p, v)
    t_m = best_time(lambda: sys_.mass_matrix(p), repeat=7, number=2000)
    t_fd = best_time(lambda: sys_.forward_dynamics(p, v), repeat=7, number=2000)
    t_mj_m = best_time(mj_mass, repeat=7, number=2000)
    t_mj_fd = best_time(lambda: mujoco.mj_forward(model, d2), repeat=7, number=2000)

    us = 1e6
    rows = [
        result("rollout RK4 10 s @ 1 kHz, per step", t_ours / N_STEPS * us, "us/step",
               peer="mujoco.rollout (C, 1 thread)", ratio=t_ours / t_peer, target="<= 1.0x"),
        result("mujoco.rollout RK4, per step", t_peer / N_STEPS * us, "us/step"),
        result("rollout vs mj_step in a Python loop", t_ours / N_STEPS * us, "us/step",
               peer="mujoco.mj_step Python loop", ratio=t_ours / t_loop, target="reference"),
        result("mj_step Python loop, per step", t_loop / N_STEPS * us, "us/step"),
        result("mass_matrix(p) single call", t_m * us, "us",
               peer="mj_kinematics+mj_comPos+mj_crb+mj_fullM", ratio=t_m / t_mj_m,
               target="reference"),
        result("forward_dynamics(p, v) single call", t_fd * us, "us",
               peer="mujoco.mj_forward", ratio=t_fd / t_mj_fd, target="reference"),
    ]
    return {
        "name": "multibody",
        "results": rows,
        "notes": (f"default vehicle, {sys_.n_b} bodies, n_v = {sys_.n_v}, joints free with "
                  "springs and dampers, gravity; best of 5 rollouts of "
                  f"{N_STEPS} steps (3 for the Python loop), single calls best of 7 x 2000. "
                  "Python-call figures include argument validation in ours; MuJoCo's "
                  "mj_forward runs its whole pipeline (passive forces, actuation, sensors)."),
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
