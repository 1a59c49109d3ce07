"""The end-to-end job behind ``ornithopter demo``: from a vehicle file to a feedback controller.

Stages (SPEC §1; Grauer & Hubbard 2013, chapters 2-8, in the book's order):

1. ``vehicle``    the vehicle and its mass properties over one stroke (SPEC §2 figures);
2. ``flight``     a simulated flight test: orthogonal phase-optimised multisines on the
                  throttle and the tail pitch (Morelli 2003), symmetric Dryden turbulence and
                  the vehicle's sensor models with noise (SPEC §3-4);
3. ``processing`` stroke detection, phase-averaged (ensemble) waveforms with ±σ bands and
                  attitude from the multiplicative EKF with the stroke-mean reference (SPEC §5);
4. ``identification`` actuator (flapping drive: equation error; tail servo: output error with
                  Cramér–Rao bounds), tail polynomial from a simulated wind-tunnel sweep and
                  the lumped aerodynamic force and moment from the flight (stepwise
                  regression with PSE), identified vs true where the truth is known (SPEC §6);
5. ``trim``       the periodic trim of level flight (SPEC §7);
6. ``linear``     the LTP model along the orbit, Floquet multipliers, the averaged model and
                  its modes;
7. ``control``    LQR on the averaged model and stroke-synchronous periodic LQR on the lifted
                  LTP model, with closed-loop multipliers;
8. ``closed_loop`` nonlinear simulations from a perturbed state, open and closed loop.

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

#: Hand-tuned cruise of the embedded default (the starting state of the flight test):
#: throttle [-], tail pitch and roll commands [rad], airspeed [m/s], pitch angle [rad].
FLIGHT_TEST_CRUISE = MappingProxyType(
    {"throttle": 0.8, "elevator": -0.25, "rudder": 0.0, "airspeed": 5.0, "pitch": 0.4}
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
        Baseline controls.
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
        "equation error (lesq)", "output error", "stepwise regression (PSE)".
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
    """Controllers designed on the linear models.

    Attributes
    ----------
    states : tuple of str
        The controlled (reduced) state names: the neutral directions (position, heading,
        crank phase) are removed.
    lqr : LQRResult
        On the averaged model.
    periodic : PeriodicLQR
        Stroke-synchronous periodic LQR on the lifted LTP model.
    averaged_gain_multipliers : numpy.ndarray
        Closed-loop Floquet multipliers of the LTP model with the averaged LQR gain.
    open_loop_radius : float
        Spectral radius of the open-loop monodromy (reduced states) [-].
    samples : int
        Controller samples per stroke.
    """

    states: tuple[str, ...]
    lqr: Any
    periodic: Any
    averaged_gain_multipliers: np.ndarray
    open_loop_radius: float
    samples: int


@dataclass(frozen=True, eq=False)
class ClosedLoopStage:
    """Nonlinear simulations from a perturbed trim state.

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
        RMS over the last stroke of each run of the deviation from the orbit, each
        controlled state divided by its Bryson scale [-] (inf when the run diverged).
    """

    t: np.ndarray
    open_loop: Mapping[str, np.ndarray]
    averaged_lqr: Mapping[str, np.ndarray]
    periodic_lqr: Mapping[str, np.ndarray]
    perturbation: str
    final_error: Mapping[str, float]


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
    cruise = FLIGHT_TEST_CRUISE
    excited = tuple(k for k in ("throttle", "elevator") if k in model.input_names)
    amps = (0.08, 0.05)[: len(excited)]
    band = (0.3, 3.0)
    design = design_multisines(len(excited), duration, f_min=band[0], f_max=band[1],
                               amplitude=amps, flap_frequency=model.vehicle.stroke.frequency)
    inputs = {name: (lambda t, i=i: design(t)[..., i]) for i, name in enumerate(excited)}
    # symmetric turbulence (no side gusts): the lateral states stay at zero, so the flight
    # test stays a longitudinal one without a pilot (the open-loop vehicle is unstable)
    sigma = (0.3, 0.0, 0.3)
    wind = dryden_turbulence(airspeed=cruise["airspeed"], duration=duration, dt=1e-3,
                             seed=ctx["seed"], sigma=sigma, length=(50.0, 50.0, 50.0))
    controls = {k: float(cruise[k]) for k in model.input_names if k in cruise}
    servo_u = [controls.get(s.input, 0.0) for s in model.actuators.servos]
    x0 = model.initial_state(airspeed=cruise["airspeed"], pitch=cruise["pitch"],
                             throttle=cruise["throttle"], servo_u=servo_u)
    sub = ctx["sub"]
    log = simulate(model, duration, inputs, controls=controls, x0=x0, wind=wind,
                   seed=ctx["seed"], progress=lambda f: sub(0.9 * f))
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


def _identify_drive(log: Any, model: Any, rng: np.random.Generator) -> IdentifiedModel:
    """Flapping drive df/dt = (offset + gain·throttle − f)/τ by equation error."""
    from ornithopter.data.signal import smooth_derivative
    from ornithopter.sysid import lesq

    t = np.asarray(log["t"], dtype=float)
    # a tachometer channel: the drive frequency with 0.02 Hz white noise (seeded)
    f = np.asarray(log["flap_freq"], dtype=float) + 0.02 * rng.standard_normal(t.size)
    th = np.asarray(log["throttle"], dtype=float)
    step = 5  # 200 Hz
    t, f, th = t[::step], f[::step], th[::step]
    dt = float(t[1] - t[0])
    fdot = smooth_derivative(f, dt, method="savgol", window=0.15, polyorder=3)
    keep = slice(20, -20)
    X = np.column_stack([th, f, np.ones_like(f)])[keep]
    fit = lesq(X, fdot[keep], names=("throttle", "f", "bias"))
    a, b, c = fit.theta
    cov = fit.cov_corrected
    tau = -1.0 / b
    gain = -a / b
    offset = -c / b
    # first-order propagation of the covariance to (tau, gain, offset)
    J = np.array([[0.0, 1.0 / b**2, 0.0],
                  [-1.0 / b, a / b**2, 0.0],
                  [0.0, c / b**2, -1.0 / b]])
    se = np.sqrt(np.diag(J @ cov @ J.T))
    drive = model.actuators.drive if model is not None else None
    truth = None if drive is None else np.array([drive.time_constant, drive.gain,
                                                 drive.offset])
    return IdentifiedModel(
        key="drive", title="Flapping drive: throttle to flapping frequency (first-order lag)",
        method="equation error (lesq) on the smoothed derivative",
        names=("tau", "gain", "offset"), units=("s", "Hz", "Hz"),
        estimates=np.array([tau, gain, offset]), std_err=se, truth=truth, r2=float(fit.r2),
        t=t[keep], measured=fdot[keep], predicted=X @ fit.theta, output="df/dt [Hz/s]",
        note="regression df/dt = a·throttle + b·f + c; τ = −1/b, gain = −a/b, offset = −c/b; "
             "Cramér–Rao bounds corrected for coloured residuals and propagated to first order")


def _identify_servo(log: Any, model: Any, rng: np.random.Generator) -> IdentifiedModel:
    """Tail pitch servo x'' + 2ζω x' + ω² x = ω² u by output error."""
    from ornithopter.sysid import LinearStateSpaceModel, Manoeuvre, output_error

    t = np.asarray(log["t"], dtype=float)
    step = 1  # every sample: the model holds u over each interval (zero-order hold)
    t = t[::step]
    u = np.asarray(log["elevator"], dtype=float)[::step]
    x = np.asarray(log["tail_pitch"], dtype=float)[::step]
    # a servo potentiometer with 2 mrad white noise (seeded)
    y = x + 0.002 * rng.standard_normal(t.size)
    u0 = float(u[0])

    def matrices(theta: np.ndarray):
        wn, zeta = theta
        A = np.array([[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]])
        B = np.array([[0.0], [wn * wn]])
        return A, B, np.array([[1.0, 0.0]]), np.zeros((1, 1))

    man = Manoeuvre(t=t - t[0], u=(u - u0)[:, None], y=(y - u0)[:, None],
                    x0=np.array([x[0] - u0, 0.0]), name="flight test")
    ssm = LinearStateSpaceModel(matrices, 2, 2, names=("omega_n", "zeta"))
    # (omega_n, zeta) and (-omega_n, -zeta) give the same model: bound them positive
    res = output_error(ssm, man, np.array([20.0, 1.0]), names=("omega_n", "zeta"),
                       bounds=(np.array([1.0, 0.05]), np.array([1000.0, 5.0])))
    pred = np.asarray(res.outputs[0] if isinstance(res.outputs, (list, tuple))
                      else res.outputs).reshape(-1) + u0
    servo = None
    if model is not None:
        for s in model.actuators.servos:
            if s.input == "elevator":
                servo = s
    truth = None if servo is None else np.array([servo.natural_frequency, servo.damping_ratio])
    return IdentifiedModel(
        key="servo", title="Tail pitch servo: command to tail angle (second order)",
        method="output error (maximum likelihood, Gauss–Newton)",
        names=("omega_n", "zeta"), units=("rad/s", "-"),
        estimates=np.asarray(res.theta, dtype=float),
        std_err=np.asarray(res.std_err_corrected, dtype=float), truth=truth,
        r2=_r2(y, pred), t=t, measured=y, predicted=pred, output="tail pitch [rad]",
        note=f"{res.iterations} iterations, converged: {bool(res.converged)}")


