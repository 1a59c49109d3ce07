"""The three batch kinds: Monte Carlo simulation, stability sweeps, many-log identification.

Each kind is a *plan builder* (``*_plan``: validates the inputs, draws nothing random except
the dispersed parameters, which it records per item) and an *item function* (``*_item``,
``(params, context, seed) -> mapping`` of results, run on a worker). The convenience
functions :func:`montecarlo`, :func:`sweep` and :func:`identify` build the plan and run it
with :func:`ornithopter.batch.run_batch`.

Vehicles travel as data: the parsed TOML document of the vehicle file (never pickled
objects), modified per item and validated with
:func:`ornithopter.vehicle.loader.vehicle_from_dict` on the worker.

Random streams of item i (all from ``SeedSequence(seed).spawn(...)[i]``, the i-th child of
the master seed): child 0 draws the dispersed parameters (in the plan), child 1 the
turbulence, child 2 the sensor noise; so an item's numbers never depend on the other items
or on the scheduling.
"""

from __future__ import annotations

import copy
import hashlib
import math
import os
import re
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ornithopter.batch._core import (
    BatchPlan,
    BatchResult,
    item_seed,
    make_plan,
    run_batch,
)
from ornithopter.errors import ConvergenceError, LogError, ModelError, VehicleError

__all__ = [
    "Dispersion",
    "identify",
    "identify_item",
    "identify_plan",
    "montecarlo",
    "montecarlo_item",
    "montecarlo_plan",
    "sweep",
    "sweep_item",
    "sweep_plan",
]


# ---------------------------------------------------------------------- vehicle documents
def _vehicle_document(vehicle: str | os.PathLike[str] | Mapping[str, Any] | None
                      ) -> dict[str, Any]:
    """The vehicle as its parsed TOML document (validated once here)."""
    from ornithopter.vehicle.loader import default_vehicle_text, vehicle_from_dict

    if vehicle is None:
        doc = tomllib.loads(default_vehicle_text())
        source = "<embedded slowhawk2>"
    elif isinstance(vehicle, Mapping):
        doc = copy.deepcopy(dict(vehicle))
        source = "<dict>"
    elif isinstance(vehicle, (str, os.PathLike)):
        p = Path(vehicle)
        source = str(p)
        try:
            doc = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise VehicleError("vehicle file not found", file=source) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise VehicleError(f"cannot read vehicle file: {exc}", file=source) from None
        except tomllib.TOMLDecodeError as exc:
            raise VehicleError(f"not valid TOML: {exc}", file=source) from None
    else:
        raise ModelError("vehicle must be a TOML file path, a parsed vehicle mapping or None, "
                         f"got {type(vehicle).__name__}")
    vehicle_from_dict(doc, source=source)
    return doc


_TOKEN = re.compile(r"([^.\[\]]+)|\[(\d+)\]")


def _path_tokens(path: str) -> list[str | int]:
    if not isinstance(path, str) or not path:
        raise ModelError(f"a parameter path must be a non-empty string, got {path!r}")
    tokens: list[str | int] = []
    pos = 0
    for m in _TOKEN.finditer(path):
        gap = path[pos:m.start()]
        if gap not in ("", "."):
            raise ModelError(f"malformed parameter path {path!r}")
        tokens.append(m.group(1) if m.group(1) is not None else int(m.group(2)))
        pos = m.end()
    if path[pos:]:
        raise ModelError(f"malformed parameter path {path!r}")
    return tokens


def _locate(doc: Any, path: str) -> tuple[Any, str | int]:
    """Container and key of the number at ``path`` (``bodies.fuselage.com[0]``).

    A name segment picks a mapping key, or in a list of tables the table whose ``name``
    equals it; ``[i]`` picks a list element.
    """
    tokens = _path_tokens(path)
    node = doc
    for k, tok in enumerate(tokens):
        last = k == len(tokens) - 1
        if isinstance(tok, int):
            if not isinstance(node, list) or not (0 <= tok < len(node)):
                raise ModelError(f"parameter path {path!r}: no element [{tok}]")
            if last:
                return node, tok
            node = node[tok]
        elif isinstance(node, Mapping):
            if tok not in node:
                raise ModelError(f"parameter path {path!r}: no field {tok!r}")
            if last:
                return node, tok
            node = node[tok]
        elif isinstance(node, list):
            named = [t for t in node if isinstance(t, Mapping) and t.get("name") == tok]
            if len(named) != 1:
                raise ModelError(f"parameter path {path!r}: no table named {tok!r}")
            if last:
                raise ModelError(f"parameter path {path!r} names a table, not a number")
            node = named[0]
        else:
            raise ModelError(f"parameter path {path!r}: {tok!r} is below a number")
    raise ModelError(f"parameter path {path!r} is empty")


