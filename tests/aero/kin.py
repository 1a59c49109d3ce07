"""Independent tree kinematics for the aero tests (Rodrigues rotations, velocity recursion).

Written from the DESIGN.md frame rules only, so that the aero tests do not depend on the
multibody implementation: child orientation in the parent = Rot(axis, theta) @ rotation,
origin at the joint; omega_child = omega_parent + axis theta_dot (parent axes).
"""

import numpy as np


def rot(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def poses(veh, theta):
    n = len(veh.bodies)
    R = np.zeros((n, 3, 3))
    o = np.zeros((n, 3))
    R[0] = np.eye(3)
    for i, b in enumerate(veh.bodies[1:], start=1):
        j = b.joint
        R[i] = R[b.parent] @ rot(j.axis, theta[i - 1]) @ j.rotation
        o[i] = o[b.parent] + R[b.parent] @ j.origin
    return R, o


def body_velocities(veh, theta, theta_dot, v6):
    """(n_b, 6) origin velocity and angular velocity of each body, in its own axes."""
    R, o = poses(veh, theta)
    n = len(veh.bodies)
    vf = np.zeros((n, 3))
    wf = np.zeros((n, 3))
    vf[0], wf[0] = v6[:3], v6[3:]
    for i, b in enumerate(veh.bodies[1:], start=1):
        p = b.parent
        wf[i] = wf[p] + R[p] @ b.joint.axis * theta_dot[i - 1]
        vf[i] = vf[p] + np.cross(wf[p], o[i] - o[p])
    out = np.zeros((n, 6))
    for i in range(n):
        out[i, :3] = R[i].T @ vf[i]
        out[i, 3:] = R[i].T @ wf[i]
    return out


def jacobians(veh, theta):
    """(n_b, 6, n_v) with body_velocities = J @ [v6, theta_dot] (linear in the velocities)."""
    nj = len(veh.bodies) - 1
    nv = 6 + nj
    cols = []
    for k in range(nv):
        e = np.zeros(nv)
        e[k] = 1.0
        cols.append(body_velocities(veh, theta, e[6:], e[:6]))
    return np.stack(cols, axis=-1)


def to_fuselage(veh, theta, wrenches):
    """Total force and moment about the fuselage origin, fuselage axes."""
    R, o = poses(veh, theta)
    F = np.zeros(3)
    M = np.zeros(3)
    for i in range(len(veh.bodies)):
        f = R[i] @ wrenches[i, :3]
        F += f
        M += R[i] @ wrenches[i, 3:] + np.cross(o[i], f)
    return F, M
