"""Actuator models: the flapping drive (motor -> crank -> wing angle) and the tail servos.

All dynamics are written as compiled state-derivative functions for the flight model's
right-hand side (SPEC section 4; Grauer & Hubbard 2013, ch. 5 "actuator models",
identified there as a first-order motor/flapping-frequency response and second-order
servos):

Flapping drive, states (f [Hz], phi [cycles])::

    f_cmd = clip(offset + gain * clip(throttle, 0, 1), f_min, f_max)
    df/dt = (f_cmd - f) / tau,        dphi/dt = f

(first-order lag, e.g. Ogata, "Modern Control Engineering", 5th ed., sec. 5-2). The crank
drives both wings through the waveform of the vehicle's :class:`~ornithopter.vehicle.Stroke`
about the mean dihedral, ``W(phi) = mean + sum_k a_k cos(2 pi k phi) + b_k sin(2 pi k phi)``
(a_1 = amplitude, b_1 = 0; stroke phase = phi mod 1, 0 at the top of the stroke), so by
the chain rule::

    theta = W(phi),  theta_dot = W'(phi) f,  theta_ddot = W''(phi) f^2 + W'(phi) df/dt.

Servo, states (x [rad], v [rad/s])::

    u_c = clip(u, lo, hi)
    dx/dt = sat(v, rate_limit)        (0 when at a stop and moving outward)
    dv/dt = wn^2 (u_c - x) - 2 zeta wn v

which is the standard second-order servo ``x'' + 2 zeta wn x' + wn^2 x = wn^2 u``
(Ogata sec. 5-3) while neither limit is active; under rate saturation the position moves
at the rate limit while v relaxes (no wind-up beyond ``wn (u_c - x) / (2 zeta)``). The
joint acceleration handed to the prescribed multibody dynamics is dv/dt when unsaturated
and 0 otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ornithopter.aero._params import ParamReader
from ornithopter.errors import ModelError, VehicleError
from ornithopter.vehicle.model import Stroke, Vehicle

__all__ = [
    "ACTUATOR_KINDS",
    "ActuatorModel",
    "FlappingDrive",
    "Servo",
    "actuator_rhs_k",
    "crank_wing_k",
    "drive_derivative_k",
    "servo_derivative_k",
    "validate_actuators",
    "warm",
]

ACTUATOR_KINDS = ("flapping_drive", "servo")


# Hot kernels of the flight RHS: no Python division checks (divisors are validated or
# guarded), FMA contraction and reciprocal multiplication allowed, NaN/inf semantics kept.
_OPTS = {"cache": True, "error_model": "numpy", "fastmath": {"contract", "arcp", "nsz"}}

@njit(inline="always", **_OPTS)
def drive_derivative_k(par: np.ndarray, f: float, throttle: float) -> tuple[float, float]:
    """(df/dt [Hz/s], dphi/dt [cycles/s]) at frequency ``f`` [Hz] and ``throttle`` [0-1].

    ``par`` = (gain, offset, tau, f_min, f_max).
    """
    th = min(max(throttle, 0.0), 1.0)
    fc = min(max(par[1] + par[0] * th, par[3]), par[4])
    return (fc - f) / par[2], f


@njit(inline="always", **_OPTS)
def crank_wing_k(phi: float, f: float, fdot: float, mean: float, a: np.ndarray,
                 b: np.ndarray) -> tuple[float, float, float]:
    """Wing angle [rad], rate [rad/s], acceleration [rad/s^2] from the crank phase.

    ``phi`` crank phase [cycles], ``f`` frequency [Hz], ``fdot`` its rate [Hz/s], ``mean``
    mean dihedral [rad]; ``a[k], b[k]`` (k = 1..K; index 0 unused) the waveform's Fourier
    coefficients [rad].
    """
    th = mean
    d1 = 0.0
    d2 = 0.0
    for k in range(1, a.shape[0]):
        w = 2.0 * math.pi * k
        c = math.cos(w * phi)
        s = math.sin(w * phi)
        th += a[k] * c + b[k] * s
        d1 += w * (-a[k] * s + b[k] * c)
        d2 -= w * w * (a[k] * c + b[k] * s)
    return th, d1 * f, d2 * f * f + d1 * fdot


@njit(inline="always", **_OPTS)
def servo_derivative_k(par: np.ndarray, x: float, v: float,
                       u: float) -> tuple[float, float, float]:
    """Servo (dx/dt, dv/dt, joint acceleration) at state (``x`` [rad], ``v`` [rad/s]) and
    command ``u`` [rad]; ``par`` = (wn, zeta, rate_limit, lo, hi)."""
    wn, zeta, rl, lo, hi = par[0], par[1], par[2], par[3], par[4]
    uc = min(max(u, lo), hi)
    rate = min(max(v, -rl), rl)
    saturated = abs(v) >= rl
    if (x >= hi and rate > 0.0) or (x <= lo and rate < 0.0):
        rate = 0.0
        saturated = True
    vdot = wn * wn * (uc - x) - 2.0 * zeta * wn * v
    return rate, vdot, 0.0 if saturated else vdot


@njit(cache=True)
def actuator_rhs_k(drive_par: np.ndarray, mean: float, a: np.ndarray, b: np.ndarray,
                   servo_par: np.ndarray, state: np.ndarray, throttle: float,
                   servo_u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All actuators at once.

    Parameters
    ----------
    drive_par : (5,)
        Drive parameters (:attr:`FlappingDrive.params`).
    mean, a, b
        Wing waveform (:func:`crank_wing_k`).
    servo_par : (n_s, 5)
        Servo parameters (:attr:`Servo.params`).
    state : (2 + 2 n_s,)
        [f, phi, x_1, v_1, ..., x_n, v_n] (see :attr:`ActuatorModel.state_names`).
    throttle : float
        Throttle [0-1] (clipped).
    servo_u : (n_s,)
        Servo commands [rad].

    Returns
    -------
    state_dot : (2 + 2 n_s,)
    wing : (3,)
        Wing angle, rate, acceleration (both wings) [rad, rad/s, rad/s^2].
    servo : (n_s, 3)
        Each servo's joint angle, rate and acceleration.
    """
    n_s = servo_par.shape[0]
    out = np.zeros(2 + 2 * n_s)
    fdot, phidot = drive_derivative_k(drive_par, state[0], throttle)
    out[0] = fdot
    out[1] = phidot
    wing = np.empty(3)
    wing[0], wing[1], wing[2] = crank_wing_k(state[1], state[0], fdot, mean, a, b)
    servo = np.empty((n_s, 3))
    for i in range(n_s):
        x = state[2 + 2 * i]
        v = state[3 + 2 * i]
        xd, vd, acc = servo_derivative_k(servo_par[i], x, v, servo_u[i])
        out[2 + 2 * i] = xd
        out[3 + 2 * i] = vd
        servo[i, 0] = x
        servo[i, 1] = xd
        servo[i, 2] = acc
    return out, wing, servo