def _get_number(doc: Any, path: str) -> float:
    node, key = _locate(doc, path)
    value = node[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelError(f"parameter path {path!r} is not a number ({value!r})")
    return float(value)


def _with_values(doc: Mapping[str, Any], values: Mapping[str, float]) -> dict[str, Any]:
    """A deep copy of ``doc`` with the numbers at the given paths replaced."""
    new = copy.deepcopy(dict(doc))
    for path, v in values.items():
        node, key = _locate(new, path)
        node[key] = float(v)
    return new


def _build_model(doc: Mapping[str, Any], source: str):
    from ornithopter.sim.flight import FlightModel
    from ornithopter.vehicle.loader import vehicle_from_dict

    return FlightModel(vehicle_from_dict(doc, source=source))


# ---------------------------------------------------------------------- dispersions
@dataclass(frozen=True)
class Dispersion:
    """A random dispersion of one number of the vehicle file.

    Parameters
    ----------
    path : str
        Dotted path in the vehicle document: table names pick elements of the lists of
        tables, ``[i]`` picks an array element, e.g. ``"bodies.fuselage.mass"``,
        ``"bodies.fuselage.com[0]"``, ``"surfaces.tail.cn_alpha"``,
        ``"actuators.flap_drive.time_constant"``,
        ``"surfaces.wings_lumped.coefficients.CZ.q"``.
    distribution : {"normal", "uniform"}
        Normal with standard deviation ``scale``, or uniform on ±``scale``.
    scale : float
        Standard deviation or half-width, in the number's unit (or a fraction of the
        nominal value with ``relative``).
    relative : bool
        ``scale`` is relative to the nominal value: x = x0 (1 + scale ξ).
    """

    path: str
    distribution: str = "normal"
    scale: float = 0.0
    relative: bool = False

    def __post_init__(self) -> None:
        _path_tokens(self.path)
        if self.distribution not in ("normal", "uniform"):
            raise ModelError(f"dispersion {self.path!r}: distribution must be 'normal' or "
                             f"'uniform', got {self.distribution!r}")
        if isinstance(self.scale, bool) or not (isinstance(self.scale, (int, float))
                                                and math.isfinite(self.scale)
                                                and self.scale >= 0):
            raise ModelError(f"dispersion {self.path!r}: scale must be a non-negative "
                             f"number, got {self.scale!r}")

    def draw(self, nominal: float, rng: np.random.Generator) -> float:
        """One dispersed value (a standard normal or uniform variate scaled)."""
        xi = rng.standard_normal() if self.distribution == "normal" else rng.uniform(-1, 1)
        if self.relative:
            return nominal * (1.0 + self.scale * xi)
        return nominal + self.scale * xi

    @classmethod
    def parse(cls, text: str) -> Dispersion:
        """Parse ``PATH=normal:SCALE``, ``PATH=uniform:SCALE`` (append ``%`` for relative).

        Examples
        --------
        >>> Dispersion.parse("bodies.fuselage.mass=normal:5%")
        Dispersion(path='bodies.fuselage.mass', distribution='normal', scale=0.05, relative=True)
        """
        m = re.fullmatch(r"\s*([^=\s]+)\s*=\s*(normal|uniform)\s*:\s*([0-9.eE+-]+)\s*(%?)\s*",
                         text or "")
        if m is None:
            raise ModelError(f"cannot parse dispersion {text!r} (expected "
                             "PATH=normal:SCALE or PATH=uniform:SCALE, SCALE% for relative)")
        try:
            scale = float(m.group(3))
        except ValueError:
            raise ModelError(f"dispersion {text!r}: bad scale {m.group(3)!r}") from None
        rel = m.group(4) == "%"
        return cls(m.group(1), m.group(2), scale / 100.0 if rel else scale, rel)


def _child(seed: np.random.SeedSequence, j: int) -> np.random.SeedSequence:
    """The j-th spawned child of ``seed`` (equal to ``seed.spawn(j + 1)[j]``, no mutation)."""
    return np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, j))