def _identify_wing(log: Any, channel: str, unit: str) -> IdentifiedModel:
    """Lumped wing-force regression (SPEC §2 structure) by stepwise regression with PSE."""
    from ornithopter.sysid import polynomial_candidates, stepwise

    t = np.asarray(log["t"], dtype=float)
    step = 10
    sl = slice(200, None, step)  # skip the launch transient
    t = t[sl]
    V = np.asarray(log["airspeed"], dtype=float)[sl]
    qbar = 0.5 * np.asarray(log["rho"], dtype=float)[sl] * V**2 if "rho" in log else V**2
    z = np.asarray(log[channel], dtype=float)[sl] / qbar  # per unit dynamic pressure [m^2]
    variables = {"wing_angle": np.asarray(log["wing_angle"], dtype=float)[sl],
                 "wing_rate": np.asarray(log["wing_rate"], dtype=float)[sl],
                 "q": np.asarray(log["q"], dtype=float)[sl],
                 "alpha": np.asarray(log["alpha"], dtype=float)[sl]}
    n = t.size
    n_fit = int(0.7 * n)
    cand = polynomial_candidates({k: v[:n_fit] for k, v in variables.items()}, 2)
    res = stepwise(cand, z[:n_fit])
    fit = res.fit
    # validation on the last 30 % with the selected structure
    cand_all = polynomial_candidates(variables, 2)
    cols = [cand_all.names.index(s) for s in res.selected]
    X = np.column_stack([np.ones(n), *(cand_all.matrix[:, c] for c in cols)])
    pred = X @ fit.theta
    r2_val = _r2(z[n_fit:], pred[n_fit:])
    names = tuple(fit.names)
    return IdentifiedModel(
        key=f"wing_{channel}", title=f"Aerodynamic {channel} per unit dynamic pressure",
        method="stepwise regression (partial F, minimum PSE)",
        names=names, units=tuple("m^2" if unit == "N" else "m^3" for _ in names),
        estimates=np.asarray(fit.theta, dtype=float),
        std_err=np.asarray(fit.std_err_corrected, dtype=float), truth=None,
        r2=float(fit.r2), t=t[n_fit:], measured=z[n_fit:], predicted=pred[n_fit:],
        output=f"{channel} / q̄ [{'m^2' if unit == 'N' else 'm^3'}]",
        note=f"selected {len(res.selected)} of {len(res.candidates)} candidates (polynomials "
             f"of order 2 in wing angle, wing rate, q, α); PSE {res.pse:.3g}; "
             f"validation R² on the last 30 % of the record {r2_val:.3f}. The truth is the "
             "strip model, which has no coefficients to compare.")