@dataclass(frozen=True)
class FlappingDrive:
    """Motor and crank: throttle -> flapping frequency (first-order lag) -> wing angle.

    Attributes
    ----------
    name : str
    gain : float
        Frequency per unit throttle [Hz].
    offset : float
        Frequency at zero throttle before limiting [Hz].
    time_constant : float
        Lag ``tau`` [s].
    min_frequency, max_frequency : float
        Limits of the commanded frequency [Hz].
    """

    name: str
    gain: float
    offset: float
    time_constant: float
    min_frequency: float
    max_frequency: float

    @property
    def params(self) -> np.ndarray:
        """Packed (gain, offset, tau, f_min, f_max) for the kernels."""
        return np.array([self.gain, self.offset, self.time_constant, self.min_frequency,
                         self.max_frequency])

    def frequency_command(self, throttle: float) -> float:
        """Steady flapping frequency [Hz] at ``throttle`` [0-1]."""
        th = min(max(float(throttle), 0.0), 1.0)
        return min(max(self.offset + self.gain * th, self.min_frequency), self.max_frequency)

    def throttle_for(self, frequency: float) -> float:
        """Throttle [0-1] whose steady frequency is ``frequency`` [Hz] (ModelError if none)."""
        if self.gain <= 0:
            raise ModelError("drive gain must be positive to invert it")
        th = (float(frequency) - self.offset) / self.gain
        if not (0.0 <= th <= 1.0) or not (self.min_frequency <= frequency <= self.max_frequency):
            raise ModelError(f"frequency {frequency} Hz is outside the drive's range")
        return th