# ---------------------------------------------------------------------- Monte Carlo
def montecarlo_plan(n: int, *, vehicle: Any = None, dispersions: Sequence[Dispersion] = (),
                    duration: float = 2.0, dt: float = 1e-3, airspeed: float = 8.0,
                    pitch: float = 0.0, controls: Mapping[str, float] | None = None,
                    turbulence: float = 0.0, gust: float = 0.0, gust_start: float = 0.5,
                    gust_length: float = 2.0, sensors: bool = True, trimmed: bool = False,
                    seed: int = 0) -> BatchPlan:
    """Plan a Monte Carlo campaign of open-loop flights of a dispersed vehicle.

    Parameters
    ----------
    n : int
        Number of flights.
    vehicle : path, mapping or None
        Vehicle file, parsed vehicle document, or None for the embedded default.
    dispersions : sequence of Dispersion
        The dispersed numbers (masses, CoM, aero coefficients, actuator constants ...);
        drawn here, from child 0 of each item's seed, and stored as the item's parameters.
    duration, dt : float
        Flight time and RK4 step [s].
    airspeed, pitch : float
        Initial airspeed [m/s] and pitch [rad] (``FlightModel.initial_state``).
    controls : mapping, optional
        Constant controls (throttle [0-1], elevator, rudder [rad]); default the vehicle's
        stroke frequency throttle, servos at 0.
    turbulence : float
        Dryden turbulence: wind speed at 20 ft [m/s] (MIL-F-8785C low-altitude model,
        :func:`ornithopter.aero.wind.dryden_turbulence`); 0 for none. Seeded per item.
    gust : float
        Amplitude [m/s] of a vertical (upward) "1 - cosine" discrete gust; 0 for none.
    gust_start, gust_length : float
        Start time [s] and gradient distance [m] of the gust.
    sensors : bool
        Simulate the sensors (noise seeded per item) and report their statistics.
    trimmed : bool
        Start every flight on the periodic trim of the *nominal* vehicle at ``airspeed``
        (:func:`ornithopter.trim`, computed once here): its phase-0 state and controls
        (``controls`` given override them); ``pitch`` is then ignored. The dispersions are
        then perturbations of trimmed flight.
    seed : int
        Master seed.

    Returns
    -------
    BatchPlan
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ModelError(f"n must be a positive integer, got {n!r}")
    for name, v in (("duration", duration), ("dt", dt), ("airspeed", airspeed)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ModelError(f"{name} must be a positive number, got {v!r}")
    for name, v in (("turbulence", turbulence), ("gust", gust), ("gust_length", gust_length),
                    ("gust_start", gust_start)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise ModelError(f"{name} must be a non-negative number, got {v!r}")
    disp = tuple(dispersions)
    for d in disp:
        if not isinstance(d, Dispersion):
            raise ModelError(f"dispersions must be Dispersion objects, got {type(d).__name__}")
    if len({d.path for d in disp}) != len(disp):
        raise ModelError("a vehicle number is dispersed twice")
    doc = _vehicle_document(vehicle)
    nominal = {d.path: _get_number(doc, d.path) for d in disp}
    x_start = None
    ctrl = dict(controls) if controls else None
    if trimmed:
        from ornithopter.linear.periodic_trim import trim

        tr = trim(_build_model(doc, "<nominal>"), airspeed=float(airspeed))
        x_start = [float(v) for v in tr.state0]
        ctrl = {**{k: float(v) for k, v in tr.controls.items()}, **(ctrl or {})}
    params = []
    for i in range(int(n)):
        s = item_seed(int(seed), i)
        ss = np.random.SeedSequence(s[0], spawn_key=s[1])
        rng = np.random.default_rng(_child(ss, 0))
        params.append({d.path: d.draw(nominal[d.path], rng) for d in disp})
    context = {
        "vehicle": doc, "duration": float(duration), "dt": float(dt),
        "airspeed": float(airspeed), "pitch": float(pitch),
        "controls": ctrl, "x0": x_start, "turbulence": float(turbulence),
        "gust": float(gust), "gust_start": float(gust_start),
        "gust_length": float(gust_length), "sensors": bool(sensors),
        "nominal": nominal,
    }
    return make_plan(montecarlo_item, params, context=context, seed=int(seed),
                     kind="montecarlo", warm=("ornithopter.sim",))


def _half_p2p(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(0.5 * (x.max() - x.min())) if x.size else math.nan


def montecarlo_item(params: Mapping[str, Any], context: Mapping[str, Any],
                    seed: np.random.SeedSequence) -> dict[str, Any]:
    """One dispersed flight: build the vehicle, fly it, summarise the log.

    Parameters
    ----------
    params : mapping
        Dispersed numbers by vehicle-document path.
    context : mapping
        The plan's context (:func:`montecarlo_plan`).
    seed : numpy.random.SeedSequence
        The item's seed (child 1: turbulence, child 2: sensor noise).

    Returns
    -------
    dict
        ``airspeed_mean``, ``airspeed_final`` [m/s], ``altitude_change`` [m] (up positive),
        ``distance`` [m] (north), ``pitch_mean``, ``pitch_final``, ``roll_max`` [rad],
        ``q_amplitude`` [rad/s] and ``heave_acc_amplitude`` [m/s²] (half the peak-to-peak
        over the last stroke-rich second, true states; SPEC §2 definitions), and with
        sensors ``gyro_y_amplitude`` [rad/s], ``acc_z_amplitude`` [m/s²].
    """
    from ornithopter.aero.wind import discrete_gust, dryden_turbulence
    from ornithopter.sim.simulation import simulate

    doc = _with_values(context["vehicle"], params)
    model = _build_model(doc, "<dispersed>")
    duration, dt = float(context["duration"]), float(context["dt"])
    V = float(context["airspeed"])
    if context.get("x0") is not None:
        x0 = np.array(context["x0"], dtype=float)
    else:
        x0 = model.initial_state(airspeed=V, pitch=float(context["pitch"]))
    wind = None
    t_grid = duration + 2 * dt
    if context["turbulence"] > 0:
        wind = dryden_turbulence(airspeed=V, duration=t_grid, dt=dt, seed=np.random.default_rng(
            _child(seed, 1)), altitude=float(-x0[2]), wind_20ft=float(context["turbulence"]))
    if context["gust"] > 0:
        g = discrete_gust(amplitude=float(context["gust"]),
                          gradient_distance=float(context["gust_length"]), airspeed=V,
                          start=float(context["gust_start"]), duration=t_grid, dt=dt)
        wind = g if wind is None else wind + g
    log = simulate(model, duration, controls=context["controls"], x0=x0, dt=dt, wind=wind,
                   seed=np.random.default_rng(_child(seed, 2)), sensors=context["sensors"])
    t = log.t
    last = t >= t[-1] - min(1.0, 0.5 * duration)
    out = {
        "airspeed_mean": float(np.mean(log["airspeed"])),
        "airspeed_final": float(log["airspeed"][-1]),
        "altitude_change": float(log["z"][0] - log["z"][-1]),
        "distance": float(log["x"][-1] - log["x"][0]),
        "pitch_mean": float(np.mean(log["theta"])),
        "pitch_final": float(log["theta"][-1]),
        "roll_max": float(np.max(np.abs(log["phi"]))),
        "q_amplitude": _half_p2p(log["q"][last]),
        "heave_acc_amplitude": _half_p2p(log["wdot"][last]),
    }
    if context["sensors"]:
        out["gyro_y_amplitude"] = _half_p2p(log["gyro_y"][last])
        out["acc_z_amplitude"] = _half_p2p(log["acc_z"][last])
    return out


def montecarlo(n: int, *, out: str | os.PathLike[str], scheduler: str | None = None,
               workers: int | None = None, serial: bool = False, resume: bool = True,
               progress: Callable[[int, int], None] | None = None,
               **options: Any) -> BatchResult:
    """Plan (:func:`montecarlo_plan`, with ``options``) and run a Monte Carlo campaign.

    Parameters
    ----------
    n : int
        Number of flights.
    out, scheduler, workers, serial, resume, progress
        As for :func:`ornithopter.batch.run_batch`.
    **options
        Keyword options of :func:`montecarlo_plan` (an unknown one raises TypeError).
    """
    plan = montecarlo_plan(n, **options)
    return run_batch(plan, out=out, scheduler=scheduler, workers=workers, serial=serial,
                     resume=resume, progress=progress)


# ---------------------------------------------------------------------- sweeps
def _as_grid(name: str, values: Any, *, allow_none: bool = False) -> list[float | None]:
    if values is None:
        if allow_none:
            return [None]
        raise ModelError(f"{name} must be given")
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or arr.size < 1 or not np.all(np.isfinite(arr)):
        raise ModelError(f"{name} must be a finite number or 1-D sequence")
    if np.unique(arr).size != arr.size:
        raise ModelError(f"{name} has repeated values")
    return [float(v) for v in arr]


def sweep_plan(*, airspeeds: Any, frequencies: Any = None, com_shifts: Any = 0.0,
               vehicle: Any = None, n_steps: int = 200, altitude: float = 10.0,
               frequency_tol: float = 1e-4, max_trims: int = 8, neutral_tol: float = 1e-3,
               seed: int = 0) -> BatchPlan:
    """Plan a stability sweep: periodic trim and Floquet multipliers over a grid.

    Grid: airspeed × flapping frequency × composite-CoM shift (item order: airspeed
    slowest, CoM shift fastest).

    Parameters
    ----------
    airspeeds : float or sequence
        Stroke-mean airspeeds [m/s].
    frequencies : float or sequence, optional
        Flapping frequencies [Hz]. The flight model's stroke period is set by the throttle,
        so at a given airspeed the frequency fixes the flight-path angle: each item solves
        for the climb angle whose periodic trim flaps at this frequency (secant iteration
        on :func:`ornithopter.trim`). None: level flight (the frequency is an output).
    com_shifts : float or sequence
        Forward shift [m] of the composite CoM along fuselage x (the fuselage body's CoM
        moves by shift · m_total / m_fuselage; the reference point stays put).
    vehicle : path, mapping or None
        The vehicle (default: the embedded one).
    n_steps : int
        RK4 steps per stroke of the trim.
    altitude : float
        Trim altitude [m].
    frequency_tol : float
        Tolerance [Hz] of the frequency match.
    max_trims : int
        Trims per item at most (secant iterations).
    neutral_tol : float
        Tolerance of the neutral-direction check of :func:`ornithopter.linear.floquet`
        (north, east, altitude at the frozen trim density, heading, and the phase along the
        orbit; these multipliers are excluded from the spectral radius).
    seed : int
        Master seed (the items are deterministic; it only enters the keys).

    Returns
    -------
    BatchPlan
    """
    V = _as_grid("airspeeds", airspeeds)
    F = _as_grid("frequencies", frequencies, allow_none=True)
    C = _as_grid("com_shifts", com_shifts)
    if any(v <= 0 for v in V) or any(f is not None and f <= 0 for f in F):
        raise ModelError("airspeeds and frequencies must be positive")
    if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 8:
        raise ModelError(f"n_steps must be an integer >= 8, got {n_steps!r}")
    if isinstance(max_trims, bool) or not isinstance(max_trims, int) or max_trims < 2:
        raise ModelError(f"max_trims must be an integer >= 2, got {max_trims!r}")
    for name, v in (("frequency_tol", frequency_tol), ("neutral_tol", neutral_tol)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ModelError(f"{name} must be a positive number, got {v!r}")
    doc = _vehicle_document(vehicle)
    params = [{"airspeed": v, "frequency": f, "com_shift": c}
              for v in V for f in F for c in C]
    context = {"vehicle": doc, "n_steps": int(n_steps), "altitude": float(altitude),
               "frequency_tol": float(frequency_tol), "max_trims": int(max_trims),
               "neutral_tol": float(neutral_tol)}
    return make_plan(sweep_item, params, context=context, seed=int(seed), kind="sweep",
                     warm=("ornithopter.sim", "ornithopter.linear.periodic_trim",
                           "ornithopter.linear.linearization"))


def _shift_com(doc: Mapping[str, Any], shift: float) -> dict[str, Any]:
    """Move the composite CoM forward by ``shift`` [m] by moving the fuselage body's CoM."""
    bodies = doc.get("bodies", [])
    if not bodies:
        raise VehicleError("the vehicle has no bodies")
    total = sum(float(b.get("mass", 0.0)) for b in bodies)
    m_f = float(bodies[0].get("mass", 0.0))
    if m_f <= 0:
        raise VehicleError("the fuselage has no mass to shift", field="bodies[0].mass")
    path = f"bodies.{bodies[0]['name']}.com[0]"
    return _with_values(doc, {path: _get_number(doc, path) + shift * total / m_f})