def _identify_tail(vehicle: Any, seed: int, coefficient: str) -> IdentifiedModel:
    """Tail polynomial from a simulated wind-tunnel sweep (ornithopter.sysid.workflows)."""
    from ornithopter.sysid.workflows import identify_tail, wind_tunnel_sweep

    data = wind_tunnel_sweep(vehicle, seed=seed)
    res = identify_tail(data, outputs=(coefficient,)).results[0]
    cols = ("CX", "CY", "CZ", "Cl", "Cm", "Cn")
    j = cols.index(coefficient)
    z = np.asarray(data.coefficients)[:, j]
    pred = z - np.asarray(res.fit.residuals)
    true = np.asarray(data.true_coefficients)[:, j]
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
    log = ctx["log"]
    model = ctx.get("model")
    rng = np.random.default_rng(ctx["seed"] + 1)
    models: list[IdentifiedModel] = []
    skipped: list[str] = []
    jobs: list[tuple[str, tuple[str, ...], Callable[[], IdentifiedModel]]] = [
        ("flapping drive", ("t", "flap_freq", "throttle"),
         lambda: _identify_drive(log, model, rng)),
        ("tail pitch servo", ("t", "elevator", "tail_pitch"),
         lambda: _identify_servo(log, model, rng)),
        ("wing Z force", ("t", "aero_fz", "airspeed", "wing_angle", "wing_rate", "q", "alpha"),
         lambda: _identify_wing(log, "aero_fz", "N")),
        ("wing pitching moment", ("t", "aero_my", "airspeed", "wing_angle", "wing_rate", "q",
                                  "alpha"),
         lambda: _identify_wing(log, "aero_my", "N m")),
    ]
    if ctx.get("vehicle") is not None and "res_flight" in ctx:
        jobs += [("tail Z force (wind tunnel)", (),
                  lambda: _identify_tail(ctx["vehicle"], ctx["seed"], "CZ")),
                 ("tail pitching moment (wind tunnel)", (),
                  lambda: _identify_tail(ctx["vehicle"], ctx["seed"], "Cm"))]
    for i, (what, need, job) in enumerate(jobs):
        missing = [c for c in need if c not in log]
        if missing:
            skipped.append(f"{what}: the log has no {', '.join(missing)}")
        else:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    models.append(job())
            except (OrnithopterError, np.linalg.LinAlgError, ValueError) as exc:
                skipped.append(f"{what}: {type(exc).__name__}: {exc}")
        ctx["sub"]((i + 1) / len(jobs))
    return IdentificationStage(models=tuple(models), skipped=tuple(skipped))


