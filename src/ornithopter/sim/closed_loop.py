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
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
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
from ornithopter.sim.flight import N_BASE, FlightModel, outputs_k, rk4_k
from ornithopter.sim.simulation import _make_log

__all__ = ["ClosedLoopResult", "SampledFeedback", "reduced_names", "simulate_closed_loop"]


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
class ClosedLoopResult:
    """A closed-loop flight.

    Attributes
    ----------
    log : FlightLog
        The flight (true states, air data, inputs as applied, loads, sensors); the input
        channels hold the command in force over each integration step.
    controller : SampledFeedback
    t_samples : ndarray, shape (N,)
        Sample instants t_k [s].
    phase : ndarray, shape (N,)
        Stroke phase s_k at each sample [-].
    deviation : ndarray, shape (N, n)
        Measured deviation δx_k (noise included, before the stroke filter), ``states``.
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
    """

    log: FlightLog
    controller: SampledFeedback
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


def simulate_closed_loop(model: FlightModel, controller: SampledFeedback, duration: float, *,
                         trim: Any, x0: np.ndarray | None = None, dx0: ArrayLike | None = None,
                         wind: WindField | None = None, seed: int | np.random.Generator = 0,
                         dt: float | None = None, noise: ArrayLike | None = None,
                         sensors: bool = False, max_deviation: float = 50.0
                         ) -> ClosedLoopResult:
    """Fly ``model`` under the sampled feedback ``controller`` about the orbit of ``trim``.

    Parameters
    ----------
    model : FlightModel
        The nonlinear flight model.
    controller : SampledFeedback
        The discrete controller (e.g. from :mod:`ornithopter.control.design`).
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
        Seed of the measurement noise and of the log's sensor noise.
    dt : float, optional
        Integration step [s]; default T / trim.n_steps (the trim's own grid). The sample
        period T / K and the delay must be whole multiples of it.
    noise : array_like, shape (n,), optional
        Standard deviation of white noise added to each fed-back deviation [state units].
    sensors : bool
        Apply the vehicle's sensor models to the log (slower).
    max_deviation : float
        Stop (``diverged = True``) when any fed-back deviation exceeds this [state units].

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
    if not isinstance(controller, SampledFeedback):
        raise ModelError(f"controller must be a SampledFeedback, got {type(controller).__name__}")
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
    i_x = np.array([names.index(s) for s in controller.states], dtype=int)
    i_u = np.array([model.input_names.index(s) for s in controller.inputs], dtype=int)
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
    n_c = i_x.size
    sig = None
    if noise is not None:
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
    u_prev = u_trim.copy()
    x = xa.copy()
    W = controller.window
    diverged = False
    last = n_steps
    k_done = n_samp
    for k in range(n_samp):
        i0 = k * s_h
        crank = float(x[N_BASE + 1])
        xbar = _reference(orbit, ph, phase0, crank)
        e = _error(x, xbar)[i_x]
        if sig is not None:
            e = e + sig * rng.standard_normal(n_c)
        tk[k] = i0 * dt
        phase[k] = (crank - phase0) % 1.0
        dev[k] = e
        if not np.all(np.isfinite(e)) or np.max(np.abs(e)) > max_deviation:
            diverged, last, k_done = True, i0, k
            break
        xf = dev[max(0, k - W + 1): k + 1].mean(axis=0) if W > 1 else e
        G = controller.gain(round(phase[k] * K))
        z = xf if not controller.delay_aware else np.concatenate([xf, (u_prev - u_trim)[i_u]])
        u = u_trim.copy()
        u[i_u] -= G @ z
        raw[k] = u
        u = np.clip(u, lo, hi)
        cmd[k] = u
        # ZOH after the delay: u_prev on [t_k, t_k + τ), u on [t_k + τ, t_{k+1} + τ)
        i_end = min(i0 + s_h, n_steps)
        ok = True
        for a, b, uu in ((i0, min(i0 + d, i_end), u_prev), (min(i0 + d, i_end), i_end, u)):
            if b <= a:
                continue
            Xs, ok = rk4_k(x, a * dt, dt, b - a, np.tile(uu, (2 * (b - a) + 1, 1)), P)
            X[a + 1: b + 1] = Xs[1:]
            Ug[a:b] = uu
            if not ok:
                break
            x = Xs[-1].copy()
        u_prev = u
        if not ok:
            bad = np.flatnonzero(~np.all(np.isfinite(X[: i_end + 1]), axis=1))
            diverged, last, k_done = True, int(bad[0]) - 1, k + 1
            break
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
    tk, phase, dev, cmd, raw = (a[:k_done].copy() for a in (tk, phase, dev, cmd, raw))
    sat = (cmd != raw)
    for a in (tk, phase, dev, cmd, raw, sat, st, sd):
        a.setflags(write=False)
    return ClosedLoopResult(log=log, controller=controller, t_samples=tk, phase=phase,
                            deviation=dev, commands=cmd, commands_unsaturated=raw,
                            saturated=sat, stroke_times=st, stroke_deviation=sd,
                            states=controller.states, input_names=model.input_names,
                            diverged=diverged)


def _retract(x: np.ndarray, dx: np.ndarray) -> np.ndarray:
    from ornithopter.rotations import quat_from_rotvec

    out = np.empty_like(x)
    out[0:3] = x[0:3] + dx[0:3]
    out[3:7] = quat_normalize(quat_multiply(x[3:7], quat_from_rotvec(dx[3:6])))
    out[7:] = x[7:] + dx[6:]
    return out


def _stroke_deviation(X: np.ndarray, t: np.ndarray, orbit: np.ndarray, phase0: float,
                      i_x: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """Deviation from the orbit's phase-0 state where the crank phase crosses an integer."""
    c = X[:, N_BASE + 1] - phase0
    n = np.floor(c + 1e-12)
    idx = np.flatnonzero(n[1:] > n[:-1])
    times, devs = [], []
    for i in idx:
        w = (n[i + 1] - c[i]) / (c[i + 1] - c[i])
        x = (1.0 - w) * X[i] + w * X[i + 1]
        x[3:7] = quat_normalize(x[3:7])
        ref = orbit[0].copy()
        ref[0:3] += n[i + 1] * (orbit[-1, 0:3] - orbit[0, 0:3])
        ref[N_BASE + 1] = phase0 + n[i + 1]
        times.append(t[i] + w * (t[i + 1] - t[i]))
        devs.append(_error(x, ref)[list(i_x)])
    if not times:
        return np.zeros(0), np.zeros((0, len(i_x)))
    return np.array(times), np.array(devs)