def _trim_at_frequency(model: Any, airspeed: float, frequency: float | None, *,
                       n_steps: int, altitude: float, tol: float, max_trims: int):
    """Periodic trim at (airspeed, frequency): secant iteration on the climb angle."""
    from ornithopter.linear.periodic_trim import trim

    tr = trim(model, airspeed=airspeed, n_steps=n_steps, altitude=altitude)
    if frequency is None:
        return tr, 1
    g0, f0 = 0.0, tr.frequency - frequency
    if abs(f0) <= tol:
        return tr, 1
    g1 = float(np.clip(-f0 / 6.0, -0.5, 0.5))  # about 6 Hz/rad for the default vehicle
    best = tr
    for k in range(2, max_trims + 1):
        tr1 = trim(model, airspeed=airspeed, climb=g1, n_steps=n_steps, altitude=altitude,
                   guess=best)
        f1 = tr1.frequency - frequency
        best = tr1
        if abs(f1) <= tol:
            return tr1, k
        if f1 == f0:
            break
        g0, f0, g1 = g1, f1, float(np.clip(g1 - f1 * (g1 - g0) / (f1 - f0), -1.1, 1.1))
    raise ConvergenceError(f"no trim at {airspeed} m/s flaps at {frequency} Hz: the last trim "
                           f"(climb {best.climb:.4f} rad) flaps at {best.frequency:.5f} Hz",
                           residual=abs(best.frequency - frequency), iterations=max_trims)