def _stage_trim(ctx: dict) -> TrimStage:
    from ornithopter.linear import trim as trim_fn

    model = ctx["model"]
    tr = trim_fn(model, n_steps=100 if ctx["quick"] else 200)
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


_LONGITUDINAL = ("att_y", "u", "w", "q", "flap_freq", "tail_pitch_servo_pos",
                 "tail_pitch_servo_rate")
_LATERAL = ("att_x", "v", "p", "r", "tail_roll_servo_pos", "tail_roll_servo_rate")
#: Bryson's rule: the largest acceptable deviation of each controlled state / input.
_BRYSON = {"att_x": 0.1, "att_y": 0.1, "u": 1.0, "v": 1.0, "w": 1.0, "p": 1.0, "q": 1.0,
           "r": 1.0, "flap_freq": 1.0, "tail_pitch_servo_pos": 0.2,
           "tail_pitch_servo_rate": 5.0, "tail_roll_servo_pos": 0.2,
           "tail_roll_servo_rate": 5.0, "throttle": 0.2, "elevator": 0.2, "rudder": 0.2}


def _controlled(ctx: dict, ltp: Any) -> tuple[list[int], list[int]]:
    """Controlled states and inputs: the neutral directions (position, heading, crank phase)
    are dropped; a symmetric trim is controlled longitudinally (throttle, elevator)."""
    sym = bool(getattr(ctx.get("trim"), "symmetric", False))
    want = _LONGITUDINAL if sym else (*_LONGITUDINAL, *_LATERAL)
    keep = [i for i, n in enumerate(ltp.state_names) if n in want]
    u_keep = [i for i, n in enumerate(ltp.input_names) if not (sym and n == "rudder")]
    return keep, u_keep


