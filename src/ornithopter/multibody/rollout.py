"""Compiled fixed-step RK4 integration of the free-joint multibody dynamics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ornithopter.errors import ModelError
from ornithopter.multibody import kernels as _k
from ornithopter.multibody.system import MultibodySystem

__all__ = ["Trajectory", "rollout"]


@dataclass(frozen=True)
class Trajectory:
    """A sampled multibody trajectory.

    Attributes
    ----------
    t : ndarray (n_steps + 1,)
        Times [s], from 0.
    p : ndarray (n_steps + 1, n_p)
        Generalized positions (unit quaternions).
    v : ndarray (n_steps + 1, n_v)
        Quasi-velocities.
    """

    t: np.ndarray
    p: np.ndarray
    v: np.ndarray


def _per_step(x: object, n_steps: int, n: int, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if arr.shape == (n,):
        arr = np.broadcast_to(arr, (n_steps, n))
    elif arr.shape != (n_steps, n):
        raise ModelError(f"{name} must have shape ({n},) or ({n_steps}, {n}), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ModelError(f"{name} must be finite")
    return np.ascontiguousarray(arr)


def rollout(
    sys: MultibodySystem,
    p0: np.ndarray,
    v0: np.ndarray,
    *,
    dt: float,
    n_steps: int,
    tau: np.ndarray | None = None,
    external: np.ndarray | None = None,
) -> Trajectory:
    """Integrate the free-joint dynamics with the classical fixed-step RK4 (compiled loop).

    Each stage evaluates ``p_dot = Phi(p) v`` and ``v_dot = forward_dynamics(p, v, tau,
    external=external)`` (gravity, joint springs and dampers included); the quaternion is
    renormalised after every step (Hairer, Lubich & Wanner, "Geometric Numerical
    Integration", 2006, sec. IV.4, projection method). Global error is O(dt^4).

    Parameters
    ----------
    sys : MultibodySystem
        The system.
    p0 : ndarray (n_p,)
        Initial generalized positions (the quaternion is normalised first).
    v0 : ndarray (n_v,)
        Initial quasi-velocities.
    dt : float
        Step [s], > 0.
    n_steps : int
        Number of steps, >= 0.
    tau : ndarray (n_j,) or (n_steps, n_j), optional
        Joint torques [N m], constant or held over each step; default zero.
    external : ndarray (n_v,) or (n_steps, n_v), optional
        External generalized forces, constant or held over each step; default zero.

    Returns
    -------
    Trajectory
        ``t, p, v`` at the n_steps + 1 step boundaries.

    Raises
    ------
    ModelError
        Bad arguments, or a mass matrix that stops being positive definite.
    """
    if not isinstance(sys, MultibodySystem):
        raise ModelError(f"sys must be a MultibodySystem, got {type(sys).__name__}")
    p0 = np.array(sys._p(p0))
    v0 = sys._vec(v0, sys.n_v, "v0")
    p0[3:7] /= np.linalg.norm(p0[3:7])
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating)) or not (
            np.isfinite(dt) and dt > 0):
        raise ModelError(f"dt must be a positive finite number, got {dt!r}")
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 0:
        raise ModelError(f"n_steps must be a non-negative int, got {n_steps!r}")
    n_steps = int(n_steps)
    tau_a = _per_step(np.zeros(sys.n_j) if tau is None else tau, n_steps, sys.n_j, "tau")
    ext_a = _per_step(np.zeros(sys.n_v) if external is None else external, n_steps, sys.n_v,
                      "external")
    P, V, ok = _k.rollout_k(sys.tree, p0, v0, float(dt), n_steps, tau_a, ext_a)
    if not ok:
        raise ModelError("mass matrix lost positive definiteness during the rollout")
    t = np.arange(n_steps + 1) * float(dt)
    return Trajectory(t=t, p=P, v=V)