def sweep_item(params: Mapping[str, Any], context: Mapping[str, Any],
               seed: np.random.SeedSequence) -> dict[str, Any]:
    """Trim, linearize and Floquet-analyse one point of the sweep.

    Parameters
    ----------
    params : mapping
        ``airspeed`` [m/s], ``frequency`` [Hz] or None, ``com_shift`` [m].
    context : mapping
        The plan's context (:func:`sweep_plan`).
    seed : numpy.random.SeedSequence
        Unused (the item is deterministic).

    Returns
    -------
    dict
        Trim: ``frequency`` [Hz], ``climb`` [rad], the controls, ``pitch`` [rad] at phase 0,
        ``trim_residual``, ``n_trims``; Floquet (SPEC §7): ``spectral_radius`` (largest
        |μ| apart from the neutral multipliers), ``stable``, ``n_unstable``,
        ``multipliers_abs`` (all |μ|, decreasing), ``floquet_error`` (Richardson estimate).
    """
    from ornithopter.aero.atmosphere import isa_density_k
    from ornithopter.linear.floquet_analysis import floquet
    from ornithopter.linear.linearization import linearize, neutral_directions
    from ornithopter.sim.flight import FlightModel
    from ornithopter.vehicle.loader import vehicle_from_dict

    doc = _shift_com(context["vehicle"], float(params["com_shift"]))
    alt = float(context["altitude"])
    # density frozen at the trim altitude: altitude is then an exact neutral direction
    model = FlightModel(vehicle_from_dict(doc, source="<sweep>"),
                        density=float(isa_density_k(alt)))
    tr, n_trims = _trim_at_frequency(model, float(params["airspeed"]), params["frequency"],
                                     n_steps=int(context["n_steps"]), altitude=alt,
                                     tol=float(context["frequency_tol"]),
                                     max_trims=int(context["max_trims"]))
    ltp = linearize(model, tr)
    fl = floquet(ltp, neutral=neutral_directions(model, tr, ltp),
                 neutral_tol=float(context["neutral_tol"]))
    mu = np.abs(fl.multipliers)
    neutral_idx = {nm.index for nm in fl.neutral}
    rest = np.array([m for i, m in enumerate(mu) if i not in neutral_idx])
    q = tr.state0[3:7]
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (q[0] * q[2] - q[3] * q[1]))))
    out = {"frequency": float(tr.frequency), "climb": float(tr.mean_climb),
           "pitch": pitch, "trim_residual": float(tr.residual.norm), "n_trims": n_trims,
           "spectral_radius": float(fl.spectral_radius), "stable": bool(fl.stable),
           "n_unstable": int(np.sum(rest > 1.0)), "n_neutral": len(neutral_idx),
           "neutral": ",".join(nm.name for nm in fl.neutral),
           "multipliers_abs": np.sort(mu)[::-1], "floquet_error": float(fl.error_estimate)}
    for k, v in tr.controls.items():
        out[k] = float(v)
    return out