def _stage_control(ctx: dict) -> ControlStage:
    from ornithopter.control import closed_loop_multipliers, lqr, periodic_lqr
    from ornithopter.linear import LTPModel, discretize, floquet_multipliers

    lin: LinearStage = ctx["linear"]
    ltp = lin.ltp
    keep, u_keep = _controlled(ctx, ltp)
    names = tuple(ltp.state_names[i] for i in keep)
    inputs = tuple(ltp.input_names[i] for i in u_keep)
    A = ltp.A[:, keep][:, :, keep]
    B = ltp.B[:, keep][:, :, u_keep]
    red = LTPModel(A, B, ltp.period, state_names=names, input_names=inputs,
                   independent_variable=ltp.independent_variable)
    avg = red.averaged()
    Q = np.array([1.0 / _BRYSON[n] ** 2 for n in names])
    R = np.array([1.0 / _BRYSON[n] ** 2 for n in inputs])
    lq = lqr(avg, Q, R)
    samples = 20
    plant = discretize(red, n_samples=samples)
    h = red.period / samples
    plq = periodic_lqr(plant, Q * h, R * h, method="lifted")
    n, m = avg.n_states, avg.n_inputs
    mu_avg = closed_loop_multipliers(plant, np.broadcast_to(lq.K, (samples, m, n)))
    mu_open = floquet_multipliers(red.A_at, red.period, 400)
    return ControlStage(states=names, lqr=lq, periodic=plq,
                        averaged_gain_multipliers=np.asarray(mu_avg),
                        open_loop_radius=float(np.max(np.abs(mu_open))), samples=samples)


def _error_state(x: np.ndarray, xbar: np.ndarray) -> np.ndarray:
    """Reduced error δx with x = retract(xbar, δx) (ornithopter.linear.linearization)."""
    from ornithopter.rotations import quat_conjugate, quat_multiply, quat_to_rotvec

    dx = np.empty(x.size - 1)
    dx[0:3] = x[0:3] - xbar[0:3]
    dx[3:6] = quat_to_rotvec(quat_multiply(quat_conjugate(xbar[3:7]), x[3:7]))
    dx[6:] = x[7:] - xbar[7:]
    return dx


