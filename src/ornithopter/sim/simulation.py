"""``simulate``: fly a FlightModel and return a FlightLog (true states, sensors, loads).

Integration: the compiled fixed-step classical RK4 (:func:`ornithopter.sim.flight.rk4_k`,
default) or, for reference, SciPy's adaptive ``solve_ivp`` (DOP853) on the same compiled
right-hand side. Inputs, wind and turbulence are tables evaluated outside the RHS; sensors
are applied to the finished trajectory (:func:`ornithopter.sensors.measure`), so the
integrator keeps its order.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ornithopter.aero.wind import WindField
from ornithopter.errors import ModelError
from ornithopter.log import FlightLog
from ornithopter.rotations import quat_normalize, quat_to_euler
from ornithopter.sensors import measure
from ornithopter.sim.flight import AUX_NAMES, N_BASE, FlightModel, flight_rhs_k, outputs_k, rk4_k

__all__ = ["simulate"]

InputSpec = float | np.ndarray | Callable[[np.ndarray], np.ndarray]


def _input_table(model: FlightModel, t_half: np.ndarray, controls: Any, inputs: Any,
                 n_steps: int) -> np.ndarray:
    """Inputs on the half-step grid (2 n_steps + 1, n_u)."""
    names = model.input_names
    base = np.zeros(model.n_u)
    base[0] = model.throttle_for_frequency(model.vehicle.stroke.frequency)
    if controls is not None:
        if isinstance(controls, Mapping):
            for k, val in controls.items():
                if k not in names:
                    raise ModelError(f"unknown control {k!r} (inputs are {', '.join(names)})")
                base[names.index(k)] = float(val)
        else:
            arr = np.asarray(controls, dtype=float)
            if arr.shape != (model.n_u,):
                raise ModelError(f"controls must be a mapping or shape ({model.n_u},)")
            base = arr.copy()
    if not np.all(np.isfinite(base)):
        raise ModelError("controls must be finite")
    U = np.tile(base, (t_half.size, 1))
    if inputs is None:
        return U
    if isinstance(inputs, (str, Path)):
        from ornithopter.data import read_log

        inputs = read_log(inputs)
    if isinstance(inputs, FlightLog):
        found = [k for k in names if k in inputs]
        if not found:
            raise ModelError(f"the input log has none of the input channels {', '.join(names)}")
        for k in found:
            y = inputs[k]
            ok = np.isfinite(y)
            if ok.sum() < 1:
                raise ModelError(f"input channel {k!r} has no samples")
            U[:, names.index(k)] = np.interp(t_half, inputs.t[ok], y[ok])
        return U
    if not isinstance(inputs, Mapping):
        raise ModelError("inputs must be a mapping name -> signal, a FlightLog or a log file")
    for k, sig in inputs.items():
        if k not in names:
            raise ModelError(f"unknown input {k!r} (inputs are {', '.join(names)})")
        j = names.index(k)
        if callable(sig):
            y = np.asarray(sig(t_half), dtype=float)
            if y.shape != t_half.shape:
                raise ModelError(f"input {k!r}: the callable returned shape {y.shape}, "
                                 f"expected {t_half.shape}")
        else:
            arr = np.asarray(sig, dtype=float)
            if arr.ndim == 0:
                y = np.full(t_half.shape, float(arr))
            elif arr.ndim == 1 and arr.size == n_steps + 1:
                # on the integration grid: midpoints by linear interpolation
                y = np.interp(t_half, t_half[::2], arr)
            elif arr.ndim == 2 and arr.shape[1] == 2:
                y = np.interp(t_half, arr[:, 0], arr[:, 1])
            else:
                raise ModelError(f"input {k!r}: give a callable, a scalar, an array on the "
                                 f"integration grid ({n_steps + 1},) or (m, 2) [t, value] rows")
        if not np.all(np.isfinite(y)):
            raise ModelError(f"input {k!r} is not finite")
        U[:, j] += y
    return U


def simulate(model: FlightModel, duration: float, inputs: Any = None, *,
             controls: Any = None, x0: np.ndarray | None = None, dt: float = 1e-3,
             wind: WindField | None = None, seed: int | np.random.Generator = 0,
             sensors: bool = True, method: str = "rk4", rtol: float = 1e-9,
             atol: float = 1e-11, t0: float = 0.0,
             progress: Callable[[float], None] | None = None) -> FlightLog:
    """Simulate a flight of ``model`` and return its log.

    Parameters
    ----------
    model : FlightModel
        The flight model.
    duration : float
        Flight time [s].
    inputs : mapping, FlightLog or path, optional
        Input *perturbations* added to ``controls``: a mapping input name -> callable of
        t [s] (e.g. a designed :class:`~ornithopter.sim.inputs.Multisine`), scalar, array on
        the integration grid, or (m, 2) rows of (t, value). A FlightLog or a log file instead
        gives *absolute* commands for the input channels it has (interpolated).
    controls : mapping or (n_u,), optional
        Constant baseline controls (throttle [0-1], servo commands [rad]); default: the
        throttle of the vehicle's stroke frequency, servos at 0.
    x0 : (n_x,), optional
        Initial state; default ``model.initial_state()``.
    dt : float
        Integration step [s] (also the log's sample period for the true states); each
        sensor's sample period must be a multiple of it.
    wind : WindField, optional
        Wind, gusts and turbulence (:mod:`ornithopter.aero.wind`); default still air.
    seed : int or numpy.random.Generator
        Seed of the sensor noise.
    sensors : bool
        Apply the vehicle's sensors (channels gyro_*, acc_*, mag_*, wing_angle_meas at
        their own rates; NaN between samples).
    method : {"rk4", "dop853"}
        Compiled fixed-step RK4, or SciPy's adaptive DOP853 (reference; slow).
    rtol, atol : float
        Tolerances of the DOP853 reference.
    t0 : float
        Start time [s].
    progress : callable, optional
        Called with the fraction done (0-1] after each simulated second (RK4 only).

    Returns
    -------
    FlightLog
        True states, Euler angles, air data, wing and tail angles, flapping frequency and
        stroke phase, inputs, aerodynamic generalized forces on the fuselage rows, joint
        torques, and the sensor channels.

    Raises
    ------
    ModelError
        On bad arguments, or when the state diverges (non-finite) during the flight.
    """
    if not isinstance(model, FlightModel):
        raise ModelError(f"model must be a FlightModel, got {type(model).__name__}")
    if not (np.isfinite(duration) and duration > 0):
        raise ModelError(f"duration must be positive, got {duration!r}")
    if not (np.isfinite(dt) and 0 < dt <= duration):
        raise ModelError(f"dt must be positive and at most the duration, got {dt!r}")
    if method not in ("rk4", "dop853"):
        raise ModelError(f"method must be 'rk4' or 'dop853', got {method!r}")
    n_steps = round(duration / dt)
    if abs(n_steps * dt - duration) > 1e-9 * max(1.0, duration):
        raise ModelError(f"duration {duration} s is not a whole number of steps of {dt} s")
    t_half = t0 + 0.5 * dt * np.arange(2 * n_steps + 1)
    t = t_half[::2].copy()
    U = _input_table(model, t_half, controls, inputs, n_steps)
    if x0 is None:
        x0 = model.initial_state()
    xa = np.ascontiguousarray(x0, dtype=float).copy()
    if xa.shape != (model.n_x,) or not np.all(np.isfinite(xa)):
        raise ModelError(f"x0 must be finite with shape ({model.n_x},)")
    xa[3:7] = quat_normalize(xa[3:7])
    P = model.params_with_wind(wind)
    if method == "rk4":
        X = _rk4_chunked(xa, t, dt, n_steps, U, P, progress)
    else:
        X = _dop853(xa, t, t_half, U, P, rtol=rtol, atol=atol)
    Ug = U[::2]
    aux = outputs_k(t, X, Ug, P)
    return _make_log(model, t, X, Ug, aux, P, wind, seed=seed, sensors=sensors,
                     meta={"vehicle": model.vehicle.name, "seed": seed if isinstance(seed, int)
                           else None, "dt": dt, "method": method})


def _rk4_chunked(x0, t, dt, n_steps, U, P, progress):
    """RK4 in chunks of about one second of flight (for progress reports)."""
    chunk = n_steps if progress is None else max(1, round(1.0 / dt))
    X = np.empty((n_steps + 1, x0.size))
    X[0] = x0
    k = 0
    while k < n_steps:
        m = min(chunk, n_steps - k)
        # contiguous copies: one compiled signature for every call (warmed in make warm)
        Xc, ok = rk4_k(np.ascontiguousarray(X[k]), float(t[k]), float(dt), m,
                       np.ascontiguousarray(U[2 * k: 2 * (k + m) + 1]), P)
        if not ok:
            bad = int(np.argmax(~np.all(np.isfinite(Xc), axis=1)))
            raise ModelError(f"the simulation diverged (non-finite state) at "
                             f"t = {t[k + bad]:.4f} s")
        X[k + 1: k + m + 1] = Xc[1:]
        k += m
        if progress is not None:
            progress(k / n_steps)
    return X


def _dop853(x0, t, t_half, U, P, *, rtol, atol):
    from scipy.integrate import solve_ivp

    def fun(tt, x):
        # inputs held by linear interpolation of the half-step table
        uu = np.array([np.interp(tt, t_half, U[:, j]) for j in range(U.shape[1])])
        return flight_rhs_k(float(tt), np.ascontiguousarray(x), uu, P)

    sol = solve_ivp(fun, (t[0], t[-1]), x0, method="DOP853", t_eval=t, rtol=rtol, atol=atol)
    if not sol.success or sol.y.shape[1] != t.size:
        raise ModelError(f"solve_ivp failed: {sol.message}")
    X = sol.y.T.copy()
    X[:, 3:7] = quat_normalize(X[:, 3:7])
    return X


def _make_log(model: FlightModel, t, X, U, aux, P, wind, *, seed, sensors, meta) -> FlightLog:
    ch: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    frames: dict[str, str] = {}
    for i, name in enumerate(("x", "y", "z")):
        ch[name] = X[:, i]
    q = quat_normalize(X[:, 3:7])
    for i in range(4):
        ch[f"q{i}"] = q[:, i]
    eul = quat_to_euler(q)
    ch["phi"], ch["theta"], ch["psi"] = eul[:, 0], eul[:, 1], np.unwrap(eul[:, 2])
    for i, name in enumerate(("u", "v", "w", "p", "q", "r")):
        ch[name] = X[:, 7 + i]
    # air data of the reference point
    wind_ned = np.zeros((t.size, 3)) if wind is None else wind.at(t)
    from ornithopter.rotations import quat_to_dcm

    C = quat_to_dcm(q)
    rel = X[:, 7:10] - np.einsum("nji,nj->ni", C, wind_ned)
    V = np.linalg.norm(rel, axis=1)
    ch["airspeed"] = V
    ch["alpha"] = np.arctan2(rel[:, 2], rel[:, 0])
    ch["beta"] = np.arcsin(np.clip(rel[:, 1] / np.maximum(V, 1e-12), -1.0, 1.0))
    # actuators and joints
    act = X[:, N_BASE:]
    ch["flap_freq"] = act[:, 0]
    ch["stroke_phase"] = act[:, 1] - np.floor(act[:, 1])
    ch["crank_phase"] = act[:, 1]
    units["crank_phase"] = "1"
    wa = aux[:, AUX_NAMES.index("wing_angle")]
    ch["wing_angle"] = wa
    ch["wing_angle_right"] = wa
    ch["wing_angle_left"] = wa
    ch["wing_rate"] = aux[:, AUX_NAMES.index("wing_rate")]
    units["wing_rate"] = "rad/s"
    for i, name in enumerate(model.input_names):
        ch[name] = U[:, i]
        if name not in ("throttle", "elevator", "rudder"):
            units[name] = "rad"
    for i, _s in enumerate(model.actuators.servos):
        name = model.servo_joint_channel(i)
        ch[name] = act[:, 2 + 2 * i]
        if name not in ("tail_pitch", "tail_roll"):
            units[name] = "rad"
    # accelerations and loads
    for i, name in enumerate(("udot", "vdot", "wdot", "pdot", "qdot", "rdot")):
        ch[name] = aux[:, i]
        units[name] = "m/s^2" if i < 3 else "rad/s^2"
        frames[name] = "body"
    for i, name in enumerate(("aero_fx", "aero_fy", "aero_fz", "aero_mx", "aero_my", "aero_mz")):
        ch[name] = aux[:, 6 + i]
        units[name] = "N" if i < 3 else "N*m"
        frames[name] = "body"
    ch["rho"] = aux[:, AUX_NAMES.index("rho")]
    units["rho"] = "kg/m^3"
    for k, jn in enumerate(model.joint_names):
        ch[f"tau_{jn}"] = aux[:, len(AUX_NAMES) + k]
        units[f"tau_{jn}"] = "N*m"
    if sensors and model.sensors:
        omega = X[:, 10:13]
        accel = aux[:, 0:3] + np.cross(omega, X[:, 7:10])
        rd = measure(model.sensors, t=t, quat=q, omega=omega, omega_dot=aux[:, 3:6],
                     accel=accel, wing_angle_right=wa, wing_angle_left=wa, seed=seed)
        dt = float(t[1] - t[0])
        for sc in rd.sensors.values():
            idx = np.rint((sc.t - t[0]) / dt).astype(np.int64)
            if np.any(np.abs(t[0] + idx * dt - sc.t) > 1e-6 * dt) or np.any(idx >= t.size):
                raise ModelError(f"sensor sample times ({sc.names[0]}) do not fall on the "
                                 f"integration grid: choose dt so that every sensor period "
                                 f"is a multiple of it (dt = {dt})")
            for j, name in enumerate(sc.names):
                col = np.full(t.size, np.nan)
                col[idx] = sc.values[:, j]
                ch[name] = col
                units.setdefault(name, sc.unit)
    units = {k: v for k, v in units.items() if k in ch}
    return FlightLog(t, ch, units=_fill_units(ch, units), frames=frames, meta=meta)


def _fill_units(ch: Mapping[str, np.ndarray], units: dict[str, str]) -> dict[str, str]:
    from ornithopter.log import CHANNELS

    out = dict(units)
    for k in ch:
        if k not in out and k not in CHANNELS:
            raise ModelError(f"internal: channel {k!r} has no unit")
    return out
