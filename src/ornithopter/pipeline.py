"""The end-to-end job behind ``ornithopter demo``: from a vehicle file to a feedback controller.

Stages (SPEC §1; Grauer & Hubbard 2013, chapters 2-8, in the book's order):

1. ``vehicle``    the vehicle and its mass properties over one stroke (SPEC §2 figures);
2. ``flight``     a simulated flight test from the periodic trim of level flight:
                  orthogonal phase-optimised multisines on the throttle and the tail pitch
                  (Morelli 2003), symmetric Dryden turbulence and the vehicle's sensor models
                  with noise (SPEC §3-4);
3. ``processing`` stroke detection, phase-averaged (ensemble) waveforms with ±σ bands and
                  attitude from the multiplicative EKF with the stroke-mean reference (SPEC §5);
4. ``identification`` with :mod:`ornithopter.sysid.workflows`: the flapping drive (output
                  error on the stroke timing), the tail pitch servo (equation error, then
                  output error with Cramér–Rao bounds), the tail polynomial from a simulated
                  wind-tunnel sweep and the lumped wing coefficients from the flight through
                  the inverse multibody dynamics (stepwise regression with PSE), identified
                  vs true where the truth is known (SPEC §6);
5. ``trim``       the periodic trim of level flight (SPEC §7);
6. ``linear``     the LTP model along the orbit, Floquet multipliers, the averaged model and
                  its modes;
7. ``control``    with :func:`ornithopter.control.design.design`: LQR on the averaged model
                  and stroke-synchronous periodic LQR on the sampled, delay-augmented LTP
                  model, with closed-loop multipliers;
8. ``closed_loop`` nonlinear simulations from a perturbed state, open and closed loop
                  (:func:`ornithopter.sim.closed_loop.simulate_closed_loop`).

:func:`run_pipeline` runs them in order and returns a :class:`PipelineResult`; a stage that
fails (or whose inputs are missing because an earlier stage failed) is recorded with its
message and the others continue where they can. No stage prints; progress is reported
through the ``progress`` callback (the command line draws it with rich). The report
(:mod:`ornithopter.report.html`) is built from the result.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ornithopter.errors import ModelError, OrnithopterError

__all__ = [
    "STAGES",
    "ClosedLoopStage",
    "ControlStage",
    "FlightTestStage",
    "IdentificationStage",
    "IdentifiedModel",
    "LinearStage",
    "PipelineResult",
    "ProcessingStage",
    "StageResult",
    "TrimStage",
    "VehicleStage",
    "run_pipeline",
]

#: (key, title) of every stage, in order.
STAGES: tuple[tuple[str, str], ...] = (
    ("vehicle", "Vehicle and mass properties over the stroke"),
    ("flight", "Simulated flight test"),
    ("processing", "Flight-data processing"),
    ("identification", "System identification"),
    ("trim", "Periodic trim"),
    ("linear", "LTP model, Floquet multipliers, averaged model and modes"),
    ("control", "LQR and periodic LQR"),
    ("closed_loop", "Closed-loop nonlinear simulation"),
)

# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class StageResult:
    """The outcome of one stage.

    Attributes
    ----------
    key : str
        Stage key (:data:`STAGES`).
    title : str
        Human-readable title.
    status : {"ok", "skipped", "failed"}
        ``skipped``: the stage's inputs or the capability it needs are missing.
    seconds : float
        Wall time [s].
    message : str
        Why it was skipped or failed (one line), or notes.
    value : object or None
        The stage's own frozen result (:class:`VehicleStage`, ...), None unless ok.
    """

    key: str
    title: str
    status: str
    seconds: float
    message: str = ""
    value: Any = None

    @property
    def ok(self) -> bool:
        """Whether the stage succeeded."""
        return self.status == "ok"


@dataclass(frozen=True)
class PipelineResult:
    """Every stage of one run.

    Attributes
    ----------
    stages : tuple of StageResult
        In the order of :data:`STAGES` (only those that ran: ``--log`` runs three).
    quick : bool
        Whether the short version ran.
    seed : int
        Seed of turbulence and sensor noise.
    seconds : float
        Total wall time [s].
    source : str
        "embedded default vehicle" or the path of the user's log.
    """

    stages: tuple[StageResult, ...]
    quick: bool
    seed: int
    seconds: float
    source: str

    def __getitem__(self, key: str) -> StageResult:
        for s in self.stages:
            if s.key == key:
                return s
        raise KeyError(key)

    def value(self, key: str) -> Any:
        """The value of stage ``key`` if it succeeded, else None."""
        for s in self.stages:
            if s.key == key:
                return s.value if s.ok else None
        return None

    @property
    def failed(self) -> tuple[StageResult, ...]:
        """The stages that failed."""
        return tuple(s for s in self.stages if s.status == "failed")


@dataclass(frozen=True, eq=False)
class VehicleStage:
    """Vehicle and its composite mass properties over one stroke.

    Attributes
    ----------
    vehicle : Vehicle
    total_mass : float
        [kg].
    variation : StrokeMassVariation
        CoM excursion [m] and inertia change [-] over the stroke
        (:func:`ornithopter.vehicle.analysis.stroke_mass_variation`).
    """

    vehicle: Any
    total_mass: float
    variation: Any


@dataclass(frozen=True, eq=False)
class FlightTestStage:
    """A simulated flight test.

    Attributes
    ----------
    log : FlightLog
        True states, inputs and the sensor channels.
    duration : float
        [s].
    excited : tuple of str
        Inputs carrying a multisine.
    amplitudes : tuple of float
        Peak multisine perturbation of each excited input [input unit].
    band : tuple of float
        Excitation band (f_min, f_max) [Hz].
    turbulence : tuple of float
        Dryden intensities (σ_u, σ_v, σ_w) [m/s].
    controls : mapping
        Baseline controls (those of the periodic trim the flight starts on).
    """

    log: Any
    duration: float
    excited: tuple[str, ...]
    amplitudes: tuple[float, ...]
    band: tuple[float, float]
    turbulence: tuple[float, float, float]
    controls: Mapping[str, float]


@dataclass(frozen=True, eq=False)
class ProcessingStage:
    """Strokes, phase-averaged waveforms and attitude.

    Attributes
    ----------
    strokes : StrokeTable
    waveforms : mapping of str to PhaseAveragedWaveform
        Ensemble averages over the stroke, by channel.
    amplitudes : mapping of str to float
        Half peak-to-peak of each mean waveform [channel unit].
    attitude : AttitudeEstimate or None
        MEKF attitude (stroke-mean reference) when gyro and accelerometer exist.
    attitude_error : numpy.ndarray or None
        Angle between estimated and true attitude at the estimate's times [rad] (simulated
        data only).
    t_attitude : numpy.ndarray or None
        Times of ``attitude_error`` [s].
    """

    strokes: Any
    waveforms: Mapping[str, Any]
    amplitudes: Mapping[str, float]
    attitude: Any = None
    attitude_error: np.ndarray | None = None
    t_attitude: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class IdentifiedModel:
    """One identified model: estimates with Cramér–Rao bounds, and the truth when known.

    Attributes
    ----------
    key : str
        Short name ("drive", "servo", "wing_z", ...).
    title : str
    method : str
        How it was identified ("output error ...", "stepwise regression ...").
    names : tuple of str
        Parameter names.
    units : tuple of str
        Parameter units.
    estimates : numpy.ndarray
        Identified values.
    std_err : numpy.ndarray
        1σ Cramér–Rao bounds, corrected for coloured residuals where the method gives them.
    truth : numpy.ndarray or None
        The simulation's true values (NaN where not defined), or None.
    r2 : float
        Coefficient of determination of the fit [-].
    t : numpy.ndarray
        Times of the fit [s] (or sample index, see ``x_label``).
    measured, predicted : numpy.ndarray
        Measured output and model output (fit or validation) [unit].
    output : str
        Name and unit of the output.
    note : str
    x_label : str
        What ``t`` is (time [s], or the sample index of a wind-tunnel sweep).
    """

    key: str
    title: str
    method: str
    names: tuple[str, ...]
    units: tuple[str, ...]
    estimates: np.ndarray
    std_err: np.ndarray
    truth: np.ndarray | None
    r2: float
    t: np.ndarray
    measured: np.ndarray
    predicted: np.ndarray
    output: str
    note: str = ""
    x_label: str = "time [s]"


@dataclass(frozen=True, eq=False)
class IdentificationStage:
    """The identified models, and what could not be identified.

    Attributes
    ----------
    models : tuple of IdentifiedModel
    skipped : tuple of str
        One line per model that could not be identified, with the reason.
    """

    models: tuple[IdentifiedModel, ...]
    skipped: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class TrimStage:
    """The periodic trim and its flight figures.

    Attributes
    ----------
    trim : PeriodicTrim
    pitch_rate_amplitude : float
        Half peak-to-peak of gyro q over the orbit [rad/s] (book: 5.62).
    heave_amplitude : float
        Half peak-to-peak of the IMU specific force z over the orbit [m/s^2] (book: 46.1).
    """

    trim: Any
    pitch_rate_amplitude: float
    heave_amplitude: float


@dataclass(frozen=True, eq=False)
class LinearStage:
    """Linear models along the orbit.

    Attributes
    ----------
    ltp : LTPModel
    floquet : FloquetResult
    averaged : LinearModel
    modes : tuple of Mode
        Modes of the averaged model.
    """

    ltp: Any
    floquet: Any
    averaged: Any
    modes: tuple


@dataclass(frozen=True, eq=False)
class ControlStage:
    """Controllers designed on the linear models (:func:`ornithopter.control.design.design`).

    Attributes
    ----------
    states : tuple of str
        The controlled (reduced) state names: the neutral directions (position, heading,
        crank phase) are removed; a symmetric trim is controlled longitudinally.
    inputs : tuple of str
        The commanded inputs.
    lqr : FlightDesign
        Continuous LQR on the averaged model, its gain held over the stroke; its
        ``multipliers`` are those of the sampled, delayed LTP loop.
    periodic : FlightDesign
        Stroke-synchronous periodic LQR on the sampled, delay-augmented LTP model.
    open_loop_radius : float
        Spectral radius of the sampled open loop over one stroke (controlled states) [-].
    samples : int
        Controller samples per stroke.
    delay : float
        Computation delay of both controllers [s].
    """

    states: tuple[str, ...]
    inputs: tuple[str, ...]
    lqr: Any
    periodic: Any
    open_loop_radius: float
    samples: int
    delay: float


@dataclass(frozen=True, eq=False)
class ClosedLoopStage:
    """Nonlinear simulations from a perturbed trim state
    (:func:`ornithopter.sim.closed_loop.simulate_closed_loop`).

    Attributes
    ----------
    t : numpy.ndarray
        [s].
    open_loop, averaged_lqr, periodic_lqr : mapping of str to numpy.ndarray
        Channels (``theta`` [rad], ``q`` [rad/s], ``airspeed`` [m/s], ``z`` [m],
        ``elevator`` [rad], ``throttle`` [-]) of each run; a run that diverged stops early
        (NaN afterwards).
    perturbation : str
        Description of the initial perturbation.
    final_error : mapping of str to float
        Of each run, the RMS deviation from the orbit's phase-0 state at the last stroke,
        each controlled state divided by its Bryson scale [-] (inf when the run diverged).
    results : mapping of str to ClosedLoopResult
        The runs themselves (``"open loop"``, ``"averaged LQR"``, ``"periodic LQR"``).
    """

    t: np.ndarray
    open_loop: Mapping[str, np.ndarray]
    averaged_lqr: Mapping[str, np.ndarray]
    periodic_lqr: Mapping[str, np.ndarray]
    perturbation: str
    final_error: Mapping[str, float]
    results: Mapping[str, Any]


# ----------------------------------------------------------------------------- stages
def _stage_vehicle(ctx: dict) -> VehicleStage:
    from ornithopter.multibody import MultibodySystem
    from ornithopter.vehicle.analysis import stroke_mass_variation

    veh = ctx["vehicle"]
    sys_ = MultibodySystem(veh)
    var = stroke_mass_variation(veh, sys_.mass_properties, n_phase=48 if ctx["quick"] else 240)
    mass = float(sum(b.mass for b in veh.bodies))
    return VehicleStage(vehicle=veh, total_mass=mass, variation=var)


def _stage_flight(ctx: dict) -> FlightTestStage:
    from ornithopter.aero.wind import dryden_turbulence
    from ornithopter.sim import FlightModel, simulate
    from ornithopter.sim.inputs import design_multisines

    model = ctx.get("model") or FlightModel(ctx["vehicle"])
    ctx["model"] = model
    duration = 4.0 if ctx["quick"] else 10.0
    # the flight test starts on the periodic trim of level flight (the trim stage reuses it):
    # the open-loop vehicle is unstable, so a start off the orbit departs within the record
    sub = ctx["sub"]
    tr = _trim(ctx)
    sub(0.2)
    excited = tuple(k for k in ("throttle", "elevator") if k in model.input_names)
    amps = (0.08, 0.05)[: len(excited)]
    band = (0.3, 3.0)
    design = design_multisines(len(excited), duration, f_min=band[0], f_max=band[1],
                               amplitude=amps, flap_frequency=float(tr.frequency))
    inputs = {name: (lambda t, i=i: design(t)[..., i]) for i, name in enumerate(excited)}
    # symmetric turbulence (no side gusts): the lateral states stay at zero, so the flight
    # test stays a longitudinal one without a pilot
    sigma = (0.3, 0.0, 0.3)
    wind = dryden_turbulence(airspeed=float(tr.airspeed), duration=duration, dt=1e-3,
                             seed=ctx["seed"], sigma=sigma, length=(50.0, 50.0, 50.0))
    controls = {k: float(v) for k, v in tr.controls.items()}
    log = simulate(model, duration, inputs, controls=controls, x0=np.asarray(tr.state0),
                   wind=wind, seed=ctx["seed"], progress=lambda f: sub(0.2 + 0.7 * f))
    return FlightTestStage(log=log, duration=duration, excited=excited,
                           amplitudes=tuple(float(a) for a in amps), band=band,
                           turbulence=sigma, controls=MappingProxyType(controls))


def _sampled(log: Any, names: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray] | None:
    """Rows where every channel in ``names`` is finite: (t, (N, k))."""
    if not all(n in log for n in names):
        return None
    X = np.column_stack([np.asarray(log[n], dtype=float) for n in names])
    ok = np.all(np.isfinite(X), axis=1)
    if ok.sum() < 10:
        return None
    return np.asarray(log["t"], dtype=float)[ok], X[ok]


def _finite_xy(log: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
    y = np.asarray(log[name], dtype=float)
    ok = np.isfinite(y)
    return np.asarray(log["t"], dtype=float)[ok], y[ok]


def _stage_processing(ctx: dict) -> ProcessingStage:
    from ornithopter.data import detect_strokes
    from ornithopter.data.ensemble import phase_average
    from ornithopter.estimation import mekf
    from ornithopter.rotations import quat_conjugate, quat_multiply

    log = ctx["log"]
    model_mag = None
    if ctx.get("model") is not None:
        for spec in ctx["model"].sensors:
            if hasattr(spec, "field_ned"):
                model_mag = np.asarray(spec.field_ned, dtype=float)
    strokes = detect_strokes(log)
    waveforms: dict[str, Any] = {}
    amplitudes: dict[str, float] = {}
    for ch in ("wing_angle_meas", "gyro_y", "acc_z", "acc_x", "q", "wing_angle"):
        if ch not in log:
            continue
        y = np.asarray(log[ch], dtype=float)
        ok = np.isfinite(y)
        if ok.sum() < 20:
            continue
        try:
            wf = phase_average(np.asarray(log["t"])[ok], y[ok], strokes, n_phase=100)
        except OrnithopterError:
            continue
        waveforms[ch] = wf
        amplitudes[ch] = float(np.ravel(wf.amplitude)[0])
    att = err = t_att = None
    imu = _sampled(log, ("gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z"))
    if imu is not None:
        t_imu, X = imu
        mag = mag_ref = None
        if all(k in log for k in ("mag_x", "mag_y", "mag_z")) and model_mag is not None:
            mag = np.column_stack([np.interp(t_imu, *_finite_xy(log, k))
                                   for k in ("mag_x", "mag_y", "mag_z")])
            mag_ref = model_mag
        att = mekf(t_imu, X[:, :3], X[:, 3:], mag, mag_ref=mag_ref, strokes=strokes)
        if all(k in log for k in ("q0", "q1", "q2", "q3")):
            qt = np.column_stack([np.interp(att.t, log["t"], log[k])
                                  for k in ("q0", "q1", "q2", "q3")])
            qt /= np.linalg.norm(qt, axis=1, keepdims=True)
            dq = quat_multiply(quat_conjugate(qt), att.q)
            err = 2.0 * np.arctan2(np.linalg.norm(dq[:, 1:], axis=1), np.abs(dq[:, 0]))
            t_att = np.asarray(att.t)
    return ProcessingStage(strokes=strokes, waveforms=MappingProxyType(waveforms),
                           amplitudes=MappingProxyType(amplitudes), attitude=att,
                           attitude_error=err, t_attitude=t_att)


def _r2(z: np.ndarray, zhat: np.ndarray) -> float:
    z = np.asarray(z, dtype=float)
    return float(1.0 - np.sum((z - zhat) ** 2) / np.sum((z - z.mean()) ** 2))


def _wing_angle_sensor(model: Any, log: Any) -> tuple[str, float]:
    """The wing-angle channel that times the strokes and its delay at the flapping frequency.

    The measured channel (``wing_angle_meas``) lags the wing by the sensor's transport delay
    plus the phase delay of its Butterworth anti-alias filter at the stroke frequency f,
    -arg H(j 2 pi f) / (2 pi f) (analog prototype; Oppenheim & Schafer, *Discrete-Time
    Signal Processing*, 3rd ed., §5.1.1); the true ``wing_angle`` of a simulation has none.
    """
    from scipy import signal

    if "wing_angle_meas" in log and np.any(np.isfinite(log["wing_angle_meas"])):
        spec = next((s.channel for s in model.sensors if hasattr(s, "measure")), None)
        if spec is None:
            return "wing_angle_meas", 0.0
        delay = float(spec.delay)
        if spec.cutoff > 0:
            w = 2.0 * np.pi * float(model.vehicle.stroke.frequency)
            b, a = signal.butter(spec.order, 2.0 * np.pi * spec.cutoff, analog=True)
            h = signal.freqs(b, a, [w])[1][0]
            delay += float(-np.angle(h) / w)
        return "wing_angle_meas", delay
    return "wing_angle", 0.0


def _identify_drive(log: Any, model: Any, truth: bool) -> IdentifiedModel:
    """Flapping drive by output error on the stroke timing (sysid.workflows.identify_drive)."""
    from ornithopter.sysid.workflows import identify_drive

    channel, delay = _wing_angle_sensor(model, log)
    res = identify_drive(log, wing_channel=channel, edge_delay=delay)
    drive = model.actuators.drive
    edges = res.stroke_edges
    return IdentifiedModel(
        key="drive", title="Flapping drive: throttle to flapping frequency (first-order lag)",
        method="output error on the stroke timing (maximum likelihood, Gauss–Newton)",
        names=("gain", "offset", "tau"), units=("Hz", "Hz", "s"), estimates=res.theta,
        std_err=np.asarray(res.std_err, dtype=float),
        truth=np.array([drive.gain, drive.offset, drive.time_constant]) if truth else None,
        r2=float(res.oe.fit.r2[0]), t=0.5 * (edges[:-1] + edges[1:]),
        measured=res.stroke_frequency, predicted=res.model_frequency,
        output="stroke-mean flapping frequency [Hz]", x_label="stroke mid-time [s]",
        note=f"{edges.size - 1} strokes timed on {channel} (its delay "
             f"{1e3 * delay:.2f} ms at the flapping frequency subtracted); model "
             "τ df/dt = offset + gain·throttle − f integrated exactly between samples, "
             f"started from equation error; {res.oe.iterations} iterations, converged: "
             f"{bool(res.oe.converged)}; Cramér–Rao bounds corrected for coloured residuals")


def _identify_servo(log: Any, model: Any, rng: np.random.Generator | None
                    ) -> IdentifiedModel:
    """Tail pitch servo by equation error then output error (identify_servo)."""
    from ornithopter.sysid.workflows import identify_servo

    angle = "tail_pitch"
    if rng is not None:  # a simulated flight: a servo potentiometer with 2 mrad white noise
        angle = "tail_pitch_pot"
        x = np.asarray(log["tail_pitch"], dtype=float)
        log = log.with_channels({angle: x + 0.002 * rng.standard_normal(x.size)},
                                units={angle: "rad"})
    res = identify_servo(log, command="elevator", angle=angle)
    servo = next((s for s in model.actuators.servos if s.input == "elevator"), None)
    truth = None if servo is None or rng is None else np.array(
        [servo.natural_frequency, servo.damping_ratio])
    return IdentifiedModel(
        key="servo", title="Tail pitch servo: command to tail angle (second order)",
        method="output error (maximum likelihood, Gauss–Newton), equation-error start",
        names=("omega_n", "zeta"), units=("rad/s", "-"),
        estimates=np.array([res.natural_frequency, res.damping_ratio]),
        std_err=np.asarray(res.std_err, dtype=float), truth=truth,
        r2=float(res.oe.fit.r2[0]), t=res.t, measured=res.angle, predicted=res.model_angle,
        output="tail pitch [rad]",
        note=f"equation-error start ωn {res.wn_equation_error:.4g} rad/s, ζ "
             f"{res.zeta_equation_error:.3g}; {res.oe.iterations} iterations, converged: "
             f"{bool(res.oe.converged)}" + ("; angle from a simulated potentiometer with "
                                            "2 mrad white noise" if rng is not None else ""))


_WING_VARIABLES = ("wing_angle", "wing_rate", "q", "alpha")


def _identify_wings(log: Any, model: Any, outputs: tuple[str, ...] = ("CZ", "Cm")
                    ) -> list[IdentifiedModel]:
    """Lumped wing coefficients by inverse multibody dynamics and stepwise regression
    (identify_wing) on the first 70 % of the record, validated on the last 30 %."""
    from ornithopter.aero.regression import OUTPUTS
    from ornithopter.sysid.workflows import identify_wing, monomial_candidates, wing_loads

    t = np.asarray(log["t"], dtype=float)
    dt = float(np.median(np.diff(t)))
    step = max(1, round(0.005 / dt))  # 200 Hz, the IMU rate
    lg = log.resample(t[(t >= t[0] + 0.2)][::step])  # without the launch transient
    accel = "log" if all(c in lg for c in ("udot", "vdot", "wdot", "pdot", "qdot", "rdot")) \
        else "differentiate"
    n = lg.t.size
    t_cut = float(lg.t[int(0.7 * n)])
    fit_log, val_log = lg.slice(None, t_cut), lg.slice(t_cut, None)
    res = identify_wing(fit_log, model, outputs=outputs, variables=_WING_VARIABLES,
                        accelerations=accel)
    val = wing_loads(val_log, model, accelerations=accel)
    cand = monomial_candidates({v: val.variables[v] for v in _WING_VARIABLES}, max_order={},
                               total_order=2)
    models = []
    for out, r in zip(res.outputs, res.results):
        fit = r.fit
        X = np.column_stack([np.ones(val.t.size) if name == "bias" else
                             cand.matrix[:, cand.names.index(name)] for name in fit.names])
        z = val.coefficients[:, OUTPUTS.index(out)]
        pred = X @ np.asarray(fit.theta, dtype=float)
        models.append(IdentifiedModel(
            key=f"wing_{out}", title=f"Wing {out} (lumped, from the inverse dynamics)",
            method="stepwise regression (partial F, minimum PSE)", names=tuple(fit.names),
            units=tuple("-" for _ in fit.names), estimates=np.asarray(fit.theta, dtype=float),
            std_err=np.asarray(fit.std_err_corrected, dtype=float), truth=None,
            r2=float(fit.r2), t=val.t, measured=z, predicted=pred, output=f"{out} [-]",
            note=f"wing loads = M v̇ + C v + g on the fuselage rows minus the tail model, "
                 f"at 200 Hz; selected {len(r.selected)} of {len(r.candidates)} candidates "
                 f"(polynomials of order 2 in wing angle, wing rate, q, α); PSE {r.pse:.3g}; "
                 f"validation R² on the last 30 % of the record {_r2(z, pred):.3f} (shown). "
                 "The truth is the strip model, which has no coefficients to compare."))
    return models


def _identify_tail(vehicle: Any, seed: int, coefficient: str) -> IdentifiedModel:
    """Tail polynomial from a simulated wind-tunnel sweep (ornithopter.sysid.workflows)."""
    from ornithopter.sysid.workflows import identify_tail, wind_tunnel_sweep

    data = wind_tunnel_sweep(vehicle, seed=seed)
    res = identify_tail(data, outputs=(coefficient,)).results[0]
    z = data.coefficient(coefficient)
    pred = z - np.asarray(res.fit.residuals)
    true = data.coefficient(coefficient, true=True)
    rms_true = float(np.sqrt(np.mean((pred - true) ** 2)))
    rms_noise = float(np.sqrt(np.mean((z - true) ** 2)))
    return IdentifiedModel(
        key=f"tail_{coefficient}", title=f"Tail {coefficient} polynomial (wind-tunnel sweep)",
        method="stepwise regression (partial F, minimum PSE) on balance data",
        names=tuple(res.fit.names), units=tuple("-" for _ in res.fit.names),
        estimates=np.asarray(res.fit.theta, dtype=float),
        std_err=np.asarray(res.fit.std_err_corrected, dtype=float), truth=None,
        r2=float(res.fit.r2), t=np.arange(z.size, dtype=float), measured=z, predicted=pred,
        output=f"{coefficient} [-]", x_label="sweep sample [-]",
        note=f"{z.size} balance readings over α, β and V; the model's RMS error to the "
             f"noise-free flat-plate truth {rms_true:.3g} vs the balance noise {rms_noise:.3g} "
             "(the truth is not a polynomial: its coefficients have no true values)")


def _stage_identification(ctx: dict) -> IdentificationStage:
    from ornithopter.sim import FlightModel

    log = ctx["log"]
    simulated = "res_flight" in ctx
    model = ctx.get("model") or FlightModel(ctx["vehicle"])
    rng = np.random.default_rng(ctx["seed"] + 1) if simulated else None
    models: list[IdentifiedModel] = []
    skipped: list[str] = []
    wing_angle = "wing_angle_meas" if "wing_angle_meas" in log else "wing_angle"
    jobs: list[tuple[str, tuple[str, ...], Callable[[], list[IdentifiedModel]]]] = [
        ("flapping drive", ("t", "throttle", wing_angle),
         lambda: [_identify_drive(log, model, simulated)]),
        ("tail pitch servo", ("t", "elevator", "tail_pitch"),
         lambda: [_identify_servo(log, model, rng)]),
        ("wing CZ and Cm", ("t", "q0", "u", "q", "airspeed", "alpha", wing_angle),
         lambda: _identify_wings(log, model)),
    ]
    if simulated:
        jobs += [("tail Z force (wind tunnel)", (),
                  lambda: [_identify_tail(ctx["vehicle"], ctx["seed"], "CZ")]),
                 ("tail pitching moment (wind tunnel)", (),
                  lambda: [_identify_tail(ctx["vehicle"], ctx["seed"], "Cm")])]
    for i, (what, need, job) in enumerate(jobs):
        missing = [c for c in need if c not in log]
        if missing:
            skipped.append(f"{what}: the log has no {', '.join(missing)}")
        else:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    models.extend(job())
            except (OrnithopterError, np.linalg.LinAlgError, ValueError) as exc:
                skipped.append(f"{what}: {type(exc).__name__}: {exc}")
        ctx["sub"]((i + 1) / len(jobs))
    return IdentificationStage(models=tuple(models), skipped=tuple(skipped))


def _trim(ctx: dict) -> Any:
    """The periodic trim of level flight (computed once: the flight test starts on it)."""
    from ornithopter.linear import trim as trim_fn

    if "periodic_trim" not in ctx:
        try:
            ctx["periodic_trim"] = trim_fn(ctx["model"], n_steps=100 if ctx["quick"] else 200)
        except Exception as exc:  # both stages that need it report the same failure
            ctx["periodic_trim"] = exc
    if isinstance(ctx["periodic_trim"], Exception):
        raise ctx["periodic_trim"]
    return ctx["periodic_trim"]


def _stage_trim(ctx: dict) -> TrimStage:
    tr = _trim(ctx)
    orbit = tr.orbit
    q_amp = float(0.5 * np.ptp(np.asarray(orbit["gyro_y"])))
    a_amp = float(0.5 * np.ptp(np.asarray(orbit["acc_z"])))
    return TrimStage(trim=tr, pitch_rate_amplitude=q_amp, heave_amplitude=a_amp)


def _stage_linear(ctx: dict) -> LinearStage:
    import ornithopter.linear as lin

    try:
        from ornithopter.linear.linearization import linearize
    except ModuleNotFoundError as exc:
        raise _Skip("ornithopter.linear.linearization is not available yet") from exc
    tr = ctx["trim"]
    ltp = linearize(ctx["model"], tr)
    fl = lin.floquet(ltp, n_steps=4 * ltp.n_t)
    avg = ltp.averaged()
    return LinearStage(ltp=ltp, floquet=fl, averaged=avg, modes=tuple(lin.modes(avg)))


#: Controller samples per stroke (the avionics rate is this times the flapping frequency).
_SAMPLES = 20


def _stage_control(ctx: dict) -> ControlStage:
    from ornithopter.control.design import design

    model, tr = ctx["model"], ctx["trim"]
    ltp = ctx["linear"].ltp
    avg = design(model, tr, ltp, "lqr", samples_per_stroke=_SAMPLES)
    ctx["sub"](0.5)
    per = design(model, tr, ltp, "periodic", samples_per_stroke=_SAMPLES)
    return ControlStage(states=avg.feedback.states, inputs=avg.feedback.inputs, lqr=avg,
                        periodic=per, open_loop_radius=avg.open_loop_radius,
                        samples=_SAMPLES, delay=float(avg.feedback.delay))


def _stage_closed_loop(ctx: dict) -> ClosedLoopStage:
    from ornithopter.control.design import BRYSON
    from ornithopter.sim.closed_loop import SampledFeedback, reduced_names, simulate_closed_loop

    model, tr = ctx["model"], ctx["trim"]
    ctl: ControlStage = ctx["control"]
    names = reduced_names(model)
    dx0 = np.zeros(len(names))
    dx0[names.index("w")] = 1.0
    dx0[names.index("att_y")] = 0.1
    n_strokes = 8 if ctx["quick"] else 20
    duration = n_strokes * float(tr.period) + 1e-9
    fb = ctl.lqr.feedback
    open_loop = SampledFeedback(np.zeros((len(fb.inputs), len(fb.states))), fb.states,
                                fb.inputs, fb.samples_per_stroke, delay=fb.delay,
                                name="open loop")
    scale = np.array([BRYSON[s] for s in fb.states])
    results, errors = {}, {}
    for label, feedback in (("open loop", open_loop), ("averaged LQR", fb),
                            ("periodic LQR", ctl.periodic.feedback)):
        r = simulate_closed_loop(model, feedback, duration, trim=tr, dx0=dx0,
                                 seed=ctx["seed"])
        e = r.stroke_error(scale)
        results[label] = r
        errors[label] = float(e[-1]) if e.size and not r.diverged and np.isfinite(e[-1]) \
            else float("inf")
        ctx["sub"](len(results) / 3)
    t = max((np.asarray(r.log.t) for r in results.values()), key=len)
    runs = {}
    for label, r in results.items():
        ch = {}
        for key, name in (("theta", "theta"), ("q", "q"), ("airspeed", "airspeed"), ("z", "z"),
                          ("throttle", "throttle"), ("elevator", "elevator")):
            y = np.full(t.size, np.nan)  # a diverged run stops early: NaN afterwards
            v = np.asarray(r.log[name], dtype=float)
            y[:v.size] = v
            ch[key] = y
        runs[label] = MappingProxyType(ch)
    return ClosedLoopStage(
        t=t, open_loop=runs["open loop"], averaged_lqr=runs["averaged LQR"],
        periodic_lqr=runs["periodic LQR"],
        perturbation="δw = +1 m/s and a nose-up attitude error of 0.1 rad from the trim "
                     f"state at phase 0; {n_strokes} strokes; controller at {ctl.samples} "
                     f"samples per stroke, zero-order hold after a {1e3 * ctl.delay:.2f} ms "
                     "computation delay",
        final_error=MappingProxyType(errors), results=MappingProxyType(results))


class _Skip(Exception):
    """A stage whose inputs or capability are missing."""


# ----------------------------------------------------------------------------- runner
_ProgressFn = Callable[[str, str, float], None]


def _run(key: str, fn: Callable[[dict], Any], ctx: dict, progress: _ProgressFn | None,
         needs: tuple[str, ...] = ()) -> StageResult:
    title = dict(STAGES)[key]
    t0 = time.perf_counter()

    def sub(frac: float) -> None:
        if progress is not None:
            progress(key, title, min(max(float(frac), 0.0), 1.0))

    ctx["sub"] = sub
    sub(0.0)
    missing = [n for n in needs if ctx.get(n) is None]
    if missing:
        res = StageResult(key, title, "skipped", 0.0,
                          f"needs the {', '.join(missing)} stage, which did not succeed")
    else:
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                value = fn(ctx)
            notes = "; ".join(sorted({f"{w.category.__name__}: {w.message}"
                                      for w in caught}))[:600]
            res = StageResult(key, title, "ok", time.perf_counter() - t0, notes, value)
            ctx[f"res_{key}"] = value
        except _Skip as exc:
            res = StageResult(key, title, "skipped", time.perf_counter() - t0, str(exc))
        except KeyboardInterrupt:
            raise
        except Exception as exc:  # a stage's failure is reported, the others continue
            msg = f"{type(exc).__name__}: {exc}".splitlines()[0][:400]
            res = StageResult(key, title, "failed", time.perf_counter() - t0, msg)
    sub(1.0)
    return res


def run_pipeline(vehicle: Any = None, *, log: Any = None, quick: bool = False, seed: int = 0,
                 progress: _ProgressFn | None = None) -> PipelineResult:
    """Run the end-to-end job (module docstring) and return every stage's result.

    Parameters
    ----------
    vehicle : Vehicle or path, optional
        The vehicle (default: the embedded Slow Hawk II-class default).
    log : FlightLog or path, optional
        A user's flight log: only processing and identification run, on it (the
        ``ornithopter demo --log FILE`` job).
    quick : bool
        The short version (4 s flight, coarser grids; about 30 s in all).
    seed : int
        Seed of the turbulence and the sensor noise.
    progress : callable, optional
        ``progress(key, title, fraction)`` as each stage advances (fraction 0-1).

    Returns
    -------
    PipelineResult

    Raises
    ------
    ModelError
        On bad arguments (a failing stage does not raise: it is recorded).
    VehicleError, LogError
        When the vehicle or log file cannot be read.
    """
    from ornithopter.vehicle import Vehicle, load_vehicle

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ModelError(f"seed must be a non-negative integer, got {seed!r}")
    if progress is not None and not callable(progress):
        raise ModelError("progress must be callable")
    t_start = time.perf_counter()
    if vehicle is None or isinstance(vehicle, (str, Path)):
        veh = load_vehicle(vehicle)
    elif isinstance(vehicle, Vehicle):
        veh = vehicle
    else:
        raise ModelError(f"vehicle must be a Vehicle or a path, got {type(vehicle).__name__}")
    ctx: dict[str, Any] = {"vehicle": veh, "quick": bool(quick), "seed": int(seed)}
    stages: list[StageResult] = []
    if log is not None:
        from ornithopter.data import read_log
        from ornithopter.log import FlightLog

        user_log = log if isinstance(log, FlightLog) else read_log(log)
        ctx["log"] = user_log
        source = str(log) if not isinstance(log, FlightLog) else "a FlightLog"
        stages.append(_run("processing", _stage_processing, ctx, progress))
        stages.append(_run("identification", _stage_identification, ctx, progress))
    else:
        source = "embedded default vehicle" if vehicle is None else str(
            getattr(veh, "source", "") or "a Vehicle")
        stages.append(_run("vehicle", _stage_vehicle, ctx, progress))
        stages.append(_run("flight", _stage_flight, ctx, progress))
        if ctx.get("res_flight") is not None:
            ctx["log"] = ctx["res_flight"].log
        stages.append(_run("processing", _stage_processing, ctx, progress, ("log",)))
        stages.append(_run("identification", _stage_identification, ctx, progress, ("log",)))
        if ctx.get("model") is None:
            try:
                from ornithopter.sim import FlightModel

                ctx["model"] = FlightModel(veh)
            except OrnithopterError:
                pass
        stages.append(_run("trim", _stage_trim, ctx, progress, ("model",)))
        if ctx.get("res_trim") is not None:
            ctx["trim"] = ctx["res_trim"].trim
        stages.append(_run("linear", _stage_linear, ctx, progress, ("trim",)))
        ctx["linear"] = ctx.get("res_linear")
        stages.append(_run("control", _stage_control, ctx, progress, ("linear",)))
        ctx["control"] = ctx.get("res_control")
        stages.append(_run("closed_loop", _stage_closed_loop, ctx, progress, ("control",)))
    return PipelineResult(stages=tuple(stages), quick=bool(quick), seed=int(seed),
                          seconds=time.perf_counter() - t_start, source=source)