@dataclass(frozen=True)
class Servo:
    """A second-order tail servo with rate and position limits.

    Attributes
    ----------
    name : str
    joint : int
        Index into theta of the joint it drives.
    role : str
        That joint's role (e.g. "tail_pitch").
    input : str
        Name of the command channel (e.g. "elevator").
    natural_frequency : float
        ``wn`` [rad/s].
    damping_ratio : float
        ``zeta`` [-].
    rate_limit : float
        [rad/s].
    position_limits : tuple of float
        (lo, hi) [rad].
    """

    name: str
    joint: int
    role: str
    input: str
    natural_frequency: float
    damping_ratio: float
    rate_limit: float
    position_limits: tuple[float, float]

    @property
    def params(self) -> np.ndarray:
        """Packed (wn, zeta, rate_limit, lo, hi) for the kernels."""
        return np.array([self.natural_frequency, self.damping_ratio, self.rate_limit,
                         *self.position_limits])


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class ActuatorModel:
    """The vehicle's flapping drive and servos, with packed parameters for the kernels.

    Attributes
    ----------
    drive : FlappingDrive
    servos : tuple of Servo
    drive_params : (5,)
        Packed drive parameters for the kernels.
    servo_params : (n_s, 5)
        Packed servo parameters for the kernels.
    mean : float
        Mean dihedral of the wing waveform [rad].
    wave_a, wave_b : (K + 1,)
        Fourier coefficients of the waveform [rad] (index 0 unused).
    """

    drive: FlappingDrive
    servos: tuple[Servo, ...]
    drive_params: np.ndarray
    servo_params: np.ndarray
    mean: float
    wave_a: np.ndarray
    wave_b: np.ndarray

    @property
    def n_states(self) -> int:
        """2 + 2 n_servos."""
        return 2 + 2 * len(self.servos)

    @property
    def state_names(self) -> tuple[str, ...]:
        """("flap_freq", "crank_phase", "<servo>_pos", "<servo>_rate", ...)."""
        names = ["flap_freq", "crank_phase"]
        for s in self.servos:
            names += [f"{s.name}_pos", f"{s.name}_rate"]
        return tuple(names)

    def steady_state(self, *, throttle: float, servo_u=None, phase: float = 0.0) -> np.ndarray:
        """State at rest at ``throttle`` [0-1], servo commands ``servo_u`` [rad] and crank
        ``phase`` [cycles]."""
        u = np.zeros(len(self.servos)) if servo_u is None else np.asarray(servo_u, float)
        if u.shape != (len(self.servos),):
            raise ModelError(f"servo_u must have shape ({len(self.servos)},)")
        x = np.zeros(self.n_states)
        x[0] = self.drive.frequency_command(throttle)
        x[1] = float(phase)
        for i, s in enumerate(self.servos):
            x[2 + 2 * i] = min(max(u[i], s.position_limits[0]), s.position_limits[1])
        return x

    def derivatives(self, state, *, throttle: float, servo_u=None):
        """Validated wrapper of :func:`actuator_rhs_k`: ``state`` (n_states,), ``throttle``
        [0-1], ``servo_u`` (n_servos,) [rad]; returns the same triple."""
        x = np.ascontiguousarray(state, dtype=float)
        if x.shape != (self.n_states,) or not np.all(np.isfinite(x)):
            raise ModelError(f"state must be finite with shape ({self.n_states},)")
        u = np.zeros(len(self.servos)) if servo_u is None else np.asarray(servo_u, float)
        if u.shape != (len(self.servos),):
            raise ModelError(f"servo_u must have shape ({len(self.servos)},)")
        return actuator_rhs_k(self.drive_params, self.mean, self.wave_a, self.wave_b,
                              self.servo_params, x, float(throttle), np.ascontiguousarray(u))


