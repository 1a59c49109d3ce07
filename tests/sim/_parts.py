"""Shared pieces of the flight-model tests: the hand-tuned cruise, random states, and the
RHS assembled a second way from the validated Python APIs of each part."""

from __future__ import annotations

import numpy as np

import ornithopter as orn
from ornithopter.rotations import quat_derivative, quat_rotate
from ornithopter.sim.flight import N_BASE

# A hand-tuned cruise of the default vehicle (constant throttle and tail setting); the
# periodic trim of the trim issue replaces it.
CRUISE = {"throttle": 0.8, "elevator": -0.35, "rudder": 0.0}
START = {"airspeed": 8.0, "pitch": 0.1}


def cruise_input(model: orn.FlightModel) -> np.ndarray:
    """The cruise inputs in the model's input order."""
    return np.array([CRUISE[k] for k in model.input_names])


def cruise_state(model: orn.FlightModel, **kw) -> np.ndarray:
    """``model.initial_state`` at START with the cruise throttle and tail (``kw`` override)."""
    args = dict(START, throttle=CRUISE["throttle"], servo_u=[CRUISE["elevator"], 0.0])
    args.update(kw)
    return model.initial_state(**args)


def random_state(model: orn.FlightModel, rng: np.random.Generator) -> np.ndarray:
    """A random flight state around the cruise (any attitude, rates, joint states)."""
    x = cruise_state(model)
    x[7:10] = rng.normal([5.0, 0.0, 0.5], [1.0, 0.5, 0.5])
    x[10:13] = rng.normal(0.0, 1.0, 3)
    q = rng.normal(size=4)
    x[3:7] = q / np.linalg.norm(q)
    x[N_BASE] = rng.uniform(3.0, 5.0)
    x[N_BASE + 1] = rng.uniform(0.0, 3.0)
    x[N_BASE + 2:] = rng.normal(0.0, 0.2, x.size - N_BASE - 2)
    return x


def joint_motion(model: orn.FlightModel, x: np.ndarray, u: np.ndarray):
    """The actuators' state derivative, the wing motion (angle, rate, acceleration) and the
    multibody coordinates p, velocities v and prescribed joint accelerations of state x."""
    sysm = model.system
    act_dot, wing, servo = model.actuators.derivatives(x[N_BASE:], throttle=u[0],
                                                       servo_u=u[1:])
    nj = sysm.n_j
    theta, thd, thdd = np.zeros(nj), np.zeros(nj), np.zeros(nj)
    for role in ("wing_right", "wing_left"):
        j = model.vehicle.joint_index(role)
        theta[j], thd[j], thdd[j] = wing
    for i, s in enumerate(model.actuators.servos):
        theta[s.joint], thd[s.joint], thdd[s.joint] = servo[i]
    p = np.concatenate([x[0:3], x[3:7], theta])
    v = np.concatenate([x[7:13], thd])
    return act_dot, wing, p, v, thdd


def xdot_from_parts(model: orn.FlightModel, x: np.ndarray, p, v, thdd, wrenches,
                    act_dot) -> np.ndarray:
    """The state derivative from the body wrenches: kinematics, the multibody prescribed
    dynamics under those external loads, and the actuators."""
    sysm = model.system
    a6, _tau = sysm.prescribed_dynamics(p, v, thdd,
                                        external=sysm.generalized_force(p, wrenches))
    return np.concatenate([quat_rotate(x[3:7], x[7:10]), quat_derivative(x[3:7], x[10:13]),
                           a6, act_dot])