def sweep(*, out: str | os.PathLike[str], scheduler: str | None = None,
          workers: int | None = None, serial: bool = False, resume: bool = True,
          progress: Callable[[int, int], None] | None = None, **options: Any) -> BatchResult:
    """Plan (:func:`sweep_plan`, with ``options``) and run a stability sweep.

    Parameters
    ----------
    out, scheduler, workers, serial, resume, progress
        As for :func:`ornithopter.batch.run_batch`.
    **options
        Keyword options of :func:`sweep_plan` (an unknown one raises TypeError).
    """
    plan = sweep_plan(**options)
    return run_batch(plan, out=out, scheduler=scheduler, workers=workers, serial=serial,
                     resume=resume, progress=progress)


# ---------------------------------------------------------------------- identification
_LOG_SUFFIXES = (".csv", ".parquet", ".h5", ".hdf5", ".mat", ".ulg")


def _file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()[:20]


def identify_plan(folder: str | os.PathLike[str], *, output: str = "qdot",
                  regressors: Sequence[str] = ("alpha", "q", "elevator"),
                  method: str = "stepwise", pattern: str = "*", columns: str | None = None,
                  f_in: float = 4.0, f_out: float = 4.0, seed: int = 0) -> BatchPlan:
    """Plan the equation-error identification of every log in a folder.

    Parameters
    ----------
    folder : path-like
        Folder of logs (CSV, Parquet, HDF5, .mat, .ulg); sub-folders are not searched.
    output : str
        The response channel z. A name ``Xdot`` that the log lacks is the smoothed
        derivative of channel ``X`` (:func:`ornithopter.data.signal.smooth_derivative`,
        global Fourier smoothing).
    regressors : sequence of str
        Regressor channels; ``a*b`` is a product of channels. With ``method="lesq"`` name
        ``"1"`` for a bias column; stepwise always has a bias.
    method : {"stepwise", "lesq"}
        Stepwise regression with PSE stopping (Klein & Morelli 2006 §5.4) or ordinary least
        squares with coloured-residual standard errors (§5.1; Morelli & Klein 1997).
    pattern : str
        Glob pattern of the file names.
    columns : str, optional
        Column map (file or built-in name) for foreign logs (:func:`ornithopter.read_log`).
    f_in, f_out : float
        Partial F to enter and leave (stepwise).
    seed : int
        Master seed (the items are deterministic; it only enters the keys).

    Returns
    -------
    BatchPlan
        One item per file (sorted by name), keyed also by the file's content hash, so a
        changed file is identified again.
    """
    root = Path(folder)
    if not root.is_dir():
        raise LogError(f"{folder}: not a folder")
    if method not in ("stepwise", "lesq"):
        raise ModelError(f"method must be 'stepwise' or 'lesq', got {method!r}")
    if not isinstance(output, str) or not output:
        raise ModelError("output must be a channel name")
    regs = [str(r) for r in regressors]
    if not regs or len(set(regs)) != len(regs):
        raise ModelError("regressors must be a non-empty list of distinct names")
    if method == "stepwise" and "1" in regs:
        raise ModelError("stepwise regression always has a bias: drop '1' from the regressors")
    files = sorted(p for p in root.glob(pattern)
                   if p.is_file() and p.suffix.lower() in _LOG_SUFFIXES)
    if not files:
        raise LogError(f"{folder}: no log files ({', '.join(_LOG_SUFFIXES)}) match "
                       f"{pattern!r}")
    params = [{"file": p.name, "sha256": _file_digest(p)} for p in files]
    context = {"folder": str(root.resolve()), "output": output, "regressors": regs,
               "method": method, "columns": columns, "f_in": float(f_in),
               "f_out": float(f_out)}
    return make_plan(identify_item, params, context=context, seed=int(seed), kind="identify",
                     warm=())


