"""Linear time-periodic (LTP) model of the flight model along a periodic trim (SPEC §7).

Independent variable: **time t [s] at the frozen trim period T** (not the stroke phase); the
samples are at t_k = k T / n_t, k = 0 … n_t − 1, from crank phase 0.

Reduced (error) state, n = n_x − 1 components (``LTPModel.state_names``)::

    δx = [x, y, z (NED position) [m],
          att_x, att_y, att_z (body-axis rotation vector δθ of the attitude error,
                               q = q̄ ⊗ exp(δθ / 2)) [rad],
          u, v, w [m/s], p, q, r [rad/s], flap_freq [Hz], crank_phase [cycles],
          servo positions and rates [rad, rad/s]]

The quaternion is perturbed on its manifold (3 parameters instead of 4 components; Markley
& Crassidis, *Fundamentals of Spacecraft Attitude Determination and Control*, 2014, §6.2;
Solà, Deray & Atchuthan 2018, "A micro Lie theory", arXiv:1812.01537). The attitude rows are
the exact linearization of the error kinematics, δθ̇ = δω − ω̄ × δθ (Markley & Crassidis
eq. 6.60 for the body-frame error); every other row of A(t) and all of B(t) are central
differences of the compiled right-hand side :func:`ornithopter.sim.flight.flight_rhs_k`
at perturbed states x = retract(x̄(t), ±h e_j).

Outputs (C, D): ideal IMU gyro (3) [rad/s] and specific force at the IMU location (3)
[m/s²] (misalignment applied; no noise, bias or filter), airspeed [m/s], α, β [rad], roll
and pitch φ, θ [rad] — central differences of the output map.

Expected neutral Floquet multipliers (μ = 1, :func:`neutral_directions`): north and east
position; heading (a rotation of the whole orbit about the vertical, δθ = C_bn e_z, which
feeds position: a Jordan chain); altitude where the density is frozen
(``FlightModel(density=...)``); the phase direction along the orbit (the orbit's tangent
ẋ̄(0), the autonomous system's neutral direction).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ornithopter.errors import ModelError
from ornithopter.linear.ltp import LTPModel
from ornithopter.linear.periodic_trim import PeriodicTrim
from ornithopter.rotations import quat_from_rotvec, quat_multiply, quat_to_dcm
from ornithopter.sim.flight import FlightModel, flight_rhs_k, rk4_k

__all__ = [
    "OUTPUT_NAMES",
    "linearize",
    "neutral_directions",
    "reduced_state_names",
    "retract",
]

#: Outputs of the LTP model (rows of C, D).
OUTPUT_NAMES = ("gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z", "airspeed", "alpha",
                "beta", "phi", "theta")

_G0 = 9.80665


@njit(cache=True)
def _rhs_batch_k(t, X, U, P):
    """flight_rhs_k at each row of X (inputs U, times t)."""
    out = np.empty_like(X)
    for k in range(X.shape[0]):
        out[k] = flight_rhs_k(t[k], X[k], U[k], P)
    return out


def warm() -> None:
    """Compile the batch RHS kernel."""
    model = FlightModel()
    x = model.initial_state()
    _rhs_batch_k(np.zeros(1), x[None, :].copy(), np.array([[0.5, 0.0, 0.0]]), model.params)


def reduced_state_names(model: FlightModel) -> tuple[str, ...]:
    """Names of the reduced (error) state of :func:`linearize` (module docstring)."""
    return ("x", "y", "z", "att_x", "att_y", "att_z", *model.state_names[7:])


def retract(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    """Full state(s) x ⊞ δx: positions and the rest added, q ⊗ exp(δθ / 2) for the attitude.

    Parameters
    ----------
    x : (..., n_x)
        Full states.
    dx : (..., n_x - 1)
        Reduced perturbations (module docstring).

    Returns
    -------
    (..., n_x)
    """
    x = np.asarray(x, float)
    dx = np.asarray(dx, float)
    shape = np.broadcast_shapes(x.shape[:-1], dx.shape[:-1])
    x = np.broadcast_to(x, (*shape, x.shape[-1]))
    dx = np.broadcast_to(dx, (*shape, dx.shape[-1]))
    out = np.empty((*shape, x.shape[-1]))
    out[..., 0:3] = x[..., 0:3] + dx[..., 0:3]
    out[..., 3:7] = quat_multiply(x[..., 3:7], quat_from_rotvec(dx[..., 3:6]))
    out[..., 7:] = x[..., 7:] + dx[..., 6:]
    return out


def _reduced_rate(x: np.ndarray, xdot: np.ndarray) -> np.ndarray:
    """The orbit tangent in reduced coordinates (position and rest from xdot, attitude ω)."""
    v = np.empty(x.shape[-1] - 1)
    v[0:3] = xdot[0:3]
    v[3:6] = x[10:13]
    v[6:] = xdot[7:]
    return v


def _imu(model: FlightModel):
    from ornithopter.sensors import ImuSpec, _rotvec_dcm

    imu = next((s for s in model.sensors if isinstance(s, ImuSpec)), None)
    if imu is None:
        return np.zeros(3), np.eye(3), np.eye(3)
    # y = C_mis x, the convention of ornithopter.sensors.apply_channel
    Rg = _rotvec_dcm(np.asarray(imu.gyro.misalignment, float))
    Ra = _rotvec_dcm(np.asarray(imu.accel.misalignment, float))
    return np.asarray(imu.location, float), Rg, Ra


def _outputs(X: np.ndarray, Xd: np.ndarray, imu) -> np.ndarray:
    """Output map y(x, x_dot) (OUTPUT_NAMES) for a batch (N, n_x)."""
    r, Rg, Ra = imu
    q = X[:, 3:7] / np.linalg.norm(X[:, 3:7], axis=1, keepdims=True)
    nu, w = X[:, 7:10], X[:, 10:13]
    a = Xd[:, 7:10] + np.cross(w, nu)
    C = quat_to_dcm(q)
    g_b = np.einsum("nji,j->ni", C, np.array([0.0, 0.0, _G0]))
    fs = a + np.cross(Xd[:, 10:13], r) + np.cross(w, np.cross(w, r)) - g_b
    V = np.linalg.norm(nu, axis=1)
    q0, q1, q2, q3 = q.T
    phi = np.arctan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2))
    theta = np.arcsin(np.clip(2 * (q0 * q2 - q3 * q1), -1.0, 1.0))
    return np.column_stack([w @ Rg.T, fs @ Ra.T, V, np.arctan2(nu[:, 2], nu[:, 0]),
                            np.arcsin(np.clip(nu[:, 1] / V, -1.0, 1.0)), phi, theta])


def linearize(model: FlightModel, trim: PeriodicTrim, *, n_t: int | None = None,
              step: float = 1e-5, positions: bool | None = None,
              interpolation: str = "fourier") -> LTPModel:
    """LTP model δẋ = A(t) δx + B(t) δu, δy = C(t) δx + D(t) δu along a periodic trim.

    Parameters
    ----------
    model : FlightModel
        The model the trim was computed for.
    trim : PeriodicTrim
        The orbit (:func:`ornithopter.trim`).
    n_t : int, optional
        Samples per period (default: the trim's ``n_steps``); the orbit is re-integrated
        with n_t RK4 steps per stroke from ``trim.state0``.
    step : float
        Central-difference step h (in the reduced coordinates' units; inputs too).
    positions : bool, optional
        Keep the position states (default True for straight flight; False for a turn, whose
        position rows rotate with the heading and are not periodic).
    interpolation : {"fourier", "cubic"}
        Passed to :class:`~ornithopter.linear.ltp.LTPModel`.

    Returns
    -------
    LTPModel
        ``independent_variable="time"`` (time at frozen period T); state names
        :func:`reduced_state_names` (without x y z when ``positions`` is False); inputs
        ``model.input_names``; outputs :data:`OUTPUT_NAMES`.
    """
    if not isinstance(model, FlightModel):
        raise ModelError(f"model must be a FlightModel, got {type(model).__name__}")
    if not isinstance(trim, PeriodicTrim):
        raise ModelError(f"trim must be a PeriodicTrim, got {type(trim).__name__}")
    if trim.state0.shape != (model.n_x,) or trim.input_names != model.input_names:
        raise ModelError("the trim does not belong to this model (state or input layout)")
    n_t = trim.n_steps if n_t is None else n_t
    if isinstance(n_t, bool) or int(n_t) != n_t or n_t < 8:
        raise ModelError(f"n_t must be an integer >= 8, got {n_t!r}")
    n_t = int(n_t)
    if not (math.isfinite(step) and 0.0 < step < 1e-2):
        raise ModelError(f"step must be in (0, 1e-2), got {step!r}")
    if positions is None:
        positions = trim.turn_rate == 0.0 or abs(trim.turn_rate) < 1e-9
    T = trim.period
    u = trim.u
    P = model.params
    dt = T / n_t
    Xo, ok = rk4_k(np.ascontiguousarray(trim.state0), 0.0, dt, n_t,
                   np.tile(u, (2 * n_t + 1, 1)), P)
    if not ok:
        raise ModelError("the trim orbit diverged on re-integration")
    Xo = Xo[:n_t]
    nx, nu = model.n_x, model.n_u
    n = nx - 1
    t = np.arange(n_t) * dt
    # perturbed batch: n state columns and nu input columns, each +h and -h
    E = np.eye(n) * step
    Xp = retract(Xo[:, None, :], E[None, :, :])        # (n_t, n, nx)
    Xm = retract(Xo[:, None, :], -E[None, :, :])
    Xs = np.concatenate([Xp, Xm, np.repeat(Xo[:, None, :], 2 * nu, axis=1)], axis=1)
    Ub = np.repeat(np.repeat(u[None, None, :], n_t, axis=0), 2 * n + 2 * nu, axis=1).copy()
    for j in range(nu):
        Ub[:, 2 * n + j, j] += step
        Ub[:, 2 * n + nu + j, j] -= step
    N = Xs.shape[1]
    Xf = np.ascontiguousarray(Xs.reshape(-1, nx))
    Uf = np.ascontiguousarray(Ub.reshape(-1, nu))
    tf = np.repeat(t, N)
    Fd = _rhs_batch_k(tf, Xf, Uf, P)
    F = Fd.reshape(n_t, N, nx)
    imu = _imu(model)
    Y = _outputs(Xf, Fd, imu).reshape(n_t, N, len(OUTPUT_NAMES))

    def red(G):  # full-state rates -> reduced rows (attitude rows filled analytically)
        out = np.zeros((*G.shape[:-1], n))
        out[..., 0:3] = G[..., 0:3]
        out[..., 6:] = G[..., 7:]
        return out

    dF_x = (F[:, :n] - F[:, n:2 * n]) / (2 * step)                   # (n_t, n, nx)
    dF_u = (F[:, 2 * n:2 * n + nu] - F[:, 2 * n + nu:]) / (2 * step)  # (n_t, nu, nx)
    A = np.swapaxes(red(dF_x), 1, 2)                                  # (n_t, n, n)
    B = np.swapaxes(red(dF_u), 1, 2)                                  # (n_t, n, nu)
    w = Xo[:, 10:13]
    Sk = np.zeros((n_t, 3, 3))
    Sk[:, 0, 1], Sk[:, 0, 2], Sk[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    Sk[:, 1, 0], Sk[:, 2, 0], Sk[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    A[:, 3:6, :] = 0.0
    A[:, 3:6, 3:6] = -Sk                      # δθ̇ = δω − ω̄ × δθ
    A[:, 3:6, 9:12] = np.eye(3)
    B[:, 3:6, :] = 0.0
    C = np.swapaxes((Y[:, :n] - Y[:, n:2 * n]) / (2 * step), 1, 2)
    D = np.swapaxes((Y[:, 2 * n:2 * n + nu] - Y[:, 2 * n + nu:]) / (2 * step), 1, 2)
    names = reduced_state_names(model)
    keep = np.arange(n) if positions else np.arange(3, n)
    A = A[:, keep][:, :, keep]
    B = B[:, keep]
    C = C[:, :, keep]
    return LTPModel(A, B, T, C, D, state_names=tuple(names[i] for i in keep),
                    input_names=tuple(model.input_names), output_names=OUTPUT_NAMES,
                    independent_variable="time", interpolation=interpolation)


def neutral_directions(model: FlightModel, trim: PeriodicTrim, ltp: LTPModel | None = None
                       ) -> dict[str, np.ndarray]:
    """The expected neutral directions at phase 0 (SPEC §7), for ``floquet(neutral=...)``.

    Parameters
    ----------
    model : FlightModel
    trim : PeriodicTrim
    ltp : LTPModel, optional
        The linearization (its state names decide whether positions are included).

    Returns
    -------
    dict
        name -> direction (n,) in the LTP's reduced state: ``north``, ``east`` (positions
        kept), ``altitude`` (positions kept and the density frozen), ``heading``
        (δθ = C_bn e_z) and ``phase`` (the orbit tangent ẋ̄(0)).
    """
    names = reduced_state_names(model) if ltp is None else tuple(ltp.state_names)
    full = reduced_state_names(model)
    idx = [full.index(s) for s in names]
    n = model.n_x - 1
    x0 = np.asarray(trim.state0, float)
    out: dict[str, np.ndarray] = {}

    def unit(i):
        d = np.zeros(n)
        d[i] = 1.0
        return d

    if "x" in names:
        out["north"] = unit(0)
        out["east"] = unit(1)
        if model.density is not None:
            out["altitude"] = unit(2)
    h = np.zeros(n)
    h[3:6] = quat_to_dcm(x0[3:7]).T @ np.array([0.0, 0.0, 1.0])
    out["heading"] = h
    xd = model.rhs(0.0, x0, trim.u)
    out["phase"] = _reduced_rate(x0, xd)
    return {k: v[idx] for k, v in out.items()}
