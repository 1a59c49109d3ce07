"""Closed-loop flight: a sampled (avionics-rate) state-feedback controller on the nonlinear
flight model, flying about a periodic trim orbit.

The loop (Franklin, Powell & Workman, *Digital Control of Dynamic Systems*, 3rd ed., 1998,
§4.3 sampled systems with a zero-order hold and computation delay; SPEC §7):

1. at each sample t_k = k h (h = T / K, K samples per stroke of the trim period T) the
   controller reads the state and the stroke phase s_k (the vehicle's crank phase, what a
   wing-angle sensor gives) and forms the deviation δx_k = x_k ⊟ x̄(s_k) from the orbit
   point at the *same stroke phase* (reduced coordinates: the attitude error is the
   body-axis rotation vector of q̄⁻¹ ⊗ q, as in :mod:`ornithopter.linear.linearization`);
   optionally white measurement noise is added;
2. optionally the deviation is stroke-filtered: the moving average of the last W samples
   (one stroke when W = K), which removes the stroke-periodic ripple from the feedback
   (during the first W − 1 samples the average is over the samples taken so far);
3. the command deviation δu_k = −G_j [x̃_k; δu_{k−1}] is computed with the gain of phase
   index j = round(s_k K) mod K (one gain for an LTI design); the columns of δu_{k−1} exist
   only for delay-aware designs;
4. the command u_k = clip(ū + δu_k) (throttle in [0, 1], servo commands in their position
   limits) is applied from t_k + τ to t_{k+1} + τ (zero-order hold after the computation
   delay τ; the previous command is held until then);
5. between switching instants the model is integrated with the compiled fixed-step RK4
   (:func:`ornithopter.sim.flight.rk4_k`), one call per constant-input interval, so each
   discontinuity of the input falls on a step boundary and RK4 keeps its order.

Output feedback (:class:`OutputFeedback`, the periodic LQG of
:func:`ornithopter.control.design.design` ``kind="periodic_lqg"``): in step 1 the controller
does not see the state. It reads the avionics at t_k (:data:`AVIONICS_CHANNELS`: the IMU's
gyro and accelerometer at its lever arm, the magnetometer; the vehicle carries no air-data
probe), each channel with the white noise, fixed bias and seeded turn-on bias of the
vehicle's sensor models (:mod:`ornithopter.sensors`), subtracts the orbit's noise-free
outputs at the same stroke phase, and a stroke-synchronous periodic Kalman filter
(:func:`ornithopter.control.estimation.periodic_kalman`) turns δy_k into the estimate
ẑ_{k|k} that replaces δx_k in step 3; after step 4 the filter predicts ẑ_{k+1|k} with the
command actually applied (after saturation). The measured specific force uses the input in
force at t_k (the previous command): the sample precedes the new command.

The whole sampled loop is compiled (:func:`_loop_k`): per sample the controller
arithmetic (reference point, attitude error, measurement and filter, gain, saturation;
:func:`_control_k`) and the RK4 calls of the two constant-input pieces.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from ornithopter.aero.wind import WindField
from ornithopter.errors import ModelError
from ornithopter.log import FlightLog
from ornithopter.rotations import (
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_to_rotvec,
)
from ornithopter.sim.flight import (
    N_BASE,
    FlightModel,
    _dcm_nb,
    flight_rhs_k,
    outputs_k,
    rk4_k,
)
from ornithopter.sim.simulation import _make_log

__all__ = ["AVIONICS_CHANNELS", "Avionics", "ClosedLoopResult", "OutputFeedback",
           "SampledFeedback", "avionics", "avionics_outputs", "reduced_names",
           "simulate_closed_loop"]

#: Measured channels available to an output-feedback controller: gyro [rad/s], specific
#: force at the IMU [m/s²], magnetometer [µT] (body axes, misalignment applied).
AVIONICS_CHANNELS = ("gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z",
                     "mag_x", "mag_y", "mag_z")
_G0 = 9.80665
_TESLA_TO_UT = 1e6


def reduced_names(model: FlightModel) -> tuple[str, ...]:
    """Names of the reduced (error) state: x y z, att_x att_y att_z, then the states from u."""
    return ("x", "y", "z", "att_x", "att_y", "att_z", *model.state_names[7:])


@dataclass(frozen=True, eq=False)
class SampledFeedback:
    """A discrete state-feedback controller δu_k = −G_j [x̃_k; δu_{k−1}] (module docstring).

    Parameters
    ----------
    gains : array_like, shape (K_g, m, n) or (K_g, m, n + m) or (m, n)
        Gains [input units per state unit]; K_g = 1 (LTI design, one gain) or
        K_g = ``samples_per_stroke`` (stroke-synchronous design, one gain per phase sample).
        With n + m columns the last m multiply the previous command deviation δu_{k−1}
        (delay-augmented designs).
    states : sequence of str
        Fed-back reduced states (:func:`reduced_names`), n of them.
    inputs : sequence of str
        Commanded inputs (``model.input_names``), m of them; the others stay at trim.
    samples_per_stroke : int
        K: the sample period is h = T / K [s] (the avionics rate is K / T [Hz]).
    delay : float
        Computation delay τ [s], 0 ≤ τ < h.
    window : int
        Moving-average length W [samples] of the stroke filter; 1 = unfiltered.
    name : str
        Label (used in tables and plots).
    """

    gains: NDArray[np.float64]
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    samples_per_stroke: int
    delay: float = 0.0
    window: int = 1
    name: str = "feedback"

    def __post_init__(self) -> None:
        G = np.array(self.gains, dtype=float)
        if G.ndim == 2:
            G = G[None]
        states = tuple(str(s) for s in self.states)
        inputs = tuple(str(s) for s in self.inputs)
        n, m = len(states), len(inputs)
        K = self.samples_per_stroke
        if isinstance(K, bool) or int(K) != K or K < 1:
            raise ModelError(f"samples_per_stroke must be a positive integer, got {K!r}")
        if G.ndim != 3 or G.shape[1] != m or G.shape[2] not in (n, n + m):
            raise ModelError(f"gains must have shape (K, {m}, {n}) or (K, {m}, {n + m}), "
                             f"got {np.shape(self.gains)}")
        if G.shape[0] not in (1, int(K)):
            raise ModelError(f"gains must hold 1 or samples_per_stroke = {K} matrices, "
                             f"got {G.shape[0]}")
        if not np.all(np.isfinite(G)):
            raise ModelError("gains must be finite")
        if not (math.isfinite(self.delay) and self.delay >= 0.0):
            raise ModelError(f"delay must be non-negative, got {self.delay!r}")
        W = self.window
        if isinstance(W, bool) or int(W) != W or W < 1:
            raise ModelError(f"window must be a positive integer, got {W!r}")
        if len(set(states)) != n or len(set(inputs)) != m:
            raise ModelError("states and inputs must not repeat")
        G.setflags(write=False)
        object.__setattr__(self, "gains", G)
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "inputs", inputs)
        object.__setattr__(self, "samples_per_stroke", int(K))
        object.__setattr__(self, "window", int(W))

    @property
    def delay_aware(self) -> bool:
        """Whether the gains have columns for the previous command."""
        return self.gains.shape[2] > len(self.states)

    def gain(self, j: int) -> NDArray[np.float64]:
        """The gain of phase index j (mod K)."""
        return self.gains[int(j) % self.gains.shape[0]]


@dataclass(frozen=True, eq=False)
class Avionics:
    """The vehicle's avionics as an output-feedback controller sees them (:func:`avionics`).

    Attributes
    ----------
    imu_location : ndarray, shape (3,)
        IMU lever arm from the reference point, fuselage axes [m].
    gyro_dcm, accel_dcm, mag_dcm : ndarray, shape (3, 3)
        Misalignment rotations applied to the true body-axis vectors [-].
    field_ned : ndarray, shape (3,)
        Earth magnetic field, NED [µT] (zeros when the vehicle has no magnetometer).
    noise : ndarray, shape (9,)
        White noise 1-σ per sample of each channel of :data:`AVIONICS_CHANNELS`, with the
        quantisation's LSB / √12 added in quadrature [channel units].
    bias : ndarray, shape (9,)
        Fixed bias [channel units].
    bias_std : ndarray, shape (9,)
        1-σ of the seeded turn-on bias [channel units].
    available : tuple of str
        Channels the vehicle has.
    """

    imu_location: NDArray[np.float64]
    gyro_dcm: NDArray[np.float64]
    accel_dcm: NDArray[np.float64]
    mag_dcm: NDArray[np.float64]
    field_ned: NDArray[np.float64]
    noise: NDArray[np.float64]
    bias: NDArray[np.float64]
    bias_std: NDArray[np.float64]
    available: tuple[str, ...]


def avionics(model: FlightModel) -> Avionics:
    """Collect the IMU and magnetometer models of ``model.sensors`` (:mod:`ornithopter.sensors`).

    The anti-alias filters and transport delays of the sensor models are not represented
    (the controller reads the channel at its own sample instants); noise, bias, turn-on bias,
    misalignment and quantisation (as white noise of variance LSB²/12) are.

    Parameters
    ----------
    model : FlightModel

    Returns
    -------
    Avionics
    """
    from ornithopter.sensors import ImuSpec, MagnetometerSpec, _rotvec_dcm

    if not isinstance(model, FlightModel):
        raise ModelError(f"model must be a FlightModel, got {type(model).__name__}")
    imu = next((s for s in model.sensors if isinstance(s, ImuSpec)), None)
    mag = next((s for s in model.sensors if isinstance(s, MagnetometerSpec)), None)
    noise = np.zeros(9)
    bias = np.zeros(9)
    bstd = np.zeros(9)
    eye = np.eye(3)
    r, Rg, Ra, Rm, B = np.zeros(3), eye, eye, eye, np.zeros(3)
    avail: list[str] = []

    def fill(sl, spec, scale):
        lsb = 2.0 * spec.range / 2.0**spec.bits if spec.bits > 0 else 0.0
        noise[sl] = scale * math.sqrt(spec.noise**2 + lsb**2 / 12.0)
        bias[sl] = scale * np.broadcast_to(np.asarray(spec.bias, float), (3,))
        bstd[sl] = scale * spec.bias_std

    if imu is not None:
        r = np.asarray(imu.location, float)
        Rg = _rotvec_dcm(np.asarray(imu.gyro.misalignment, float))
        Ra = _rotvec_dcm(np.asarray(imu.accel.misalignment, float))
        fill(slice(0, 3), imu.gyro, 1.0)
        fill(slice(3, 6), imu.accel, 1.0)
        avail += list(AVIONICS_CHANNELS[:6])
    if mag is not None:
        Rm = _rotvec_dcm(np.asarray(mag.channel.misalignment, float))
        B = _TESLA_TO_UT * np.asarray(mag.field_ned, float)
        fill(slice(6, 9), mag.channel, _TESLA_TO_UT)
        avail += list(AVIONICS_CHANNELS[6:])
    out = [np.array(a, dtype=float) for a in (r, Rg, Ra, Rm, B, noise, bias, bstd)]
    for a in out:
        a.setflags(write=False)
    return Avionics(*out, available=tuple(avail))


def avionics_outputs(av: Avionics, x: ArrayLike, xdot: ArrayLike) -> NDArray[np.float64]:
    """Noise-free avionics channels (:data:`AVIONICS_CHANNELS`) at one state.

    gyro = R_g ω; specific force at the IMU f = ν̇ + ω × ν + ω̇ × r + ω × (ω × r) − C_bn g
    (Titterton & Weston 2004, eq. 12.10), then R_a f; magnetometer R_m C_bn B_ned [µT].

    Parameters
    ----------
    av : Avionics
    x, xdot : array_like, shape (n_x,)
        Flight-model state and its derivative (with the input in force).

    Returns
    -------
    ndarray, shape (9,)
    """
    x = np.asarray(x, dtype=float)
    xd = np.asarray(xdot, dtype=float)
    out = np.empty(9)
    geom = [np.array(a) for a in (av.imu_location, av.gyro_dcm, av.accel_dcm, av.mag_dcm,
                                  av.field_ned)]
    _measure_k(np.array(x), np.array(xd), *geom, out)
    return out


@dataclass(frozen=True, eq=False)
class OutputFeedback:
    """Observer-based sampled controller (periodic LQG): δu_k = −G_j ẑ_{k|k}.

    The estimate ẑ = [δx̂; δu_{k−1}] comes from the stroke-synchronous filter
    ẑ_{k|k} = ẑ_{k|k−1} + M_j (δy_k − C_j ẑ_{k|k−1}), ẑ_{k+1|k} = A_j ẑ_{k|k} + B_j δu_k
    (j the phase index; the δu_{k−1} part is known and set exactly).

    Parameters
    ----------
    gains : array_like, shape (K, m, n + m)
        G_j [input units per state unit].
    states, inputs : sequence of str
        Estimated/fed-back reduced states (n) and commanded inputs (m).
    samples_per_stroke : int
        K.
    delay : float
        Computation delay τ [s].
    A, B, C, M : array_like
        Filter model and gains per phase sample: (K, n+m, n+m), (K, n+m, m), (K, p, n+m),
        (K, n+m, p).
    channels : sequence of str
        The p measured channels (:data:`AVIONICS_CHANNELS`), rows of C.
    name : str
    """

    gains: NDArray[np.float64]
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    samples_per_stroke: int
    delay: float
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    M: NDArray[np.float64]
    channels: tuple[str, ...]
    name: str = "periodic_lqg"

    def __post_init__(self) -> None:
        states = tuple(str(s) for s in self.states)
        inputs = tuple(str(s) for s in self.inputs)
        channels = tuple(str(s) for s in self.channels)
        n, m, p = len(states), len(inputs), len(channels)
        K = self.samples_per_stroke
        if isinstance(K, bool) or int(K) != K or K < 1:
            raise ModelError(f"samples_per_stroke must be a positive integer, got {K!r}")
        K = int(K)
        nz = n + m
        shapes = {"gains": (K, m, nz), "A": (K, nz, nz), "B": (K, nz, m), "C": (K, p, nz),
                  "M": (K, nz, p)}
        for key, shp in shapes.items():
            arr = np.array(getattr(self, key), dtype=float)
            if arr.shape != shp:
                raise ModelError(f"{key} must have shape {shp}, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ModelError(f"{key} must be finite")
            arr.setflags(write=False)
            object.__setattr__(self, key, arr)
        bad = [c for c in channels if c not in AVIONICS_CHANNELS]
        if bad or p == 0 or len(set(channels)) != p:
            raise ModelError(f"channels must be distinct names from {AVIONICS_CHANNELS}, "
                             f"got {channels}")
        if not (math.isfinite(self.delay) and self.delay >= 0.0):
            raise ModelError(f"delay must be non-negative, got {self.delay!r}")
        if len(set(states)) != n or len(set(inputs)) != m:
            raise ModelError("states and inputs must not repeat")
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "inputs", inputs)
        object.__setattr__(self, "channels", channels)
        object.__setattr__(self, "samples_per_stroke", K)

    window = 1
    delay_aware = True

    def gain(self, j: int) -> NDArray[np.float64]:
        """The gain of phase index j (mod K)."""
        return self.gains[int(j) % self.gains.shape[0]]


@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    """A closed-loop flight.

    Attributes
    ----------
    log : FlightLog
        The flight (true states, air data, inputs as applied, loads, sensors); the input
        channels hold the command in force over each integration step.
    controller : SampledFeedback or OutputFeedback
    t_samples : ndarray, shape (N,)
        Sample instants t_k [s].
    phase : ndarray, shape (N,)
        Stroke phase s_k at each sample [-].
    deviation : ndarray, shape (N, n)
        State feedback: the measured deviation δx_k (noise included, before the stroke
        filter); output feedback: the true deviation; ``states``.
    commands : ndarray, shape (N, n_u)
        Commands u_k after saturation, all model inputs [throttle 0-1, rad].
    commands_unsaturated : ndarray, shape (N, n_u)
        ū + δu_k before saturation.
    saturated : ndarray of bool, shape (N, n_u)
    stroke_times : ndarray, shape (S,)
        Times [s] where the crank phase crosses a whole number (stroke phase 0).
    stroke_deviation : ndarray, shape (S, n)
        True deviation from the orbit's phase-0 state at those times (``states``).
    states, input_names : tuple of str
    diverged : bool
        True if the flight stopped early (non-finite state, or a deviation beyond
        ``max_deviation``); the log then ends there.
    estimate : ndarray, shape (N, n), or None
        Output feedback: the filter's estimate δx̂_{k|k} of the true ``deviation``.
    measurements : ndarray, shape (N, p), or None
        Output feedback: the measured deviations δy_k (noise and bias included) of
        ``controller.channels``.
    """

    log: FlightLog
    controller: SampledFeedback | OutputFeedback
    t_samples: NDArray[np.float64]
    phase: NDArray[np.float64]
    deviation: NDArray[np.float64]
    commands: NDArray[np.float64]
    commands_unsaturated: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    stroke_times: NDArray[np.float64]
    stroke_deviation: NDArray[np.float64]
    states: tuple[str, ...]
    input_names: tuple[str, ...]
    diverged: bool
    estimate: NDArray[np.float64] | None = None
    measurements: NDArray[np.float64] | None = None

    def stroke_error(self, scale: ArrayLike | None = None) -> NDArray[np.float64]:
        """RMS over the fed-back states of the phase-0 deviation, per stroke.

        Parameters
        ----------
        scale : array_like, shape (n,), optional
            Divide each state's deviation by this (e.g. Bryson scales) first.
        """
        d = np.asarray(self.stroke_deviation)
        if scale is not None:
            d = d / np.asarray(scale, dtype=float)
        return np.sqrt(np.mean(d**2, axis=1))


def _orbit(trim: Any, n_x: int) -> tuple[np.ndarray, np.ndarray, float]:
    states = np.asarray(getattr(trim, "states", None), dtype=float)
    if states.ndim != 2 or states.shape[1] != n_x or states.shape[0] < 3:
        raise ModelError("trim must be a PeriodicTrim of this model (trim.states (N, n_x))")
    period = float(trim.period)
    if not (math.isfinite(period) and period > 0):
        raise ModelError(f"trim period must be positive, got {period!r}")
    if abs(float(getattr(trim, "turn_rate", 0.0))) > 1e-9:
        raise ModelError("simulate_closed_loop supports straight-flight trims only "
                         "(a turning orbit's reference attitude rotates with the heading)")
    ph = states[:, N_BASE + 1] - states[0, N_BASE + 1]
    if abs(ph[-1] - 1.0) > 1e-6 or np.any(np.diff(ph) <= 0):
        raise ModelError("trim.states must span one stroke (crank phase 0 to 1)")
    return states, ph, period


def _reference(orbit: np.ndarray, ph: np.ndarray, phase0: float, crank: float) -> np.ndarray:
    """Orbit state at the crank phase ``crank`` (linear interpolation in phase, quaternion
    renormalised; positions advanced by whole strokes)."""
    rel = crank - phase0
    n = math.floor(rel)
    s = rel - n
    i = min(int(np.searchsorted(ph, s, side="right")) - 1, ph.size - 2)
    i = max(i, 0)
    w = (s - ph[i]) / (ph[i + 1] - ph[i])
    x = (1.0 - w) * orbit[i] + w * orbit[i + 1]
    q0, q1 = orbit[i, 3:7], orbit[i + 1, 3:7]
    if float(q0 @ q1) < 0:
        q1 = -q1
    x[3:7] = quat_normalize((1.0 - w) * q0 + w * q1)
    x[0:3] += n * (orbit[-1, 0:3] - orbit[0, 0:3])
    x[N_BASE + 1] = crank
    return x


def _error(x: np.ndarray, xbar: np.ndarray) -> np.ndarray:
    """Reduced deviation δx with x = xbar ⊞ δx (attitude: body-axis rotation vector)."""
    dx = np.empty(x.size - 1)
    dx[0:3] = x[0:3] - xbar[0:3]
    dx[3:6] = quat_to_rotvec(quat_multiply(quat_conjugate(xbar[3:7]), x[3:7]))
    dx[6:] = x[7:] - xbar[7:]
    return dx


def _steps(value: float, dt: float, what: str) -> int:
    k = round(value / dt)
    if abs(k * dt - value) > 1e-7 * max(dt, abs(value)):
        raise ModelError(f"{what} ({value:.6g} s) must be a whole number of integration steps "
                         f"dt = {dt:.6g} s")
    return int(k)


@njit(cache=True)
def _qmul(a, b, out):
    out[0] = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    out[1] = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    out[2] = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    out[3] = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]


@njit(cache=True)
def _reference_k(orbit, ph, phase0, disp, crank, xbar):
    """Compiled :func:`_reference`: the orbit state at crank phase ``crank`` into xbar;
    returns (index i, weight w) of the interpolation in the orbit table."""
    rel = crank - phase0
    n = math.floor(rel)
    s = rel - n
    i = np.searchsorted(ph, s, side="right") - 1
    i = min(max(i, 0), ph.size - 2)
    w = (s - ph[i]) / (ph[i + 1] - ph[i])
    for j in range(xbar.size):
        xbar[j] = (1.0 - w) * orbit[i, j] + w * orbit[i + 1, j]
    sg = 1.0
    if (orbit[i, 3] * orbit[i + 1, 3] + orbit[i, 4] * orbit[i + 1, 4]
            + orbit[i, 5] * orbit[i + 1, 5] + orbit[i, 6] * orbit[i + 1, 6]) < 0.0:
        sg = -1.0
    nq = 0.0
    for j in range(3, 7):
        xbar[j] = (1.0 - w) * orbit[i, j] + w * sg * orbit[i + 1, j]
        nq += xbar[j] * xbar[j]
    nq = math.sqrt(nq)
    for j in range(3, 7):
        xbar[j] /= nq
    for j in range(3):
        xbar[j] += n * disp[j]
    xbar[N_BASE + 1] = crank
    return i, w


@njit(cache=True)
def _error_k(x, xbar, dx):
    """Compiled :func:`_error`: reduced deviation with the body-axis rotation vector."""
    for j in range(3):
        dx[j] = x[j] - xbar[j]
    qc = np.empty(4)
    qc[0] = xbar[3]
    qc[1] = -xbar[4]
    qc[2] = -xbar[5]
    qc[3] = -xbar[6]
    q = np.empty(4)
    _qmul(qc, x[3:7], q)
    nq = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        nq = -nq
    for j in range(4):
        q[j] /= nq
    ne = math.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    f = 2.0 / q[0] if ne < 1e-8 else 2.0 * math.atan2(ne, q[0]) / ne
    for j in range(3):
        dx[3 + j] = f * q[1 + j]
    for j in range(7, x.size):
        dx[j - 1] = x[j] - xbar[j]


@njit(cache=True)
def _measure_k(x, xd, r, Rg, Ra, Rm, B, out):
    """Noise-free avionics channels (:func:`avionics_outputs`) into out (9,)."""
    q0, q1, q2, q3 = x[3], x[4], x[5], x[6]
    nq = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    q0, q1, q2, q3 = q0 / nq, q1 / nq, q2 / nq, q3 / nq
    # C_nb (DESIGN.md); body-axis vectors are C_nbᵀ v_ned
    C = np.empty((3, 3))
    _dcm_nb(q0, q1, q2, q3, C)
    nu = x[7:10]
    w = x[10:13]
    wd = xd[10:13]
    wr = np.empty(3)
    wr[0] = w[1] * r[2] - w[2] * r[1]
    wr[1] = w[2] * r[0] - w[0] * r[2]
    wr[2] = w[0] * r[1] - w[1] * r[0]
    f = np.empty(3)
    mb = np.empty(3)
    for i in range(3):
        a = (i + 1) % 3
        b = (i + 2) % 3
        f[i] = (xd[7 + i] + w[a] * nu[b] - w[b] * nu[a] + wd[a] * r[b] - wd[b] * r[a]
                + w[a] * wr[b] - w[b] * wr[a] - C[2, i] * _G0)
        mb[i] = C[0, i] * B[0] + C[1, i] * B[1] + C[2, i] * B[2]
    for i in range(3):
        out[i] = Rg[i, 0] * w[0] + Rg[i, 1] * w[1] + Rg[i, 2] * w[2]
        out[3 + i] = Ra[i, 0] * f[0] + Ra[i, 1] * f[1] + Ra[i, 2] * f[2]
        out[6 + i] = Rm[i, 0] * mb[0] + Rm[i, 1] * mb[1] + Rm[i, 2] * mb[2]


@njit(cache=True)
def _control_k(k, x, xd, orbit, ph, phase0, disp, i_x, K, gains, window, dev, noise_x,
               u_prev, u_trim, i_u, lo, hi, max_dev, lqg, Ae, Be, Ce, Me, zhat, geom_r,
               geom_g, geom_a, geom_m, geom_b, yref, i_y, y_err, est, meas, u_out, raw_out):
    """One controller sample (module docstring, steps 1-4) on compiled arithmetic.

    Writes the deviation into dev[k] (true for output feedback, measured otherwise), the
    estimate and measurement (output feedback), the command before/after saturation;
    updates ``zhat`` to ẑ_{k+1|k}. Returns (phase s_k, diverged flag).
    """
    nx = x.size
    xbar = np.empty(nx)
    crank = x[N_BASE + 1]
    i, w = _reference_k(orbit, ph, phase0, disp, crank, xbar)
    dx = np.empty(nx - 1)
    _error_k(x, xbar, dx)
    n_c = i_x.size
    bad = False
    for j in range(n_c):
        dev[k, j] = dx[i_x[j]] + noise_x[j]
        if not math.isfinite(dev[k, j]) or abs(dev[k, j]) > max_dev:
            bad = True
    phase = (crank - phase0) % 1.0
    if bad:
        return phase, True
    jj = int(np.rint(phase * K)) % K
    G = gains[jj % gains.shape[0]]
    m = i_u.size
    du_prev = np.empty(m)
    for a in range(m):
        du_prev[a] = u_prev[i_u[a]] - u_trim[i_u[a]]
    nz = G.shape[1]
    z = np.empty(nz)
    if lqg:
        y = np.empty(9)
        _measure_k(x, xd, geom_r, geom_g, geom_a, geom_m, geom_b, y)
        p = i_y.size
        for a in range(m):
            zhat[n_c + a] = du_prev[a]
        for c in range(p):
            ic = i_y[c]
            yb = (1.0 - w) * yref[i, ic] + w * yref[i + 1, ic]
            meas[c] = y[ic] + y_err[c] - yb
        C = Ce[jj]
        Mk = Me[jj]
        innov = np.empty(p)
        for c in range(p):
            acc = meas[c]
            for b in range(nz):
                acc -= C[c, b] * zhat[b]
            innov[c] = acc
        for b in range(nz):
            acc = zhat[b]
            for c in range(p):
                acc += Mk[b, c] * innov[c]
            z[b] = acc
        for a in range(m):
            z[n_c + a] = du_prev[a]
        for j in range(n_c):
            est[j] = z[j]
    else:
        W = window
        k0 = max(0, k - W + 1)
        for j in range(n_c):
            acc = 0.0
            for r_ in range(k0, k + 1):
                acc += dev[r_, j]
            z[j] = acc / (k + 1 - k0)
        if nz > n_c:
            for a in range(m):
                z[n_c + a] = du_prev[a]
    for a in range(u_out.size):
        u_out[a] = u_trim[a]
    for a in range(m):
        acc = 0.0
        for b in range(nz):
            acc += G[a, b] * z[b]
        u_out[i_u[a]] -= acc
    for a in range(u_out.size):
        raw_out[a] = u_out[a]
        u_out[a] = min(max(u_out[a], lo[a]), hi[a])
    if lqg:
        A = Ae[jj]
        Bm = Be[jj]
        du = np.empty(m)
        for a in range(m):
            du[a] = u_out[i_u[a]] - u_trim[i_u[a]]
        for b in range(nz):
            acc = 0.0
            for c in range(nz):
                acc += A[b, c] * z[c]
            for a in range(m):
                acc += Bm[b, a] * du[a]
            zhat[b] = acc
    return phase, False


@njit(cache=True)
def _loop_k(x0, dt, n_steps, s_h, d, P, X, Ug, tk, phase, dev, est, meas, cmd, raw, orbit,
            ph, phase0, disp, i_x, K, gains, window, noise_x, u_trim, i_u, lo, hi, max_dev,
            lqg, Ae, Be, Ce, Me, g_r, g_g, g_a, g_m, g_b, yref, i_y, y_bias, y_noise):
    """The sampled loop (module docstring) compiled: per sample one :func:`_control_k`,
    then the ZOH pieces before and after the delay, each one :func:`rk4_k` call (the input
    switches on a step boundary). Fills X, Ug and the per-sample arrays; returns (samples
    done, last valid step, diverged, command in force at the end)."""
    n_samp = tk.size
    nu = u_trim.size
    x = x0.copy()
    u_prev = u_trim.copy()
    u = np.empty(nu)
    zhat = np.zeros(gains.shape[2] if lqg else 1)
    xd = np.zeros(x0.size)
    p = i_y.size
    y_err = np.zeros(p)
    Ub = np.empty((2 * s_h + 1, nu))
    for k in range(n_samp):
        i0 = k * s_h
        tk[k] = i0 * dt
        if lqg:
            xd = flight_rhs_k(tk[k], x, u_prev, P)
            for c in range(p):
                y_err[c] = y_bias[c] + y_noise[k, c]
        ph_k, bad = _control_k(k, x, xd, orbit, ph, phase0, disp, i_x, K, gains, window, dev,
                               noise_x[k], u_prev, u_trim, i_u, lo, hi, max_dev, lqg, Ae, Be,
                               Ce, Me, zhat, g_r, g_g, g_a, g_m, g_b, yref, i_y, y_err,
                               est[k], meas[k], u, raw[k])
        phase[k] = ph_k
        if bad:
            return k, i0, True, u_prev
        cmd[k] = u
        i_end = min(i0 + s_h, n_steps)
        i_sw = min(i0 + d, i_end)
        for piece in range(2):
            a = i0 if piece == 0 else i_sw
            b = i_sw if piece == 0 else i_end
            if b <= a:
                continue
            uu = u_prev if piece == 0 else u
            for r in range(2 * (b - a) + 1):
                Ub[r] = uu
            Xs, ok = rk4_k(x, a * dt, dt, b - a, Ub[: 2 * (b - a) + 1], P)
            for r in range(a, b):
                Ug[r] = uu
            if not ok:
                for r in range(1, b - a + 1):
                    if not np.all(np.isfinite(Xs[r])):
                        return k + 1, a + r - 1, True, uu.copy()
                    X[a + r] = Xs[r]
                return k + 1, b - 1, True, uu.copy()
            X[a + 1: b + 1] = Xs[1:]
            x = Xs[-1].copy()
        u_prev = u.copy()
    return n_samp, n_steps, False, u_prev


def simulate_closed_loop(model: FlightModel, controller: SampledFeedback | OutputFeedback,
                         duration: float, *, trim: Any, x0: np.ndarray | None = None,
                         dx0: ArrayLike | None = None, wind: WindField | None = None,
                         seed: int | np.random.Generator = 0, dt: float | None = None,
                         noise: ArrayLike | None = None, sensors: bool = False,
                         max_deviation: float = 50.0, sensor_errors: str = "model"
                         ) -> ClosedLoopResult:
    """Fly ``model`` under the sampled feedback ``controller`` about the orbit of ``trim``.

    Parameters
    ----------
    model : FlightModel
        The nonlinear flight model.
    controller : SampledFeedback or OutputFeedback
        The discrete controller (e.g. from :mod:`ornithopter.control.design`): state
        feedback, or an observer-based controller that sees only the avionics.
    duration : float
        Flight time [s] (rounded down to whole integration steps).
    trim : PeriodicTrim
        The periodic orbit (``ornithopter.trim``): its ``states`` over one stroke, ``u``
        (the trim controls), ``period``.
    x0 : (n_x,), optional
        Initial state; default the trim state at phase 0 (perturbed by ``dx0``).
    dx0 : (n_x - 1,), optional
        Initial deviation in reduced coordinates (:func:`reduced_names`) applied to the
        trim's phase-0 state (ignored when ``x0`` is given).
    wind : WindField, optional
        Wind, gusts, turbulence (:mod:`ornithopter.aero.wind`).
    seed : int or numpy.random.Generator
        Seed of the measurement noise (and turn-on biases) and of the log's sensor noise.
    dt : float, optional
        Integration step [s]; default T / trim.n_steps (the trim's own grid). The sample
        period T / K and the delay must be whole multiples of it.
    noise : array_like, shape (n,), optional
        State feedback only: standard deviation of white noise added to each fed-back
        deviation [state units].
    sensors : bool
        Apply the vehicle's sensor models to the log (slower).
    max_deviation : float
        Stop (``diverged = True``) when any true or fed-back deviation exceeds this [state
        units].
    sensor_errors : {"model", "noise", "none"}
        Output feedback only: the avionics carry the vehicle's white noise, fixed and seeded
        turn-on biases ("model"), the noise alone ("noise"), or are exact ("none").

    Returns
    -------
    ClosedLoopResult

    Raises
    ------
    ModelError
        On bad arguments (names, shapes, a delay or sample period off the integration grid).
    """
    if not isinstance(model, FlightModel):
        raise ModelError(f"model must be a FlightModel, got {type(model).__name__}")
    lqg = isinstance(controller, OutputFeedback)
    if not (lqg or isinstance(controller, SampledFeedback)):
        raise ModelError("controller must be a SampledFeedback or OutputFeedback, got "
                         f"{type(controller).__name__}")
    orbit, ph, period = _orbit(trim, model.n_x)
    u_trim = np.asarray(trim.u, dtype=float)
    if u_trim.shape != (model.n_u,):
        raise ModelError(f"trim.u must have {model.n_u} entries")
    names = reduced_names(model)
    for s in controller.states:
        if s not in names:
            raise ModelError(f"unknown state {s!r} (states are {', '.join(names)})")
    for s in controller.inputs:
        if s not in model.input_names:
            raise ModelError(f"unknown input {s!r} (inputs are {', '.join(model.input_names)})")
    i_x = np.array([names.index(s) for s in controller.states], dtype=np.int64)
    i_u = np.array([model.input_names.index(s) for s in controller.inputs], dtype=np.int64)
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ModelError(f"duration must be positive, got {duration!r}")
    if dt is None:
        dt = period / int(getattr(trim, "n_steps", orbit.shape[0] - 1))
    if not (math.isfinite(dt) and 0 < dt <= duration):
        raise ModelError(f"dt must be positive and at most the duration, got {dt!r}")
    K = controller.samples_per_stroke
    s_h = _steps(period / K, dt, "the sample period T / K")
    if s_h < 1:
        raise ModelError("the sample period is shorter than dt")
    d = _steps(controller.delay, dt, "the computation delay")
    if d >= s_h:
        raise ModelError(f"the delay ({controller.delay} s) must be shorter than the sample "
                         f"period ({period / K} s)")
    if sensor_errors not in ("model", "noise", "none"):
        raise ModelError(f"sensor_errors must be 'model', 'noise' or 'none', got "
                         f"{sensor_errors!r}")
    n_c = i_x.size
    sig = None
    if noise is not None:
        if lqg:
            raise ModelError("noise= is for state feedback; an OutputFeedback controller "
                             "reads the avionics (sensor_errors=)")
        sig = np.broadcast_to(np.asarray(noise, dtype=float), (n_c,)).copy()
        if not np.all(np.isfinite(sig)) or np.any(sig < 0):
            raise ModelError("noise must be non-negative standard deviations")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if x0 is None:
        xa = orbit[0].copy()
        if dx0 is not None:
            dxa = np.asarray(dx0, dtype=float)
            if dxa.shape != (model.n_x - 1,) or not np.all(np.isfinite(dxa)):
                raise ModelError(f"dx0 must be finite with shape ({model.n_x - 1},)")
            xa = _retract(xa, dxa)
    else:
        xa = np.array(x0, dtype=float)
        if xa.shape != (model.n_x,) or not np.all(np.isfinite(xa)):
            raise ModelError(f"x0 must be finite with shape ({model.n_x},)")
        xa[3:7] = quat_normalize(xa[3:7])
    lo = np.array([0.0, *(s.position_limits[0] for s in model.actuators.servos)])
    hi = np.array([1.0, *(s.position_limits[1] for s in model.actuators.servos)])
    P = model.params_with_wind(wind)
    n_steps = math.floor(duration / dt + 1e-9)
    n_samp = -(-n_steps // s_h)
    X = np.full((n_steps + 1, model.n_x), np.nan)
    Ug = np.tile(u_trim, (n_steps + 1, 1))
    X[0] = xa
    tk = np.empty(n_samp)
    phase = np.empty(n_samp)
    dev = np.full((n_samp, n_c), np.nan)
    cmd = np.empty((n_samp, model.n_u))
    raw = np.empty((n_samp, model.n_u))
    phase0 = float(orbit[0, N_BASE + 1])
    disp = np.ascontiguousarray(orbit[-1, 0:3] - orbit[0, 0:3])
    G = np.array(controller.gains, dtype=float)   # writable copies: one compiled signature
    # output feedback: filter model, avionics geometry, reference outputs, sensor errors
    if lqg:
        av = avionics(model)
        missing = [c for c in controller.channels if c not in av.available]
        if missing:
            raise ModelError(f"the vehicle has no sensor for {', '.join(missing)}")
        i_y = np.array([AVIONICS_CHANNELS.index(c) for c in controller.channels],
                       dtype=np.int64)
        p = i_y.size
        Ae, Be, Ce, Me = (np.array(a, dtype=float) for a in
                          (controller.A, controller.B, controller.C, controller.M))
        yref = _orbit_outputs(model, orbit, u_trim, av)
        if sensor_errors == "none":
            y_bias = np.zeros(p)
            y_noise = np.zeros((n_samp, p))
        else:
            y_bias = np.zeros(p)
            if sensor_errors == "model":
                y_bias = av.bias[i_y] + av.bias_std[i_y] * rng.standard_normal(p)
            y_noise = av.noise[i_y] * rng.standard_normal((n_samp, p))
        geom = tuple(np.array(a) for a in (av.imu_location, av.gyro_dcm, av.accel_dcm,
                                           av.mag_dcm, av.field_ned))
        est = np.full((n_samp, n_c), np.nan)
        meas = np.full((n_samp, p), np.nan)
    else:
        i_y = np.zeros(0, dtype=np.int64)
        p = 0
        Ae = Be = Ce = Me = np.zeros((1, 1, 1))
        yref = np.zeros((1, 9))
        y_bias = np.zeros(0)
        y_noise = np.zeros((n_samp, 0))
        geom = (np.zeros(3), np.eye(3), np.eye(3), np.eye(3), np.zeros(3))
        est = np.zeros((n_samp, 0))
        meas = np.zeros((n_samp, 0))
    noise_x = (sig * rng.standard_normal((n_samp, n_c)) if sig is not None
               else np.zeros((n_samp, n_c)))
    ctl = (np.array(orbit), np.array(ph), phase0, disp, i_x, K, G, controller.window,
           noise_x, np.array(u_trim), i_u, lo, hi, float(max_deviation), lqg, Ae, Be, Ce, Me,
           *geom, yref, i_y, y_bias, y_noise)
    k_done, last, diverged, u_prev = _loop_k(xa, float(dt), n_steps, s_h, d, P, X, Ug, tk,
                                            phase, dev, est, meas, cmd, raw, *ctl)
    Ug[last] = u_prev
    t = np.arange(last + 1) * dt
    Xl = X[: last + 1]
    Ul = np.ascontiguousarray(Ug[: last + 1])
    if last >= 1:
        aux = outputs_k(t, Xl, Ul, P)
        log = _make_log(model, t, Xl, Ul, aux, P, wind, seed=rng, sensors=sensors,
                        meta={"vehicle": model.vehicle.name, "dt": dt, "method": "rk4",
                              "controller": controller.name,
                              "seed": seed if isinstance(seed, int) else None})
    else:
        raise ModelError("the closed loop diverged at the first sample "
                         f"(max |deviation| {np.nanmax(np.abs(dev[0])):.3g})")
    st, sd = _stroke_deviation(Xl, t, orbit, phase0, i_x)
    tk, phase, dev, cmd, raw, est, meas = (a[:k_done].copy() for a in
                                           (tk, phase, dev, cmd, raw, est, meas))
    sat = (cmd != raw)
    for a in (tk, phase, dev, cmd, raw, sat, st, sd, est, meas):
        a.setflags(write=False)
    return ClosedLoopResult(log=log, controller=controller, t_samples=tk, phase=phase,
                            deviation=dev, commands=cmd, commands_unsaturated=raw,
                            saturated=sat, stroke_times=st, stroke_deviation=sd,
                            states=controller.states, input_names=model.input_names,
                            diverged=diverged, estimate=est if lqg else None,
                            measurements=meas if lqg else None)


def _orbit_outputs(model: FlightModel, orbit: np.ndarray, u_trim: np.ndarray,
                   av: Avionics) -> np.ndarray:
    """Noise-free avionics channels along the orbit table (rows of ``orbit``), still air.

    The reference is the still-air orbit: the wind of the flight is a disturbance."""
    geom = [np.array(a) for a in (av.imu_location, av.gyro_dcm, av.accel_dcm, av.mag_dcm,
                                  av.field_ned)]   # writable copies: one compiled signature
    return _orbit_outputs_k(np.array(orbit, dtype=float), np.array(u_trim, dtype=float),
                            model.params, *geom)


@njit(cache=True)
def _orbit_outputs_k(orbit, u, P, r, Rg, Ra, Rm, B):
    out = np.empty((orbit.shape[0], 9))
    for i in range(orbit.shape[0]):
        x = orbit[i].copy()
        _measure_k(x, flight_rhs_k(0.0, x, u, P), r, Rg, Ra, Rm, B, out[i])
    return out


def _retract(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    from ornithopter.rotations import quat_from_rotvec

    out = np.empty_like(x)
    out[0:3] = x[0:3] + dx[0:3]
    out[3:7] = quat_normalize(quat_multiply(x[3:7], quat_from_rotvec(dx[3:6])))
    out[7:] = x[7:] + dx[6:]
    return out


@njit(cache=True)
def _stroke_deviation_k(X, t, ref0, disp, phase0, i_x):
    """Compiled :func:`_stroke_deviation`: times and deviations at the integer crossings."""
    n = X.shape[0]
    cnt = 0
    for i in range(n - 1):
        if math.floor(X[i + 1, N_BASE + 1] - phase0 + 1e-12) > \
                math.floor(X[i, N_BASE + 1] - phase0 + 1e-12):
            cnt += 1
    times = np.empty(cnt)
    devs = np.empty((cnt, i_x.size))
    x = np.empty(X.shape[1])
    ref = np.empty(X.shape[1])
    dx = np.empty(X.shape[1] - 1)
    j = 0
    for i in range(n - 1):
        ci = X[i, N_BASE + 1] - phase0
        cn = X[i + 1, N_BASE + 1] - phase0
        ni = math.floor(ci + 1e-12)
        nn = math.floor(cn + 1e-12)
        if nn <= ni:
            continue
        w = (nn - ci) / (cn - ci)
        for a in range(X.shape[1]):
            x[a] = (1.0 - w) * X[i, a] + w * X[i + 1, a]
        nq = math.sqrt(x[3] ** 2 + x[4] ** 2 + x[5] ** 2 + x[6] ** 2)
        for a in range(3, 7):
            x[a] /= nq
        for a in range(X.shape[1]):
            ref[a] = ref0[a]
        for a in range(3):
            ref[a] += nn * disp[a]
        ref[N_BASE + 1] = phase0 + nn
        times[j] = t[i] + w * (t[i + 1] - t[i])
        _error_k(x, ref, dx)
        for a in range(i_x.size):
            devs[j, a] = dx[i_x[a]]
        j += 1
    return times, devs


def _stroke_deviation(X: np.ndarray, t: np.ndarray, orbit: np.ndarray, phase0: float,
                      i_x: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Deviation from the orbit's phase-0 state where the crank phase crosses an integer."""
    disp = np.ascontiguousarray(orbit[-1, 0:3] - orbit[0, 0:3])
    return _stroke_deviation_k(np.ascontiguousarray(X), np.ascontiguousarray(t),
                               np.array(orbit[0]), disp, float(phase0),
                               np.asarray(i_x, dtype=np.int64))