def waveform_coefficients(stroke: Stroke) -> tuple[float, np.ndarray, np.ndarray]:
    """(mean, a, b) of a Stroke, in the layout of :func:`crank_wing_k`."""
    k = 1 + len(stroke.harmonics)
    a = np.zeros(k + 1)
    b = np.zeros(k + 1)
    a[1] = stroke.amplitude
    for i, (ak, bk) in enumerate(stroke.harmonics, start=2):
        a[i], b[i] = ak, bk
    return float(stroke.mean), a, b


def validate_actuators(vehicle: Vehicle) -> ActuatorModel:
    """Validate the vehicle's ``[[actuators]]`` and build the :class:`ActuatorModel`.

    Kinds: ``flapping_drive`` (exactly one: ``gain`` [Hz], ``offset`` [Hz] (0),
    ``time_constant`` [s], ``min_frequency`` (0), ``max_frequency`` [Hz]) and ``servo``
    (``joint`` = a joint role, ``input`` = command channel name, ``natural_frequency``
    [rad/s], ``damping_ratio``, ``rate_limit`` [rad/s], ``position_limits`` [rad]
    (default: the joint's limits)).

    Raises
    ------
    VehicleError
        Naming the file and field, e.g. ``actuators[1].damping_ratio``.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle whose ``actuators`` are checked.
    """
    src = vehicle.source or None
    drive = None
    servos = []
    roles = {b.joint.role: i for i, b in enumerate(vehicle.bodies[1:]) if b.joint and b.joint.role}
    for i, act in enumerate(vehicle.actuators):
        rd = ParamReader({k: v for k, v in act.params.items() if k not in ("name", "kind")},
                         file=src, prefix=f"actuators[{i}]")
        if act.kind == "flapping_drive":
            if drive is not None:
                raise rd.fail("kind", "only one flapping_drive is allowed")
            gain = rd.float("gain", lo=0.0, lo_open=True)
            offset = rd.float("offset", 0.0)
            tau = rd.float("time_constant", lo=0.0, lo_open=True)
            fmin = rd.float("min_frequency", 0.0, lo=0.0)
            fmax = rd.float("max_frequency", lo=0.0, lo_open=True)
            if fmax <= fmin:
                raise rd.fail("max_frequency", "must exceed min_frequency")
            rd.finish()
            drive = FlappingDrive(act.name, gain, offset, tau, fmin, fmax)
        elif act.kind == "servo":
            role = rd.str("joint")
            if role not in roles:
                raise rd.fail("joint", f"no joint with role {role!r} (have: "
                                       f"{', '.join(roles)})")
            j = roles[role]
            joint = vehicle.bodies[j + 1].joint
            inp = rd.str("input")
            wn = rd.float("natural_frequency", lo=0.0, lo_open=True)
            zeta = rd.float("damping_ratio", lo=0.0, lo_open=True)
            rl = rd.float("rate_limit", lo=0.0, lo_open=True)
            default = joint.limits if joint.limits is not None else (-math.pi, math.pi)
            lim = rd.array("position_limits", (2,), default)
            if lim[1] <= lim[0]:
                raise rd.fail("position_limits", "must be (lower, upper) with lower < upper")
            rd.finish()
            servos.append(Servo(act.name, j, role, inp, wn, zeta, rl,
                                (float(lim[0]), float(lim[1]))))
        else:
            raise VehicleError(f"unknown actuator kind {act.kind!r} (known: "
                               f"{', '.join(ACTUATOR_KINDS)})", file=src,
                               field=f"actuators[{i}].kind")
    if drive is None:
        raise VehicleError("a flapping_drive actuator is required", file=src, field="actuators")
    mean, a, b = waveform_coefficients(vehicle.stroke)
    sp = np.array([s.params for s in servos]).reshape(len(servos), 5)
    return ActuatorModel(drive, tuple(servos), _ro(drive.params), _ro(sp), mean, _ro(a), _ro(b))


def warm() -> None:
    """Compile the actuator kernels."""
    dp = np.array([6.0, 0.0, 0.1, 0.0, 6.0])
    a = np.array([0.0, 0.5])
    sp = np.array([[40.0, 0.7, 5.0, -0.5, 0.5]])
    for arr in (lambda z: z, _ro):
        actuator_rhs_k(arr(dp), 0.1, arr(a), arr(a * 0), arr(sp), np.zeros(4), 0.5,
                       np.zeros(1))
