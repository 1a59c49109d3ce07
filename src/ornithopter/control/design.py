"""Feedback designs for the flight model about a periodic trim, their linear comparison, and
their nonlinear closed-loop evaluation (SPEC §7, issue 6 item 7).

Four designs, all run as a discrete controller at K samples per stroke (h = T / K) with a
zero-order hold and a computation delay τ (:class:`ornithopter.sim.closed_loop.SampledFeedback`,
:class:`ornithopter.sim.closed_loop.OutputFeedback`):

``lqr``
    Continuous LQR on the stroke-averaged LTI model (Ā, B̄) (python-control ``lqr``; Anderson
    & Moore 1990, ch. 3), the gain held constant over the stroke.
``periodic``
    Stroke-synchronous periodic LQR on the ZOH-sampled, delay-augmented LTP model
    (:func:`ornithopter.control.discrete_controller`; Bittanti & Colaneri, *Periodic
    Systems*, 2009, ch. 13): one gain per phase sample.
``filtered``
    The averaged-model LQR gain fed the stroke-filtered deviation (moving average over one
    stroke, W = K), so the stroke ripple is not fed back (Grauer & Hubbard 2013 feed back
    cycle-averaged motion); its multipliers come from
    :func:`ornithopter.control.stroke_filtered_loop`.
``periodic_lqg``
    Output feedback: the ``periodic`` regulator fed the estimate of a stroke-synchronous
    periodic Kalman filter (:func:`ornithopter.control.estimation.periodic_lqg`) designed
    on the same sampled plant with the avionics' output map (:func:`measurement_model`:
    gyro, accelerometer at the IMU, magnetometer) and the sensor models' noise
    (:func:`ornithopter.sim.closed_loop.avionics`); process noise :data:`PROCESS_NOISE`.

Controlled states: the LTP model without the neutral directions (position, crank phase,
SPEC §7); a symmetric (longitudinal) trim is controlled longitudinally with throttle and
elevator by default; ``axes="full"`` adds the lateral states, the heading error att_z
(heading hold: the magnetometer sees it) and the rudder (tail-roll servo).
Weights follow Bryson's rule (Bryson & Ho, *Applied Optimal Control*, 1975,
§5.4): Q = diag(1 / x_max²), R = diag(1 / u_max²); the sampled designs use Q h, R h per
sample so the costs compare with the continuous one.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ornithopter.control.analysis import LoopMargins, loop_margins
from ornithopter.control.averaged import LQRResult, lqr
from ornithopter.control.estimation import (
    PeriodicKalman,
    PeriodicLQG,
    lqg_closed_loop,
    measured_plant,
    periodic_lqg,
)
from ornithopter.control.filtered import stroke_filtered_loop
from ornithopter.control.periodic import closed_loop_multipliers, periodic_lq_cost
from ornithopter.control.sampled import discrete_controller
from ornithopter.errors import ModelError
from ornithopter.linear.lifting import PeriodicDiscreteSystem, discretize
from ornithopter.linear.ltp import LinearModel, LTPModel
from ornithopter.sim.closed_loop import (
    AVIONICS_CHANNELS,
    ClosedLoopResult,
    OutputFeedback,
    SampledFeedback,
    avionics,
    simulate_closed_loop,
)
from ornithopter.sim.flight import N_BASE, FlightModel

__all__ = [
    "BRYSON",
    "KINDS",
    "LATERAL_STATES",
    "LONGITUDINAL_CHANNELS",
    "LONGITUDINAL_STATES",
    "PROCESS_NOISE",
    "DesignRow",
    "DispersionResult",
    "FlightDesign",
    "PlateIdentification",
    "compare_flight_designs",
    "design",
    "disperse_robustness",
    "measurement_model",
    "reduced_plant",
    "sampled_gain_margins",
    "tail_cramer_rao",
]

LONGITUDINAL_STATES = ("att_y", "u", "w", "q", "flap_freq", "tail_pitch_servo_pos",
                       "tail_pitch_servo_rate")
LATERAL_STATES = ("att_x", "v", "p", "r", "tail_roll_servo_pos", "tail_roll_servo_rate")
#: Avionics channels of a longitudinal output-feedback design (the others stay at the orbit's
#: values in symmetric flight).
LONGITUDINAL_CHANNELS = ("gyro_y", "acc_x", "acc_z", "mag_x", "mag_z")
#: Process-noise intensities of the periodic Kalman filter's design model, per state
#: [state units / √s]: W = h diag(σ²) per sample of length h (gusts and model error enter
#: the velocity and rate equations; small terms elsewhere keep every mode excited). The
#: lateral ones are larger: with the rate-limited rudder servo (not in the linear model)
#: a filter that trusts its lateral model more drove the rudder into saturation and a
#: limit cycle in the nonlinear loop (v 0.5, p and r 2 there; found by trial).
PROCESS_NOISE: Mapping[str, float] = {
    "att_x": 0.2, "att_y": 0.2, "att_z": 0.2, "u": 0.5, "v": 2.0, "w": 0.5, "p": 6.0,
    "q": 2.0, "r": 6.0, "flap_freq": 0.2, "tail_pitch_servo_pos": 0.02,
    "tail_pitch_servo_rate": 0.5, "tail_roll_servo_pos": 0.02, "tail_roll_servo_rate": 0.5}
#: Design kinds of :func:`design`.
KINDS = ("lqr", "periodic", "filtered", "periodic_lqg")
#: Bryson's rule scales: the largest acceptable deviation of each state / input [SI].
BRYSON: Mapping[str, float] = {
    "att_x": 0.1, "att_y": 0.1, "u": 1.0, "v": 1.0, "w": 1.0, "p": 1.0, "q": 1.0, "r": 1.0,
    "flap_freq": 1.0, "tail_pitch_servo_pos": 0.2, "tail_pitch_servo_rate": 5.0,
    "tail_roll_servo_pos": 0.2, "tail_roll_servo_rate": 5.0, "throttle": 0.2,
    "elevator": 0.2, "rudder": 0.2, "att_z": 0.2}


@dataclass(frozen=True, eq=False)
class FlightDesign:
    """A feedback design for the flight model and its linear evaluation.

    Attributes
    ----------
    kind : str
        "lqr", "periodic", "filtered" or "periodic_lqg".
    feedback : SampledFeedback or OutputFeedback
        The controller to fly (:func:`ornithopter.sim.closed_loop.simulate_closed_loop`).
    plant : LTPModel
        The reduced LTP plant (controlled states and inputs).
    averaged : LinearModel
        Its stroke average.
    sampled : PeriodicDiscreteSystem
        The ZOH-sampled, delay-augmented plant the multipliers are computed on.
    multipliers : ndarray of complex
        Closed-loop characteristic multipliers over one stroke, by decreasing modulus.
    spectral_radius : float
    stable : bool
    cost : float
        trace(P_0) of the LQ cost of the sampled loop from phase 0 (expected cost from
        x₀ ~ N(0, I) in Bryson-scaled weights) [-]; inf when unstable, nan for ``filtered``
        (the filter states make it a different quadratic form).
    margins : tuple of LoopMargins
        Loop-at-a-time margins on the averaged model of the stroke-mean gain (an LTI
        approximation for ``periodic``).
    lqr : LQRResult or None
        The averaged-model LQR behind ``lqr`` and ``filtered``.
    Q, R : ndarray
        Continuous weights (diagonals) [1 / unit²].
    open_loop_radius : float
        Spectral radius of the sampled open loop (controlled states only).
    estimator : PeriodicKalman or None
        ``periodic_lqg``: the periodic Kalman filter (its ``plant`` is ``sampled``).
    gain_margins : tuple of (float, float)
        Per input, the factors (g_lo, g_hi) on that plant input between which the sampled
        periodic closed loop stays stable (the loop broken at the plant input, one input at
        a time, the controller's model unchanged; :func:`sampled_gain_margins`) [-].
    """

    kind: str
    feedback: SampledFeedback | OutputFeedback
    plant: LTPModel
    averaged: LinearModel
    sampled: PeriodicDiscreteSystem
    multipliers: NDArray[np.complex128]
    spectral_radius: float
    stable: bool
    cost: float
    margins: tuple[LoopMargins, ...]
    lqr: LQRResult | None
    Q: NDArray[np.float64]
    R: NDArray[np.float64]
    open_loop_radius: float
    estimator: PeriodicKalman | None = None
    gain_margins: tuple[tuple[float, float], ...] = ()


def reduced_plant(ltp: LTPModel, *, states: Sequence[str], inputs: Sequence[str]) -> LTPModel:
    """The LTP model restricted to ``states`` and ``inputs`` (rows and columns selected).

    Parameters
    ----------
    ltp : LTPModel
        From :func:`ornithopter.linearize`.
    states, inputs : sequence of str
        Names to keep, in the order given.

    Returns
    -------
    LTPModel
        With the columns of C and D of the kept states and inputs (all outputs).
    """
    if not isinstance(ltp, LTPModel):
        raise ModelError(f"ltp must be an LTPModel, got {type(ltp).__name__}")
    try:
        ix = [ltp.state_names.index(s) for s in states]
        iu = [ltp.input_names.index(s) for s in inputs]
    except ValueError as exc:
        raise ModelError(f"unknown state or input: {exc}") from None
    A = ltp.A[:, ix][:, :, ix]
    B = ltp.B[:, ix][:, :, iu]
    return LTPModel(A, B, ltp.period, ltp.C[:, :, ix], ltp.D[:, :, iu],
                    state_names=tuple(states), input_names=tuple(inputs),
                    output_names=ltp.output_names,
                    independent_variable=ltp.independent_variable,
                    interpolation=ltp.interpolation)


def _default_channels(trim: Any, ltp: LTPModel, axes: str
                      ) -> tuple[tuple[str, ...], tuple[str, ...]]:
    if axes not in ("auto", "longitudinal", "full"):
        raise ModelError(f"axes must be 'auto', 'longitudinal' or 'full', got {axes!r}")
    sym = bool(getattr(trim, "symmetric", False)) if axes == "auto" else axes == "longitudinal"
    want = LONGITUDINAL_STATES if sym else (*LONGITUDINAL_STATES, *LATERAL_STATES, "att_z")
    states = tuple(s for s in want if s in ltp.state_names)
    inputs = tuple(s for s in ltp.input_names if not (sym and s == "rudder"))
    return states, inputs


def _channels(axes_states: Sequence[str]) -> tuple[str, ...]:
    lateral = any(s in axes_states for s in LATERAL_STATES)
    return AVIONICS_CHANNELS if lateral else LONGITUDINAL_CHANNELS


def measurement_model(model: FlightModel, trim: Any, plant: LTPModel,
                      channels: Sequence[str]) -> LTPModel:
    """``plant`` with its outputs replaced by the avionics channels ``channels``.

    Gyro and accelerometer rows are those of :func:`ornithopter.linearize` (C and D: the
    specific force depends on the input through the state derivative); the magnetometer
    (:data:`~ornithopter.sim.closed_loop.AVIONICS_CHANNELS`, µT) depends on the attitude
    alone: with q = q̄ ⊗ exp(δθ / 2) its body-axis reading m = R_m C_bn B_ned changes by
    δm = R_m [m̄_b ×] δθ, m̄_b = C_bn(q̄) B_ned (Markley & Crassidis 2014, §6.2).

    Parameters
    ----------
    model : FlightModel
    trim : PeriodicTrim
    plant : LTPModel
        Reduced plant (:func:`reduced_plant`) with the linearization's outputs.
    channels : sequence of str

    Returns
    -------
    LTPModel
        Outputs ``channels`` on the plant's time grid.
    """
    from ornithopter.rotations import quat_to_dcm
    from ornithopter.sim.closed_loop import _orbit, _reference, avionics

    av = avionics(model)
    channels = tuple(channels)
    bad = [c for c in channels if c not in AVIONICS_CHANNELS]
    if bad:
        raise ModelError(f"unknown channels {bad}; choose from {AVIONICS_CHANNELS}")
    missing = [c for c in channels if c not in av.available]
    if missing:
        raise ModelError(f"the vehicle has no sensor for {', '.join(missing)}")
    n, m, nt = plant.n_states, plant.n_inputs, plant.n_t
    C = np.zeros((nt, len(channels), n))
    D = np.zeros((nt, len(channels), m))
    att = [plant.state_names.index(a) if a in plant.state_names else -1
           for a in ("att_x", "att_y", "att_z")]
    orbit, ph, T = _orbit(trim, model.n_x)
    phase0 = float(orbit[0, N_BASE + 1])
    mbar = np.empty((nt, 3))
    for k, t in enumerate(plant.times):
        xb = _reference(orbit, ph, phase0, phase0 + t / T)
        mbar[k] = quat_to_dcm(xb[3:7]).T @ av.field_ned
    for r, c in enumerate(channels):
        if c.startswith("mag"):
            i = "xyz".index(c[-1])
            for k in range(nt):
                mx = av.mag_dcm @ np.array([[0.0, -mbar[k, 2], mbar[k, 1]],
                                            [mbar[k, 2], 0.0, -mbar[k, 0]],
                                            [-mbar[k, 1], mbar[k, 0], 0.0]])
                for a, col in enumerate(att):
                    if col >= 0:
                        C[k, r, col] = mx[i, a]
        else:
            j = plant.output_names.index(c)
            C[:, r] = plant.C[:, j]
            D[:, r] = plant.D[:, j]
    return LTPModel(plant.A, plant.B, plant.period, C, D, state_names=plant.state_names,
                    input_names=plant.input_names, output_names=channels,
                    independent_variable=plant.independent_variable,
                    interpolation=plant.interpolation)


def design(model: FlightModel, trim: Any, ltp: LTPModel,
           kind: Literal["lqr", "periodic", "filtered", "periodic_lqg"] = "lqr", *,
           samples_per_stroke: int = 20, delay: float | None = None,
           states: Sequence[str] | None = None, inputs: Sequence[str] | None = None,
           scales: Mapping[str, float] | None = None,
           axes: Literal["auto", "longitudinal", "full"] = "auto",
           channels: Sequence[str] | None = None,
           process_noise: Mapping[str, float] | None = None) -> FlightDesign:
    """Design a discrete feedback controller for ``model`` about ``trim``.

    Parameters
    ----------
    model : FlightModel
    trim : PeriodicTrim
        The orbit (``ornithopter.trim``).
    ltp : LTPModel
        ``ornithopter.linearize(model, trim)`` (time as the independent variable).
    kind : {"lqr", "periodic", "filtered", "periodic_lqg"}
        Module docstring.
    samples_per_stroke : int
        K: the controller samples at K / T [Hz]; T / K must be a multiple of the trim grid
        step T / trim.n_steps for the closed-loop simulation.
    delay : float, optional
        Computation delay τ [s]; default one step of the trim grid, T / trim.n_steps.
    states, inputs : sequence of str, optional
        Controlled states and inputs (default from ``axes``).
    scales : mapping, optional
        Bryson scales overriding :data:`BRYSON` [state / input units].
    axes : {"auto", "longitudinal", "full"}
        Default channels: longitudinal (:data:`LONGITUDINAL_STATES`; throttle, elevator) or
        longitudinal and lateral (also :data:`LATERAL_STATES`, the heading error att_z and
        the rudder); "auto" is longitudinal for a symmetric trim.
    channels : sequence of str, optional
        ``periodic_lqg``: measured avionics channels (default
        :data:`LONGITUDINAL_CHANNELS` for a longitudinal design, all nine otherwise).
    process_noise : mapping, optional
        ``periodic_lqg``: intensities overriding :data:`PROCESS_NOISE` [units / √s].

    Returns
    -------
    FlightDesign
    """
    if not isinstance(model, FlightModel):
        raise ModelError(f"model must be a FlightModel, got {type(model).__name__}")
    if kind not in KINDS:
        raise ModelError(f"kind must be one of {', '.join(KINDS)}, got {kind!r}")
    K = samples_per_stroke
    if isinstance(K, bool) or int(K) != K or K < 2:
        raise ModelError(f"samples_per_stroke must be an integer >= 2, got {K!r}")
    K = int(K)
    if int(trim.n_steps) % K:
        raise ModelError(f"samples_per_stroke ({K}) must divide the trim's n_steps "
                         f"({trim.n_steps}): the controller samples on the trim grid")
    T = float(trim.period)
    tau = T / int(trim.n_steps) if delay is None else float(delay)
    if not (math.isfinite(tau) and 0.0 <= tau < T / K):
        raise ModelError(f"delay must be in [0, T / K) = [0, {T / K:.4g}) s, got {delay!r}")
    ds, di = _default_channels(trim, ltp, axes)
    states = ds if states is None else tuple(states)
    inputs = di if inputs is None else tuple(inputs)
    sc = dict(BRYSON)
    if scales is not None:
        for k_, v in scales.items():
            if not (math.isfinite(v) and v > 0):
                raise ModelError(f"scale of {k_!r} must be positive, got {v!r}")
            sc[str(k_)] = float(v)
    try:
        Qd = np.array([1.0 / sc[s] ** 2 for s in states])
        Rd = np.array([1.0 / sc[s] ** 2 for s in inputs])
    except KeyError as exc:
        raise ModelError(f"no Bryson scale for {exc}; give scales=") from None
    red = reduced_plant(ltp, states=states, inputs=inputs)
    avg = red.averaged()
    h = T / K
    n, m = len(states), len(inputs)
    if kind == "periodic_lqg":
        chans = _channels(states) if channels is None else tuple(channels)
        meas = measurement_model(model, trim, red, chans)
        sampled = measured_plant(discretize(meas, n_samples=K, delay=tau))
    else:
        sampled = discretize(red, n_samples=K, delay=tau)
    nz = sampled.n_states
    Qz = np.zeros((nz, nz))
    Qz[:n, :n] = np.diag(Qd * h)
    Rh = np.diag(Rd * h)
    free = discretize(red, n_samples=K, delay=0.0)
    mu_open = closed_loop_multipliers(free, np.zeros((m, n)))
    lq: LQRResult | None = None
    est: PeriodicKalman | None = None
    if kind == "periodic_lqg":
        pn = dict(PROCESS_NOISE)
        if process_noise is not None:
            for k_, v in process_noise.items():
                if not (math.isfinite(v) and v >= 0):
                    raise ModelError(f"process noise of {k_!r} must be >= 0, got {v!r}")
                pn[str(k_)] = float(v)
        try:
            Wd = np.array([h * pn[s] ** 2 for s in states])
        except KeyError as exc:
            raise ModelError(f"no process noise for {exc}; give process_noise=") from None
        Wz = np.zeros((nz, nz))
        Wz[:n, :n] = np.diag(Wd)
        av = avionics(model)
        Vd = np.array([av.noise[AVIONICS_CHANNELS.index(c)] ** 2 for c in chans])
        if np.any(Vd <= 0):
            raise ModelError("every measured channel needs a positive noise figure in the "
                             "vehicle's sensor models")
        lqg = periodic_lqg(sampled, Qz, Rh, Wz, np.diag(Vd), method="lifted")
        est = lqg.estimator
        gains = np.array(lqg.gains)
        mean_gain = gains[:, :, :n].mean(axis=0)
        mu = np.asarray(lqg.multipliers)
        cost = _lqg_cost(lqg, Qz, Rh)
        fb: SampledFeedback | OutputFeedback = OutputFeedback(
            gains, states, inputs, K, tau, sampled.A, sampled.B, sampled.C,
            est.update_gains, chans, name=kind)
    else:
        if kind == "periodic":
            ctl = discrete_controller(red, Qd * h, Rd * h, n_samples=K, delay=tau,
                                      method="lifted")
            gains = np.array(ctl.gains)
            mean_gain = gains[:, :, :n].mean(axis=0)
        else:
            lq = lqr(avg, Qd, Rd)
            gains = np.zeros((1, m, nz))
            gains[0, :, :n] = lq.K
            mean_gain = np.asarray(lq.K)
        window = K if kind == "filtered" else 1
        if kind == "filtered":
            fl = stroke_filtered_loop(sampled, np.broadcast_to(gains, (K, m, nz)), window=K)
            mu = np.asarray(fl.multipliers)
            cost = float("nan")
        else:
            Gk = np.broadcast_to(gains, (K, m, nz))
            mu = np.asarray(closed_loop_multipliers(sampled, Gk))
            P = periodic_lq_cost(sampled, Gk, Qz, Rh)
            cost = float(np.trace(P[0]))
        fb_gains = gains if kind == "periodic" else gains[:, :, :n]
        fb = SampledFeedback(fb_gains, states, inputs, K, delay=tau, window=window, name=kind)
    rho = float(np.max(np.abs(mu)))
    margins = loop_margins(avg, mean_gain)
    d = FlightDesign(kind=kind, feedback=fb, plant=red, averaged=avg, sampled=sampled,
                     multipliers=mu, spectral_radius=rho, stable=rho < 1.0, cost=cost,
                     margins=margins, lqr=lq, Q=Qd, R=Rd,
                     open_loop_radius=float(np.max(np.abs(mu_open))), estimator=est)
    return dataclasses.replace(d, gain_margins=sampled_gain_margins(d))


def _scaled_input(sampled: PeriodicDiscreteSystem, i: int, g: float) -> PeriodicDiscreteSystem:
    """The sampled plant receiving g times input i (current and delayed input columns of
    the plant-state rows)."""
    n = sampled.n_plant_states
    A = np.array(sampled.A)
    B = np.array(sampled.B)
    B[:, :n, i] *= g
    if sampled.n_states > n:
        A[:, :n, n + i] *= g
    return PeriodicDiscreteSystem(A, B, sampled.C, sampled.D, sampled.dt, sampled.state_names,
                                  sampled.input_names, sampled.output_names, sampled.delay, n)


def _scaled_radius(d: FlightDesign, i: int, g: float) -> float:
    sp = _scaled_input(d.sampled, i, g)
    K = d.feedback.samples_per_stroke
    G = np.array(d.feedback.gains)
    m, nz = G.shape[1], d.sampled.n_states
    if G.shape[2] < nz:
        Gz = np.zeros((G.shape[0], m, nz))
        Gz[:, :, :G.shape[2]] = G
        G = Gz
    G = np.broadcast_to(G, (K, m, nz))
    if d.kind == "periodic_lqg" and d.estimator is not None:
        cl = lqg_closed_loop(d.sampled, G, d.estimator.update_gains, true_plant=sp)
        return float(np.abs(cl.multipliers[0]))
    if d.feedback.window > 1:
        return stroke_filtered_loop(sp, G, window=d.feedback.window).spectral_radius
    return float(np.max(np.abs(closed_loop_multipliers(sp, G))))


def sampled_gain_margins(d: FlightDesign, *, g_max: float = 100.0, iterations: int = 40
                         ) -> tuple[tuple[float, float], ...]:
    """Gain margins of the sampled periodic closed loop, one plant input at a time.

    The plant receives g·u_i instead of u_i (the controller, and for ``periodic_lqg`` its
    filter, unchanged); g_lo < 1 < g_hi bound the interval of g around 1 with all
    characteristic multipliers inside the unit circle (bisection on the multipliers of the
    lifted loop; a sampled, periodic counterpart of the loop-at-a-time gain margin, Skogestad
    & Postlethwaite, *Multivariable Feedback Control*, 2005, §2.4).

    Parameters
    ----------
    d : FlightDesign
    g_max : float
        Largest factor tried (reported as inf when still stable there).
    iterations : int
        Bisection steps (on log g).

    Returns
    -------
    tuple of (g_lo, g_hi)
        (nan, nan) for every input when the nominal loop is unstable.
    """
    m = len(d.feedback.inputs)
    if not d.stable:
        return tuple((float("nan"), float("nan")) for _ in range(m))
    out = []
    for i in range(m):
        if _scaled_radius(d, i, g_max) < 1.0:
            hi = float("inf")
        else:
            a, b = 0.0, math.log(g_max)
            for _ in range(iterations):
                c = 0.5 * (a + b)
                a, b = (c, b) if _scaled_radius(d, i, math.exp(c)) < 1.0 else (a, c)
            hi = math.exp(a)
        if _scaled_radius(d, i, 0.0) < 1.0:
            lo = 0.0
        else:
            a, b = 0.0, 1.0                 # g in (a, b]: a unstable, b stable
            for _ in range(iterations):
                c = 0.5 * (a + b)
                a, b = (a, c) if _scaled_radius(d, i, c) < 1.0 else (c, b)
            lo = b
        out.append((lo, hi))
    return tuple(out)


def _lqg_cost(lqg: PeriodicLQG, Qz: np.ndarray, Rh: np.ndarray) -> float:
    """trace of the LQ cost of the LQG loop from z₀ ~ N(0, I), ẑ₀ = 0 (no noise).

    u_k = −H_k ζ_k with ζ = (z, ẑ_{k|k−1}), H_k = G_k [M_k C_k, I − M_k C_k]; the cost
    Σ ζᵀ diag(Q, 0) ζ + uᵀ R u is the periodic Lyapunov solution of the closed loop
    (:func:`ornithopter.control.periodic_lq_cost` with a zero input matrix)."""
    cl = lqg.closed_loop
    plant = lqg.estimator.plant
    K, nz = plant.n_samples, plant.n_states
    m = plant.n_inputs
    H = np.empty((K, m, 2 * nz))
    for k in range(K):
        MC = lqg.estimator.update_gains[k] @ plant.C[k]
        H[k] = lqg.gains[k] @ np.hstack([MC, np.eye(nz) - MC])
    sys0 = PeriodicDiscreteSystem(cl.A, np.zeros((K, 2 * nz, m)), np.zeros((K, 0, 2 * nz)),
                                  np.zeros((K, 0, m)), cl.dt, cl.state_names,
                                  plant.input_names, ())
    Q2 = np.zeros((2 * nz, 2 * nz))
    Q2[:nz, :nz] = Qz
    P = periodic_lq_cost(sys0, -H, Q2, Rh)
    return float(np.trace(P[0][:nz, :nz]))


@dataclass(frozen=True)
class DesignRow:
    """One row of the design comparison.

    Attributes
    ----------
    kind : str
    stable_linear : bool
        All sampled closed-loop multipliers inside the unit circle.
    spectral_radius : float
        Of the sampled closed loop [-].
    cost : float
        LQ cost trace(P_0) [-] (nan for ``filtered``).
    gain_margin_db : float
        Smallest loop-at-a-time gain margin over the inputs [dB] (inf when none).
    phase_margin_deg : float
        Smallest phase margin [deg].
    converged : bool
        The nonlinear closed loop returned toward the orbit: last stroke's phase-0 error
        below a tenth of the first (Bryson-scaled).
    decay_per_stroke : float
        Geometric-mean ratio of successive phase-0 errors [-] (< 1: decaying).
    final_error : float
        Bryson-scaled RMS phase-0 error at the last stroke [-].
    saturation : float
        Fraction of samples with a saturated command [-].
    sampled_gain_margin_db : float
        Smallest gain margin of the sampled periodic loop over the inputs,
        min_i min(g_hi, 1 / g_lo) in dB (:func:`sampled_gain_margins`; nan when unstable).
    """

    kind: str
    stable_linear: bool
    spectral_radius: float
    cost: float
    gain_margin_db: float
    phase_margin_deg: float
    converged: bool
    decay_per_stroke: float
    final_error: float
    saturation: float
    sampled_gain_margin_db: float = float("nan")


def _row(d: FlightDesign, r: ClosedLoopResult) -> DesignRow:
    scale = np.array([BRYSON.get(s, 1.0) for s in d.feedback.states])
    e = r.stroke_error(scale)
    if r.diverged or e.size < 2 or not np.all(np.isfinite(e)):
        conv, decay, fin = False, float("inf"), float("inf")
    else:
        conv = bool(e[-1] < 0.1 * e[0])
        decay = float((e[-1] / e[0]) ** (1.0 / (e.size - 1))) if e[0] > 0 else 0.0
        fin = float(e[-1])
    gm = min((m.gain_margin for m in d.margins), default=float("inf"))
    pm = min((m.phase_margin for m in d.margins), default=float("inf"))
    gm_db = 20.0 * math.log10(gm) if math.isfinite(gm) and gm > 0 else float(gm)
    sat = float(np.mean(np.any(r.saturated, axis=1))) if r.saturated.size else 0.0
    sgm = float("nan")
    if d.gain_margins and d.stable:
        g = min(min(hi, 1.0 / lo if lo > 0 else float("inf")) for lo, hi in d.gain_margins)
        sgm = 20.0 * math.log10(g) if math.isfinite(g) else float("inf")
    return DesignRow(d.kind, d.stable, d.spectral_radius, d.cost, gm_db, float(pm), conv,
                     decay, fin, sat, sgm)


def compare_flight_designs(model: FlightModel, trim: Any, designs: Sequence[FlightDesign], *,
                           strokes: int = 12, dx0: np.ndarray | None = None,
                           wind: Any = None, seed: int = 0
                           ) -> tuple[tuple[DesignRow, ...], tuple[ClosedLoopResult, ...]]:
    """Fly each design from the same perturbed state (and wind) and tabulate the comparison.

    Parameters
    ----------
    model : FlightModel
    trim : PeriodicTrim
    designs : sequence of FlightDesign
    strokes : int
        Flight length [strokes].
    dx0 : (n_x - 1,), optional
        Initial deviation (reduced coordinates); default δw = +1 m/s and δθ = 0.1 rad.
    wind : WindField, optional
        Gust or turbulence.
    seed : int
        Seed.

    Returns
    -------
    (rows, runs)
        A :class:`DesignRow` and a :class:`~ornithopter.sim.closed_loop.ClosedLoopResult`
        per design.
    """
    from ornithopter.sim.closed_loop import reduced_names

    if isinstance(strokes, bool) or int(strokes) != strokes or strokes < 2:
        raise ModelError(f"strokes must be an integer >= 2, got {strokes!r}")
    if dx0 is None:
        names = reduced_names(model)
        dx0 = np.zeros(len(names))
        dx0[names.index("w")] = 1.0
        dx0[names.index("att_y")] = 0.1
    rows, runs = [], []
    for d in designs:
        r = simulate_closed_loop(model, d.feedback, int(strokes) * float(trim.period) + 1e-9,
                                 trim=trim, dx0=dx0, wind=wind, seed=seed)
        rows.append(_row(d, r))
        runs.append(r)
    return tuple(rows), tuple(runs)


@dataclass(frozen=True, eq=False)
class DispersionResult:
    """Nonlinear closed-loop robustness over dispersed identified parameters.

    Attributes
    ----------
    parameters : tuple of str
        ``surface.parameter`` names dispersed.
    nominal, std : ndarray
        Nominal values and 1-σ (Cramér–Rao) standard deviations used.
    samples : ndarray, shape (N, p)
        The dispersed values, θ ~ N(θ̂, diag σ²) (seeded).
    converged : ndarray of bool, shape (N,)
        The loop settled: the stroke-to-stroke change of the phase-0 state fell below half
        its first value (convergence to the dispersed model's own orbit).
    settle_ratio : ndarray, shape (N,)
        Last / first stroke-to-stroke change (Bryson-scaled) [-].
    fraction_converged : float
    """

    parameters: tuple[str, ...]
    nominal: NDArray[np.float64]
    std: NDArray[np.float64]
    samples: NDArray[np.float64]
    converged: NDArray[np.bool_]
    settle_ratio: NDArray[np.float64]
    fraction_converged: float


def _with_surface_params(model: FlightModel, values: Mapping[str, float]) -> FlightModel:
    veh = model.vehicle
    surfs = list(veh.surfaces)
    for key, val in values.items():
        sname, _, pname = key.partition(".")
        idx = next((i for i, s in enumerate(surfs) if s.name == sname), None)
        if idx is None or pname not in surfs[idx].params:
            raise ModelError(f"no surface parameter {key!r}")
        params = dict(surfs[idx].params)
        params[pname] = float(val)
        surfs[idx] = dataclasses.replace(surfs[idx], params=params)
    return FlightModel(dataclasses.replace(veh, surfaces=tuple(surfs)), surfaces=model.surfaces,
                       density=model.density)


def disperse_robustness(model: FlightModel, trim: Any, flight_design: FlightDesign, *,
                        std: Mapping[str, float], n: int = 8, strokes: int = 10,
                        seed: int = 0) -> DispersionResult:
    """Fly one controller on models whose identified parameters are dispersed.

    The parameters θ (surface coefficients, e.g. ``{"tail.cn_alpha": σ, "tail.cd90": σ}``)
    are drawn from N(θ̂, diag σ²) with σ their Cramér–Rao bounds (Maine & Iliff, NASA RP
    1168, 1986, ch. 4: the CR bound is the covariance of an efficient estimator). Each
    dispersed model is flown under the *nominal* controller from the nominal trim state;
    its own periodic orbit differs, so convergence is judged by the stroke-to-stroke change
    of the phase-0 state decaying (a Poincaré map converging to its fixed point).

    Parameters
    ----------
    model : FlightModel
    trim : PeriodicTrim
        Nominal trim.
    flight_design : FlightDesign
    std : mapping
        ``"surface.parameter"`` -> 1-σ [parameter units]: the Cramér–Rao standard errors
        of an identification (the same names as the output-error flight model's
        parameters, e.g. ``"tail.cn_alpha"``). The command line uses an *assumed* 10 %
        of the nominal value for ``tail.cn_alpha`` and ``tail.cd90``.
    n : int
        Number of dispersed models.
    strokes : int
        Flight length [strokes] (≥ 4).
    seed : int
        Seed of the dispersion.

    Returns
    -------
    DispersionResult
    """
    if not std:
        raise ModelError("std must name at least one parameter")
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ModelError(f"n must be a positive integer, got {n!r}")
    if isinstance(strokes, bool) or int(strokes) != strokes or strokes < 4:
        raise ModelError(f"strokes must be an integer >= 4, got {strokes!r}")
    names = tuple(std)
    nominal = []
    for key in names:
        sname, _, pname = key.partition(".")
        s = next((s for s in model.vehicle.surfaces if s.name == sname), None)
        if s is None or pname not in s.params:
            raise ModelError(f"no surface parameter {key!r}")
        nominal.append(float(s.params[pname]))
    theta0 = np.array(nominal)
    sig = np.array([float(std[k]) for k in names])
    if not np.all(np.isfinite(sig)) or np.any(sig < 0):
        raise ModelError("std must be non-negative")
    rng = np.random.default_rng(seed)
    samples = theta0 + sig * rng.standard_normal((int(n), theta0.size))
    scale = np.array([BRYSON.get(s, 1.0) for s in flight_design.feedback.states])
    conv = np.zeros(int(n), dtype=bool)
    ratio = np.full(int(n), np.inf)
    for i, th in enumerate(samples):
        mi = _with_surface_params(model, dict(zip(names, th, strict=True)))
        r = simulate_closed_loop(mi, flight_design.feedback,
                                 int(strokes) * float(trim.period) + 1e-9, trim=trim,
                                 seed=seed)
        if r.diverged or r.stroke_deviation.shape[0] < 3:
            continue
        ch = np.sqrt(np.mean((np.diff(r.stroke_deviation, axis=0) / scale) ** 2, axis=1))
        if np.all(np.isfinite(ch)) and ch[0] > 0:
            ratio[i] = ch[-1] / ch[0]
            conv[i] = ratio[i] < 0.5
    for a in (theta0, sig, samples, conv, ratio):
        a.setflags(write=False)
    return DispersionResult(names, theta0, sig, samples, conv, ratio, float(conv.mean()))


@dataclass(frozen=True, eq=False)
class PlateIdentification:
    """Flat-plate tail coefficients identified from a simulated wind-tunnel sweep.

    Attributes
    ----------
    parameters : tuple of str
        ``("<surface>.cn_alpha", "<surface>.cd90", "<surface>.cd0")``.
    theta : ndarray, shape (3,)
        Estimates [1/rad, -, -].
    std_err : ndarray, shape (3,)
        Cramér–Rao bounds (least-squares standard errors with the residual variance).
    r2 : float
        Coefficient of determination of the fit [-].
    n_points : int
        Balance readings used.
    """

    parameters: tuple[str, ...]
    theta: NDArray[np.float64]
    std_err: NDArray[np.float64]
    r2: float
    n_points: int

    def std(self, names: Sequence[str] | None = None) -> dict[str, float]:
        """``{"surface.parameter": σ}`` for :func:`disperse_robustness`."""
        keep = self.parameters if names is None else tuple(names)
        out = {}
        for k in keep:
            if k not in self.parameters:
                raise ModelError(f"{k!r} was not identified ({', '.join(self.parameters)})")
            out[k] = float(self.std_err[self.parameters.index(k)])
        return out


def tail_cramer_rao(vehicle: Any = None, *, surface: str = "tail", seed: int = 0,
                    force_noise: float = 0.002) -> PlateIdentification:
    """Identify the flat-plate tail's (C_Na, C_D90, C_D0) from a simulated balance sweep.

    The plate's normal force (:mod:`ornithopter.aero.tail`) is linear in the coefficients:
    F·e_n = q̄ S [C_Na sin α_n cos α_n + C_D90 sin α_n |sin α_n| + C_D0 sin α_n], with
    sin α_n = (u·e_n) / V and u = −v_rel the air velocity seen by the plate. Ordinary least
    squares on the measured normal force (:func:`ornithopter.sysid.lesq`) gives the
    estimates; with white Gaussian balance noise their covariance σ²(XᵀX)⁻¹ is the
    Cramér–Rao bound (Klein & Morelli, *Aircraft System Identification*, 2006, §5.1).

    Parameters
    ----------
    vehicle : Vehicle, optional
        Default: the embedded vehicle.
    surface : str
        A ``flat_plate`` surface carried by the tail body.
    seed : int
        Seed of the balance noise.
    force_noise : float
        Balance force noise 1-σ [N].

    Returns
    -------
    PlateIdentification
    """
    from ornithopter.aero.model import build_aero
    from ornithopter.aero.tail import PLATE_COLS
    from ornithopter.sysid import lesq
    from ornithopter.sysid.workflows.wind_tunnel import wind_tunnel_sweep
    from ornithopter.vehicle import load_vehicle

    veh = load_vehicle() if vehicle is None else vehicle
    names = [s.name for s in veh.surfaces]
    if surface not in names or veh.surfaces[names.index(surface)].kind != "flat_plate":
        raise ModelError(f"no flat_plate surface {surface!r}")
    aero = build_aero(veh, surfaces=[surface])
    tab = np.asarray(aero.tables.p_tab[0])
    data = wind_tunnel_sweep(veh, surface=surface, seed=seed, force_noise=force_noise)
    e_n = tab[PLATE_COLS["e_n"]]
    a, b, V = data.alpha, data.beta, data.speed
    v_rel = V[:, None] * np.column_stack([np.cos(a) * np.cos(b), np.sin(b),
                                          np.sin(a) * np.cos(b)])
    s = -(v_rel @ e_n) / V
    c = np.sqrt(np.clip(1.0 - s * s, 0.0, 1.0))
    qS = 0.5 * data.rho * V**2 * tab[PLATE_COLS["area"]]
    X = qS[:, None] * np.column_stack([s * c, s * np.abs(s), s])
    fit = lesq(X, data.force @ e_n)
    theta = np.array(fit.theta, dtype=float)
    se = np.array(fit.std_err, dtype=float)
    theta.setflags(write=False)
    se.setflags(write=False)
    return PlateIdentification(tuple(f"{surface}.{p}" for p in ("cn_alpha", "cd90", "cd0")),
                               theta, se, float(fit.r2), int(data.n_points))