def _fly_closed_loop(model: Any, tr: Any, x0: np.ndarray, gains: np.ndarray | None,
                     keep: list[int], u_keep: list[int], n_strokes: int, samples: int
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stroke-synchronous sampled feedback u = u_trim − G_k δx on the nonlinear model.

    The reference point on the orbit and the gain index follow the vehicle's own crank
    phase (what a wing-angle sensor gives); inputs are held between samples (zero-order
    hold) and clipped to throttle [0, 1] and servo limits.
    """
    from ornithopter.sim.flight import rk4_k

    names = model.state_names
    i_ph = names.index("crank_phase")
    orbit = np.asarray(tr.states)
    n_orbit = orbit.shape[0] - 1
    steps = max(1, tr.n_steps // samples)
    dt = tr.period / (steps * samples)
    u_trim = np.asarray(tr.u, dtype=float)
    lo = np.array([0.0, *(s.position_limits[0] for s in model.actuators.servos)])
    hi = np.array([1.0, *(s.position_limits[1] for s in model.actuators.servos)])
    P = model.params
    n_total = n_strokes * samples
    T = np.empty(n_total * steps + 1)
    X = np.full((n_total * steps + 1, x0.size), np.nan)
    Uh = np.full((n_total * steps + 1, u_trim.size), np.nan)
    E = np.full((n_total + 1, len(keep)), np.nan)
    x = np.array(x0, dtype=float)
    X[0] = x
    T[:] = dt * np.arange(T.size)
    for j in range(n_total):
        s = float(x[i_ph] - x0[i_ph]) % 1.0
        xbar = orbit[round(s * n_orbit) % n_orbit]
        dx = _error_state(x, xbar)[keep]
        E[j] = dx
        u = u_trim.copy()
        if gains is not None:
            G = gains[int(s * samples) % samples] if gains.ndim == 3 else gains
            u[u_keep] -= G @ dx
        u = np.clip(u, lo, hi)
        U = np.tile(u, (2 * steps + 1, 1))
        Xs, ok = rk4_k(x, T[j * steps], dt, steps, U, P)
        X[j * steps:(j + 1) * steps + 1] = Xs
        Uh[j * steps:(j + 1) * steps + 1] = u
        if not ok or np.max(np.abs(dx)) > 50.0:
            break
        x = Xs[-1].copy()
    return T, X, Uh, E


def _stage_closed_loop(ctx: dict) -> ClosedLoopStage:
    from ornithopter.linear.linearization import retract
    from ornithopter.rotations import quat_to_euler

    model, tr = ctx["model"], ctx["trim"]
    ltp = ctx["linear"].ltp
    ctl: ControlStage = ctx["control"]
    keep, u_keep = _controlled(ctx, ltp)
    red_names = list(ltp.state_names)
    dx0 = np.zeros(len(red_names))
    dx0[red_names.index("w")] = 1.0
    dx0[red_names.index("att_y")] = 0.1
    x0 = retract(np.asarray(tr.state0), dx0)
    n_strokes = 8 if ctx["quick"] else 20
    runs = {}
    errors = {}
    for label, gains in (("open loop", None), ("averaged LQR", np.asarray(ctl.lqr.K)),
                         ("periodic LQR", np.asarray(ctl.periodic.gains))):
        T, X, U, E = _fly_closed_loop(model, tr, x0, gains, keep, u_keep, n_strokes,
                                      ctl.samples)
        ok = np.all(np.isfinite(X), axis=1)
        eul = np.full((X.shape[0], 3), np.nan)
        if ok.any():
            eul[ok] = quat_to_euler(X[ok, 3:7])
        Vb = X[:, 7:10]
        runs[label] = MappingProxyType({
            "theta": eul[:, 1], "q": X[:, 11], "airspeed": np.linalg.norm(Vb, axis=1),
            "z": X[:, 2], "throttle": U[:, 0], "elevator": U[:, 1]})
        scale = np.array([_BRYSON[red_names[i]] for i in keep])
        last = E[-ctl.samples - 1:-1] / scale
        errors[label] = float(np.sqrt(np.mean(last**2))) if np.all(np.isfinite(last)) \
            else float("inf")
        ctx["sub"](len(runs) / 3)
    return ClosedLoopStage(
        t=T, open_loop=runs["open loop"], averaged_lqr=runs["averaged LQR"],
        periodic_lqr=runs["periodic LQR"],
        perturbation="δw = +1 m/s and a nose-up attitude error of 0.1 rad from the trim "
                     f"state at phase 0; {n_strokes} strokes; controller at {ctl.samples} "
                     "samples per stroke (zero-order hold)",
        final_error=MappingProxyType(errors))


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