def _channel(log: Any, name: str) -> np.ndarray:
    from ornithopter.data.signal import smooth_derivative

    if name == "1":
        return np.ones(len(log.t))
    if "*" in name:
        out = np.ones(len(log.t))
        for part in name.split("*"):
            out = out * _channel(log, part.strip())
        return out
    if name in log:
        return np.asarray(log[name], dtype=float)
    if name.endswith("dot") and name[:-3] in log:
        x = np.asarray(log[name[:-3]], dtype=float)
        if not np.all(np.isfinite(x)):
            raise LogError(f"channel {name[:-3]!r} has gaps: cannot differentiate it")
        dt = np.diff(log.t)
        if dt.size < 4 or np.ptp(dt) > 1e-6 * np.mean(dt):
            raise LogError(f"differentiating {name[:-3]!r} needs a uniformly sampled log")
        return smooth_derivative(x, float(np.mean(dt)))
    raise LogError(f"the log has no channel {name!r}")


def identify_item(params: Mapping[str, Any], context: Mapping[str, Any],
                  seed: np.random.SeedSequence) -> dict[str, Any]:
    """Identify one log: read it, build z and the regressors, regress.

    Parameters
    ----------
    params : mapping
        ``file`` (name in the folder) and ``sha256`` (its content hash).
    context : mapping
        The plan's context (:func:`identify_plan`).
    seed : numpy.random.SeedSequence
        Unused.

    Returns
    -------
    dict
        ``n_samples``, ``r2``, ``fit_error``, ``condition_number``, ``selected`` (comma
        separated terms of the final model), and per term ``theta_<name>``,
        ``std_err_<name>`` (white) and ``std_err_corrected_<name>`` (coloured residuals).
    """
    from ornithopter.data import read_log
    from ornithopter.sysid.regression import lesq
    from ornithopter.sysid.structure import stepwise

    path = Path(context["folder"]) / params["file"]
    if _file_digest(path) != params["sha256"]:
        raise LogError(f"{path}: the file changed after the batch was planned")
    log = read_log(path, columns=context["columns"])
    z = _channel(log, context["output"])
    regs = list(context["regressors"])
    X = np.column_stack([_channel(log, r) for r in regs])
    ok = np.isfinite(z) & np.all(np.isfinite(X), axis=1)
    if ok.sum() < X.shape[1] + 2:
        raise LogError(f"{path}: only {int(ok.sum())} samples have every channel")
    z, X = z[ok], X[ok]
    if context["method"] == "stepwise":
        sw = stepwise(X, z, names=regs, f_in=float(context["f_in"]),
                      f_out=float(context["f_out"]), bias=True)
        fit = sw.fit
        out: dict[str, Any] = {"pse": float(sw.pse)}
    else:
        fit = lesq(X, z, names=regs)
        out = {}
    out.update(n_samples=int(ok.sum()), r2=float(fit.r2),
               fit_error=float(np.asarray(fit.fit_error).ravel()[0]),
               condition_number=float(fit.condition_number), selected=",".join(fit.names))
    for j, name in enumerate(fit.names):
        out[f"theta_{name}"] = float(fit.theta[j])
        out[f"std_err_{name}"] = float(fit.std_err[j])
        out[f"std_err_corrected_{name}"] = float(fit.std_err_corrected[j])
    return out


def identify(folder: str | os.PathLike[str], *, out: str | os.PathLike[str],
             scheduler: str | None = None, workers: int | None = None, serial: bool = False,
             resume: bool = True, progress: Callable[[int, int], None] | None = None,
             **options: Any) -> BatchResult:
    """Plan (:func:`identify_plan`, with ``options``) and run the identification of a folder.

    Parameters
    ----------
    folder : path-like
        Folder of logs.
    out, scheduler, workers, serial, resume, progress
        As for :func:`ornithopter.batch.run_batch`.
    **options
        Keyword options of :func:`identify_plan` (an unknown one raises TypeError).
    """
    plan = identify_plan(folder, **options)
    return run_batch(plan, out=out, scheduler=scheduler, workers=workers, serial=serial,
                     resume=resume, progress=progress)

