#!/usr/bin/env python
"""Calibrate the embedded default vehicle (src/ornithopter/vehicle/data/slowhawk2.toml).

This script is the single owner of the default vehicle's unknown numbers (the values
tagged ``[cal]`` in the file). It

1. builds every body's mass properties from a component estimate of a Slow Hawk II-class
   airframe (carbon-tube spars, rip-stop sail, motor + gearbox, 2S LiPo, avionics,
   servos, tail boom and plate), using closed-form rigid-body elements (rods, boxes,
   triangular plates: Meriam & Kraige, *Engineering Mechanics: Dynamics*, app. B;
   the triangle second moment A/12 (sum v v^T + s s^T), s = sum v: Eberly, "Polyhedral
   Mass Properties", 2002);
2. solves for the two free design figures (stroke amplitude and mean dihedral) so that over
   one stroke of the default wing motion the composite-CoM excursion and the largest
   diagonal inertia change hit the book's figures (SPEC.md section 2: 0.03 m and 53.6 %),
   with the mass properties computed by ``MultibodySystem(veh).mass_properties(p)``;
3. places the fuselage origin (the reference point) at the composite CoM with the wings
   at the mean stroke angle and the tail neutral (DESIGN.md), with the avionics package
   centred on the IMU location (``IMU_LOCATION``, given from that point);
4. flight stage: trims the vehicle in level flight at 8 m/s (``orn.trim``, the library's
   default) and measures, in the periodic orbit, the pitch-rate amplitude (noise-free gyro
   q) and the heave-acceleration amplitude (noise-free accelerometer z at the IMU), each
   half the peak-to-peak of the phase-averaged waveform over one stroke (SPEC.md section
   2: 5.62 rad/s and 46.1 m/s^2); solves the sail's tip twist amplitude for the heave
   target (secant, each trim continued from the previous orbit); the mass stage does not
   depend on it, so the mass targets keep holding;
5. rewrites the ``[cal]`` values of the TOML file in place (comments and every section
   it does not own are kept byte for byte; atomic write).

Flight stage: what sets the two amplitudes, and the choices
    * Heave. The fuselage's vertical acceleration is the sum of the wings' inertial
      reaction (the composite CoM stays on its path while the wings swing, so the
      fuselage moves opposite to the CoM excursion: about (0.03 m / 2) (2 pi f)^2, 15-18
      m/s^2 at 5-5.5 Hz, fixed by the mass target), the oscillating wing lift (a quarter
      stroke later, so the two add in quadrature) and the lever-arm term -q_dot x_imu of
      the IMU's distance from the reference point. With the old default (3.5 Hz, tip
      twist 0.5 rad, IMU 0.03 m ahead) it came to 13.5 m/s^2 and the pitch rate to 1.45
      rad/s.
    * Frequency. The trim's flapping frequency is not chosen: the throttle settles where
      the stroke's thrust matches the drag. More sail twist keeps the outer wing attached
      over more of the stroke (more thrust per stroke at high frequency, so the orbit
      reaches higher frequencies before the thrust runs out) while reducing the
      angle-of-attack swing; the heave amplitude grows with the twist over 0.6-0.8 rad
      (42.5 -> 48 m/s^2 at the chosen station), which makes it the variable solved for.
      Bounds 0.3-0.8 rad at the tip (up to 46 deg: the outboard sail is held by the
      leading-edge spar and one diagonal spar only).
    * Pitch. The oscillating vertical force (wing inertia and lift) acts near the wing
      hinge; its moment about the CoM drives the pitch oscillation. The wing station
      ``WING_HINGE_X`` moves the wings aft along the keel relative to the fuselage items
      (motor, battery, servos, tail: a nose-heavy layout, as flapping-wing models are
      built), so the CoM lies ahead of the wings' force centre and the tail trims with a
      downforce (elevator trailing edge up). Scanned at 8 m/s (tip twist 0.7 rad): station
      -0.07 / -0.075 / -0.08 / -0.085 m gives 4.56 / 4.71 / 5.22 / 5.37 rad/s; at -0.09 m
      no level trim exists (the thrust runs out). -0.08 m keeps a margin: the default
      trims from 7.75 to 10 m/s.
    * IMU. Aft of the reference point the lever-arm term adds to the heave; it also moves
      the avionics' 45 g aft, which moves the CoM toward the wings and lowers the pitch
      rate (0.3 rad/s per 0.02 m). -0.08 m (under the wing's trailing half, inside the
      fuselage) balances the two.
    * Sail drag (C_D0) stays 0.03 [est]: more drag raises the trim frequency but, with
      the twist above, moves both figures away from the targets.
    * The flapping drive's gain and ceiling (file, [est]) are 7 Hz per unit throttle so
      that the 5.5 Hz trim keeps throttle margin for control.
    Result (8 m/s level trim): 5.54 Hz, throttle 0.79, elevator -0.35 rad; pitch rate
    5.31 rad/s (book 5.62, -5.6 %), heave 46.08 m/s^2 (book 46.1); CoM excursion 0.0300
    m, inertia change 53.6 %. The orbit is mildly unstable (Floquet multipliers 1.09 and
    -1.03 per stroke; the old default's orbit was stable, |mu| 0.93): every station that
    raises the pitch rate this far destabilises it, -0.08 m least of those scanned.

Usage::

    .venv/bin/python scripts/calibrate_default_vehicle.py           # rewrite the file
    .venv/bin/python scripts/calibrate_default_vehicle.py --check   # verify, no write

``--check`` re-runs the mass stage with the file's flight-stage values (the file must be
its fixed point), trims the file's vehicle and requires the flight figures to equal
``ACHIEVED_*`` within 3 %; both modes report the four figures against the book's.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from ornithopter.data.io._raw import atomic_write_text
from ornithopter.rotations import quat_from_axis_angle, quat_to_dcm
from ornithopter.vehicle import Vehicle, vehicle_from_dict
from ornithopter.vehicle.analysis import (
    StrokeMassVariation,
    stroke_mass_variation,
    stroke_positions,
)

ROOT = Path(__file__).resolve().parents[1]
TOML_PATH = ROOT / "src" / "ornithopter" / "vehicle" / "data" / "slowhawk2.toml"

# ----------------------------------------------------------------------------- targets
#: SPEC.md section 2, each to be met within +-20 %.
TARGET_COM_EXCURSION = 0.03  # [m] [book]
TARGET_INERTIA_CHANGE = 0.536  # [-] [book]
TOTAL_MASS = 0.45  # [kg] [trans]
TOLERANCE = 0.20
N_PHASE = 240  # stroke samples (even: includes the extremes of a pure cosine stroke)
TARGET_PITCH_RATE = 5.62  # [rad/s] [book] amplitude in trimmed level flight (gyro q)
TARGET_HEAVE_ACCEL = 46.1  # [m/s^2] [book] amplitude (accelerometer z at the IMU)
TRIM_AIRSPEED = 8.0  # [m/s] the default level trim (periodic_trim.DEFAULT_AIRSPEED)
#: what the flight stage reaches (this calibration; the check asserts these within 3 %)
ACHIEVED_PITCH_RATE = 5.307  # [rad/s]
ACHIEVED_HEAVE_ACCEL = 46.08  # [m/s^2]

#: Flight-stage design variable solved for (initial guess, lower, upper bound): the sail's
#: tip twist amplitude over the stroke [rad] (the nose-down twist in the downstroke and
#: nose-up twist in the upstroke of the membrane sail, growing linearly from the root;
#: aero/strip.py). It sets how much of the flapping-induced angle-of-attack swing the
#: sail sheds: more twist keeps the outer wing attached over more of the stroke (more
#: thrust per stroke at high frequency), and the trim's frequency and lift oscillation
#: follow. Bound: up to 0.8 rad (46 deg) at the tip: the Slow Hawk's outboard sail is held
#: only by the leading-edge spar and the diagonal spar from the aft fuselage, and
#: flapping membrane wings are reported to twist by several tens of degrees at the tip.
FLIGHT_VARIABLES: dict[str, tuple[float, float, float]] = {
    "twist_amplitude": (0.75, 0.3, 0.8),
}

# ----------------------------------------------------------------------------- geometry
# All [est] unless tagged; metres, in the "build frame": origin midway between the two
# wing hinges, FRD axes. The reference shift to the composite CoM is applied at the end.
SEMI_SPAN_WING = 0.60  # hinge to tip [m]: 2 (0.01 + 0.60) = 1.22 m span [book]
HINGE_Y = 0.01  # wing hinge offset from the centre line [m]
#: wing hinge station along the keel [m] (build frame; flight stage, see the module
#: docstring): the wings sit 0.06 m aft of the fuselage items' build origin, so the
#: composite CoM lies ahead of the wing's force and inertia centres (nose-heavy, as
#: flapping-wing models are built); the largest station for which the level trim exists
WING_HINGE_X = -0.08
#: IMU (and avionics package) location from the reference point, fuselage axes [m]
#: (flight stage): under the wing's trailing half, inside the fuselage
IMU_LOCATION = (-0.08, 0.0, 0.0)


@dataclass(frozen=True)
class Planform:
    """Sail planform of the right wing in its frame: leading-edge points (x, y) [m] of root
    and tip, chords [m] measured aft (-x). Taken from the strip-wing surface of the file
    when it has one (the aero model's geometry), else the default below."""

    root: tuple[float, float]
    tip: tuple[float, float]
    chord_root: float
    chord_tip: float


#: default planform [est]: trapezoid, area 0.15 m^2 per wing (0.30 m^2 [trans])
DEFAULT_PLANFORM = Planform((0.0, 0.0), (0.0, SEMI_SPAN_WING), 0.40, 0.10)
WING_FRACTIONS = {  # share of the wing mass by component [est]
    "leading_edge_spar": 0.30,  # 4 mm carbon tube along the leading edge
    "diagonal_spar": 0.17,  # 3 mm carbon tube from the root's aft part to near the tip
    "sail": 0.40,  # rip-stop polyester with hems and reinforcements
    "root_fitting": 0.13,  # hinge fitting and crank rod end
}
LE_SPAR_RADIUS = 0.002  # [m]
DIAG_SPAR_RADIUS = 0.0015  # [m]
DIAG_SPAR_ROOT = 0.75  # the diagonal spar starts 3/4 chord aft of the root leading edge
ROOT_FITTING = ((-0.01, 0.02, 0.0), (0.03, 0.02, 0.015))  # centre rel. root LE, size [m]

TAIL_HINGE_X = -0.35  # tail hinge at the end of the boom [m]
TAIL_SPAN = 0.20  # [m] [trans]
TAIL_CHORD = 0.20  # [m] [trans]; area 0.04 m^2 [trans]
TAIL_MASS = 0.010  # [kg]: 0.6 of it sail, 0.4 a carbon frame along the root chord
TAIL_FRAME_RADIUS = 0.0015  # [m]

#: fuselage components: name -> (mass [kg], centre [m], box size [m]) in the build frame
FUSELAGE_PARTS: dict[str, tuple[float, tuple[float, float, float], tuple[float, float, float]]]
FUSELAGE_PARTS = {
    "motor_gearbox_crank": (0.080, (0.05, 0.0, 0.03), (0.06, 0.035, 0.04)),
    "battery_2s_lipo": (0.055, (0.08, 0.0, 0.07), (0.07, 0.03, 0.02)),
    "avionics_imu_logger_radio": (0.045, (-0.03, 0.0, 0.06), (0.06, 0.04, 0.02)),
    "tail_servos": (0.018, (-0.12, 0.0, 0.03), (0.04, 0.03, 0.02)),
}
TAIL_BOOM = (0.012, (-0.10, 0.0, 0.02), (TAIL_HINGE_X, 0.0, 0.0), 0.004)  # m, ends, radius
#: the airframe keel (rest of the fuselage mass: frame, hardware, wiring), a rod [m]
KEEL = ((0.15, 0.0, 0.05), (-0.12, 0.0, 0.04), 0.006)

#: Design variables solved for: name -> (initial guess, lower, upper bound)
DESIGN_VARIABLES: dict[str, tuple[float, float, float]] = {
    "stroke_amplitude": (0.5, 0.3, 0.9),  # [rad] (Slow-Hawk class: +-20 to +-50 deg)
    "stroke_mean": (0.15, -0.1, 0.4),  # mean dihedral [rad]
}
WING_MASS = 0.030  # per wing [kg]: 4 mm + 3 mm carbon tubes, 0.15 m^2 sail, fitting


# ----------------------------------------------------------------------------- elements
@dataclass(frozen=True)
class MassElement:
    """Mass [kg], CoM (3,) [m] and inertia about the CoM (3, 3) [kg m^2] in one frame."""

    mass: float
    com: np.ndarray
    inertia: np.ndarray


def rod(mass: float, a, b, radius: float) -> MassElement:
    """Thin-walled tube from ``a`` to ``b``: I = m r^2 axially, m (r^2/2 + L^2/12) across."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    length = float(np.linalg.norm(b - a))
    u = (b - a) / length
    across = mass * (radius**2 / 2 + length**2 / 12)
    axial = mass * radius**2
    inertia = across * (np.eye(3) - np.outer(u, u)) + axial * np.outer(u, u)
    return MassElement(mass, 0.5 * (a + b), inertia)


def box(mass: float, centre, size) -> MassElement:
    """Solid cuboid with edges along the axes: I_xx = m (b^2 + c^2) / 12, ..."""
    a, b, c = size
    return MassElement(mass, np.asarray(centre, float),
                       mass / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b]))


def plate_triangle(density: float, vertices) -> MassElement:
    """Uniform thin triangle of areal ``density`` [kg/m^2], vertices (3, 3) [m]."""
    v = np.asarray(vertices, float)
    area = 0.5 * float(np.linalg.norm(np.cross(v[1] - v[0], v[2] - v[0])))
    mass = density * area
    s = v.sum(axis=0)
    second = density * area / 12 * (sum(np.outer(x, x) for x in v) + np.outer(s, s))
    com = s / 3
    J = second - mass * np.outer(com, com)  # second moment about the CoM
    return MassElement(mass, com, np.trace(J) * np.eye(3) - J)


def combine(parts: list[MassElement]) -> MassElement:
    """Composite by the parallel-axis theorem."""
    mass = sum(p.mass for p in parts)
    com = sum(p.mass * p.com for p in parts) / mass
    inertia = np.zeros((3, 3))
    for p in parts:
        d = p.com - com
        inertia += p.inertia + p.mass * (d @ d * np.eye(3) - np.outer(d, d))
    return MassElement(mass, com, 0.5 * (inertia + inertia.T))


def mirror_y(e: MassElement) -> MassElement:
    """Mirror image in the x-z plane (left wing from the right)."""
    M = np.diag([1.0, -1.0, 1.0])
    return MassElement(e.mass, M @ e.com, M @ e.inertia @ M)


# ----------------------------------------------------------------------------- bodies
def wing_right(wing_mass: float, planform: Planform = DEFAULT_PLANFORM) -> MassElement:
    """The right wing in its own frame (origin at the hinge, leading edge along +y)."""
    f = WING_FRACTIONS
    (xr, yr), (xt, yt) = planform.root, planform.tip
    cr, ct = planform.chord_root, planform.chord_tip
    le_root, le_tip = np.array([xr, yr, 0.0]), np.array([xt, yt, 0.0])
    te_root, te_tip = le_root - [cr, 0, 0], le_tip - [ct, 0, 0]
    sail_area = 0.5 * (cr + ct) * abs(yt - yr)
    sail_density = f["sail"] * wing_mass / sail_area
    centre, size = ROOT_FITTING
    parts = [
        rod(f["leading_edge_spar"] * wing_mass, le_root, le_tip, LE_SPAR_RADIUS),
        rod(f["diagonal_spar"] * wing_mass, le_root - [DIAG_SPAR_ROOT * cr, -0.02, 0],
            le_tip - [0.2 * ct, 0, 0], DIAG_SPAR_RADIUS),
        box(f["root_fitting"] * wing_mass, le_root + centre, size),
        plate_triangle(sail_density, [le_root, te_root, te_tip]),
        plate_triangle(sail_density, [le_root, te_tip, le_tip]),
    ]
    return combine(parts)


def planform_from_text(text: str) -> Planform:
    """The right wing's strip-wing surface planform in ``text``, or DEFAULT_PLANFORM."""
    import tomllib

    doc = tomllib.loads(text)
    for surf in doc.get("surfaces", []):
        if surf.get("kind") == "strip_wing" and surf.get("body") == "wing_right":
            try:
                return Planform(tuple(surf["root"][:2]), tuple(surf["tip"][:2]),
                                float(surf["chord_root"]), float(surf["chord_tip"]))
            except (KeyError, TypeError, ValueError) as exc:
                raise ValueError(f"strip-wing surface {surf.get('name')!r}: {exc}") from None
    return DEFAULT_PLANFORM


def tail_plate() -> MassElement:
    """The tail in its own frame (origin at the hinge, plate aft of it)."""
    c, s = TAIL_CHORD, TAIL_SPAN
    density = 0.6 * TAIL_MASS / (c * s)
    corners = [(0, -s / 2, 0), (-c, -s / 2, 0), (-c, s / 2, 0), (0, s / 2, 0)]
    return combine([
        plate_triangle(density, [corners[0], corners[1], corners[2]]),
        plate_triangle(density, [corners[0], corners[2], corners[3]]),
        rod(0.4 * TAIL_MASS, (0, 0, 0), (-c, 0, 0), TAIL_FRAME_RADIUS),
    ])


def fuselage(fuselage_mass: float, *, avionics_centre=None) -> MassElement:
    """The fuselage in the build frame; the keel takes the mass not itemised.

    ``avionics_centre`` [m] (build frame) moves the avionics package, which carries the
    IMU, to the IMU location of the file's sensors section.
    """
    parts = []
    for name, (m, c, size) in FUSELAGE_PARTS.items():
        if name == "avionics_imu_logger_radio" and avionics_centre is not None:
            c = tuple(avionics_centre)
        parts.append(box(m, c, size))
    m, a, b, r = TAIL_BOOM
    parts.append(rod(m, a, b, r))
    rest = fuselage_mass - sum(p.mass for p in parts)
    if rest <= 0:
        raise ValueError(f"the fuselage components exceed the fuselage mass by {-rest:.4f} kg")
    a, b, r = KEEL
    parts.append(rod(rest, a, b, r))
    return combine(parts)


# ----------------------------------------------------------------------------- values
def _r(x: float, digits: int = 7) -> float:
    return float(f"{x:.{digits}g}")


def _rv(v, *, decimals: int | None = None) -> list:
    """Round to ``decimals``, or to 7 significant digits of the largest element (so that
    rounding noise such as 1e-22 next to 1e-5 becomes 0)."""
    arr = np.asarray(v, float)
    if decimals is None:
        scale = float(np.abs(arr).max())
        decimals = 6 - math.floor(math.log10(scale)) if scale > 0 else 0
    return (np.round(arr, decimals) + 0.0).tolist()  # + 0.0 turns -0.0 into 0.0


def design_values(x: Mapping[str, float], *, com_shift=(0.0, 0.0, 0.0),
                  planform: Planform = DEFAULT_PLANFORM,
                  imu_location=None) -> dict[str, object]:
    """The ``[cal]`` values of the TOML for design variables ``x``, frame shifted by com_shift.

    ``x`` holds the mass-stage variables (``DESIGN_VARIABLES``) and the flight-stage ones
    (``FLIGHT_VARIABLES``). Masses and inertias are rounded to 7 significant digits,
    positions to 1e-7 m; the fuselage mass is what the rounded others leave of the total,
    so the total is exact. ``imu_location`` [m] is given from the reference point (the
    composite CoM at mean stroke; default ``IMU_LOCATION``); the avionics package is
    centred on it.
    """
    wm = _r(WING_MASS)
    tail_m = _r(TAIL_MASS)
    fus_m = _r(TOTAL_MASS - 2 * wm - tail_m, 9)
    right = wing_right(wm, planform)
    left = mirror_y(right)
    tail = tail_plate()
    shift = np.asarray(com_shift, float)
    imu = np.asarray(IMU_LOCATION if imu_location is None else imu_location, float)
    fus = fuselage(fus_m, avionics_centre=imu + shift)
    hinge = np.array([WING_HINGE_X, HINGE_Y, 0.0])
    pos = 7
    twist = _r(x["twist_amplitude"], 4)
    return {
        "stroke.amplitude": _r(x["stroke_amplitude"], 6),
        "stroke.mean": _r(x["stroke_mean"], 6),
        "bodies[0].mass": fus_m,
        "bodies[0].com": _rv(fus.com - shift, decimals=pos),
        "bodies[0].inertia": _rv(fus.inertia),
        "bodies[1].mass": wm,
        "bodies[1].com": _rv(right.com, decimals=pos),
        "bodies[1].inertia": _rv(right.inertia),
        "bodies[1].joint.origin": _rv(hinge - shift, decimals=pos),
        "bodies[2].mass": wm,
        "bodies[2].com": _rv(left.com, decimals=pos),
        "bodies[2].inertia": _rv(left.inertia),
        "bodies[2].joint.origin": _rv(hinge * [1.0, -1.0, 1.0] - shift, decimals=pos),
        "bodies[3].joint.origin": _rv(np.array([TAIL_HINGE_X, 0.0, 0.0]) - shift,
                                      decimals=pos),
        "bodies[4].mass": tail_m,
        "bodies[4].com": _rv(tail.com, decimals=pos),
        "bodies[4].inertia": _rv(tail.inertia),
        "surfaces.wing_right.twist_amplitude": twist,
        "surfaces.wing_left.twist_amplitude": twist,
        "sensors.imu.location": _rv(imu, decimals=pos),
    }


# ----------------------------------------------------------------------------- TOML
_HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.]+)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^(\s*)([A-Za-z0-9_]+)(\s*=\s*)(.*)$")


def _format(value: object) -> str:
    if isinstance(value, list):
        return "[" + ", ".join(_format(v) for v in value) + "]"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _split_comment(rest: str) -> tuple[str, str]:
    """Split ``value  # comment`` (values here hold no strings, so '#' starts the comment)."""
    i = rest.find("#")
    if i < 0:
        return rest.rstrip(), ""
    value = rest[:i]
    return value.rstrip(), rest[len(value.rstrip()):]


def rewrite_toml(text: str, values: Mapping[str, object]) -> str:
    """Replace the values of the ``[cal]``-tagged keys in ``text``, keeping all else.

    Only keys in [stroke], [[bodies]], [bodies.joint] and the [[surfaces]] / [[sensors]]
    entries named in ``values`` (paths ``surfaces.<name>.<key>``, ``sensors.<name>.<key>``;
    the entry's ``name`` line must precede its ``[cal]`` lines) are touched; every
    ``[cal]`` line there must have a value in ``values`` and every value must find its line.
    """
    out = []
    ctx: str | None = None
    n_body = -1
    done = set()
    pending: str | None = None  # a [[surfaces]] / [[sensors]] entry before its name line
    owned = {k.split(".")[0] + "." + k.split(".")[1] for k in values
             if k.split(".")[0] in ("surfaces", "sensors")}
    for line in text.splitlines(keepends=True):
        body = line.rstrip("\n")
        head = _HEADER.match(body)
        if head:
            name = head.group(2)
            if head.group(1) == "[[" and name == "bodies":
                n_body += 1
                ctx = f"bodies[{n_body}]"
            elif name == "bodies.joint":
                ctx = f"bodies[{n_body}].joint"
            elif name == "stroke":
                ctx = "stroke"
            else:
                ctx = None  # sections this script does not own
            pending = name if head.group(1) == "[[" and name in ("surfaces", "sensors") \
                else None
            out.append(line)
            continue
        key = _KEY.match(body)
        if pending is not None and key and key.group(2) == "name":
            m = re.match(r'\s*"([^"]*)"', key.group(4))
            entry = f"{pending}.{m.group(1)}" if m else None
            ctx = entry if entry in owned else None
            pending = None
        elif pending is not None and key and "[cal]" in body and any(
                k.startswith(pending + ".") for k in owned):
            raise ValueError(f"{pending}: a [cal] line before the entry's name line")
        if ctx is not None and key and "[cal]" in body:
            path = f"{ctx}.{key.group(2)}"
            value, comment = _split_comment(key.group(4))
            if value.count("[") != value.count("]"):
                raise ValueError(f"{path}: a [cal] value must be on one line")
            if path not in values:
                raise ValueError(f"{path} is tagged [cal] but the script has no value for it")
            new = f"{key.group(1)}{key.group(2)}{key.group(3)}{_format(values[path])}{comment}"
            out.append(new + ("\n" if line.endswith("\n") else ""))
            done.add(path)
            continue
        out.append(line)
    missing = sorted(set(values) - done)
    if missing:
        raise ValueError(f"no [cal]-tagged line for {', '.join(missing)}")
    return "".join(out)


def vehicle_from_text(text: str) -> Vehicle:
    """Parse and validate vehicle TOML text (as the library's loader does)."""
    import tomllib

    return vehicle_from_dict(tomllib.loads(text), source=str(TOML_PATH))


# ----------------------------------------------------------------------------- analysis
def mass_properties_function(veh: Vehicle) -> Callable[[np.ndarray], object]:
    """``MultibodySystem(veh).mass_properties`` (the library's composite mass properties)."""
    from ornithopter.multibody import MultibodySystem

    return MultibodySystem(veh).mass_properties


def stroke_variation(veh: Vehicle, *, n_phase: int = N_PHASE) -> StrokeMassVariation:
    """CoM excursion and inertia change over one stroke, from the multibody library."""
    return stroke_mass_variation(veh, mass_properties_function(veh), n_phase=n_phase)


def com_at_mean_stroke(veh: Vehicle) -> np.ndarray:
    """Composite CoM [m] with the wings at the mean stroke angle and the tail neutral."""
    return np.asarray(mass_properties_function(veh)(stroke_positions(veh, None)).com)


def fk_mass_properties(veh: Vehicle, theta: np.ndarray) -> MassElement:
    """Independent forward kinematics (Rot(axis, theta) @ rotation, DESIGN.md) for checks."""
    R = [np.eye(3)]
    o = [np.zeros(3)]
    for i, b in enumerate(veh.bodies[1:], start=1):
        j = b.joint
        Rj = quat_to_dcm(quat_from_axis_angle(j.axis, theta[i - 1])) @ j.rotation
        R.append(R[b.parent] @ Rj)
        o.append(o[b.parent] + R[b.parent] @ j.origin)
    parts = [MassElement(b.mass, o[i] + R[i] @ b.com, R[i] @ b.inertia @ R[i].T)
             for i, b in enumerate(veh.bodies) if b.mass > 0]
    return combine(parts)


# ----------------------------------------------------------------------------- flight
def phase_averaged_amplitude(t, x, period: float, *, n_phase: int, t0: float = 0.0) -> float:
    """Half the peak-to-peak of the phase-averaged waveform of ``x`` over one stroke.

    The samples are assigned to the nearest of ``n_phase`` equally spaced stroke phases
    ((t - t0) / period modulo 1) and averaged per phase (the ensemble average over the
    strokes, SPEC.md section 2); the amplitude is (max - min) / 2 of that waveform.

    Parameters
    ----------
    t : array_like, shape (N,)
        Times [s], on the phase grid t0 + (k + j / n_phase) period.
    x : array_like, shape (N,)
        Signal [unit].
    period : float
        Stroke period [s].
    n_phase : int
        Phase points per stroke.
    t0 : float
        Time of phase 0 [s].

    Returns
    -------
    float
        Amplitude [unit].

    Raises
    ------
    ValueError
        Samples off the phase grid, or a phase point without samples.
    """
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    if t.shape != x.shape or t.ndim != 1 or not (period > 0 and n_phase >= 2):
        raise ValueError("t and x must be 1-D of one length, period > 0, n_phase >= 2")
    pos = (t - t0) / period * n_phase
    k = np.rint(pos)
    if np.abs(pos - k).max() > 1e-6:
        raise ValueError("samples off the stroke-phase grid")
    j = np.mod(k.astype(np.int64), n_phase)
    count = np.bincount(j, minlength=n_phase)
    if np.any(count == 0):
        raise ValueError(f"{int(np.sum(count == 0))} stroke phases have no samples")
    wave = np.bincount(j, weights=x, minlength=n_phase) / count
    return 0.5 * float(wave.max() - wave.min())


@dataclass(frozen=True)
class FlightFigures:
    """The flight-calibration figures of a vehicle's level trim.

    Attributes
    ----------
    pitch_rate : float
        Pitch-rate amplitude (noise-free gyro y) [rad/s].
    heave_accel : float
        Heave-acceleration amplitude (noise-free accelerometer z at the IMU) [m/s^2].
    trim : object
        The :class:`ornithopter.linear.periodic_trim.PeriodicTrim` they come from.
    """

    pitch_rate: float
    heave_accel: float
    trim: object


def flight_figures(veh: Vehicle, *, guess=None, airspeed: float = TRIM_AIRSPEED
                   ) -> FlightFigures:
    """Trim ``veh`` in level flight and measure the two amplitudes as SPEC.md defines them.

    The trimmed orbit is periodic, so its one-stroke waveform is its phase average; the
    channels are the noise-free IMU outputs the trim adds to its orbit log (gyro and
    specific force at the IMU location of the vehicle's sensors section).
    """
    import ornithopter as orn

    tr = orn.trim(orn.FlightModel(veh), airspeed=airspeed, guess=guess)
    o = tr.orbit
    t = o.t[:-1]  # the last sample is phase 1 = phase 0 of the next stroke
    n = tr.n_steps

    def amp(ch: str) -> float:
        return phase_averaged_amplitude(t, o[ch][:-1], tr.period, n_phase=n, t0=float(o.t[0]))

    return FlightFigures(amp("gyro_y"), amp("acc_z"), tr)


def flight_residuals(fig: FlightFigures) -> np.ndarray:
    """Relative misses of the two flight targets."""
    return np.array([fig.pitch_rate / TARGET_PITCH_RATE - 1.0,
                     fig.heave_accel / TARGET_HEAVE_ACCEL - 1.0])


# ----------------------------------------------------------------------------- calibrate
@dataclass(frozen=True)
class CalibrationResult:
    """What the calibration chose and achieved."""

    design: dict[str, float]
    values: dict[str, object]
    text: str
    vehicle: Vehicle
    variation: StrokeMassVariation
    com_at_mean_stroke: np.ndarray
    flight: FlightFigures | None = None


def imu_location_from_text(text: str) -> np.ndarray | None:
    """The IMU ``location`` [m] (fuselage axes, from the reference point) in ``text``."""
    import tomllib

    for sensor in tomllib.loads(text).get("sensors", []):
        if sensor.get("kind") == "imu" and "location" in sensor:
            return np.asarray(sensor["location"], float)
    return None


def flight_design_from_text(text: str) -> dict[str, float]:
    """The flight-stage variables as the file has them (the start of the flight solve)."""
    import tomllib

    for surf in tomllib.loads(text).get("surfaces", []):
        if surf.get("name") == "wing_right" and "twist_amplitude" in surf:
            return {"twist_amplitude": float(surf["twist_amplitude"])}
    return {n: v[0] for n, v in FLIGHT_VARIABLES.items()}


def build(text: str, x: Mapping[str, float]) -> tuple[str, Vehicle, dict[str, object]]:
    """TOML text and Vehicle for design ``x``, with the reference at the mean-stroke CoM.

    The reference shift c and the avionics position (at the IMU, whose location is given
    relative to the reference) depend on each other; the fixed point is found by
    iteration (contraction factor = avionics mass / total mass, about 0.1).
    """
    planform = planform_from_text(text)
    c = np.zeros(3)
    for _ in range(50):
        values = design_values(x, com_shift=c, planform=planform)
        veh = vehicle_from_text(rewrite_toml(text, values))
        residual = com_at_mean_stroke(veh)
        if np.abs(residual).max() < 2e-7:  # the file rounds positions to 1e-7 m
            break
        c = c + residual
    else:
        raise RuntimeError(f"reference-point iteration did not converge ({residual} m)")
    out = rewrite_toml(text, values)
    return out, veh, values


def residuals(variation: StrokeMassVariation) -> np.ndarray:
    """Relative misses of the mass-property targets."""
    return np.array([
        variation.com_excursion / TARGET_COM_EXCURSION - 1.0,
        variation.max_inertia_change / TARGET_INERTIA_CHANGE - 1.0,
    ])


TARGETS: dict[str, Callable[[StrokeMassVariation], float]] = {
    "com_excursion [m]": lambda v: v.com_excursion,
    "inertia_change [-]": lambda v: v.max_inertia_change,
}


def calibrate_mass(text: str, flight: Mapping[str, float]) -> dict[str, float]:
    """Mass stage: stroke amplitude and mean dihedral for the two mass-property targets.

    The flight-stage variables (``flight``) do not enter the mass properties; the wing
    station and the IMU location (module constants) do.
    """
    names = list(DESIGN_VARIABLES)
    x0 = np.array([DESIGN_VARIABLES[n][0] for n in names])
    lo = np.array([DESIGN_VARIABLES[n][1] for n in names])
    hi = np.array([DESIGN_VARIABLES[n][2] for n in names])

    def fun(x: np.ndarray) -> np.ndarray:
        _, veh, _ = build(text, {**dict(zip(names, x)), **flight})
        return residuals(stroke_variation(veh, n_phase=60))

    # the file rounds values to 6-7 digits: difference steps of 1e-4 (relative) see through it
    sol = least_squares(fun, x0, bounds=(lo, hi), x_scale=x0, diff_step=1e-4, xtol=1e-8,
                        ftol=1e-10)
    if not sol.success or np.abs(sol.fun).max() > 1e-3:
        print(f"warning: calibration residuals {sol.fun} ({sol.message})", file=sys.stderr)
    return {n: float(v) for n, v in zip(names, sol.x)}


def calibrate_flight(text: str, mass: Mapping[str, float], start: Mapping[str, float], *,
                     tol: float = 0.005, max_iter: int = 10,
                     verbose: bool = False) -> dict[str, float]:
    """Flight stage: the sail's tip twist amplitude for the heave-acceleration target.

    Secant iteration on the twist for heave amplitude = 46.1 m/s^2, each trim started
    from the previous orbit (continuation); a step whose trim does not converge is halved
    back toward the last converged point. Stops at |miss| < ``tol`` (relative).
    """
    from ornithopter.errors import TrimError

    name = "twist_amplitude"
    lo, hi = FLIGHT_VARIABLES[name][1:]

    def evaluate(x: float, guess):
        _, veh, _ = build(text, {**mass, name: x})
        fig = flight_figures(veh, guess=guess)
        if verbose:
            print(f"  flight: {name} = {x:.5f}: q {fig.pitch_rate:.3f} rad/s, heave "
                  f"{fig.heave_accel:.3f} m/s^2, f {fig.trim.frequency:.3f} Hz", file=sys.stderr)
        return fig.heave_accel / TARGET_HEAVE_ACCEL - 1.0, fig

    h = 0.02  # first secant step [rad]
    x0 = float(np.clip(start[name], lo, hi))
    g0, fig0 = evaluate(x0, None)
    if abs(g0) < tol:
        return {name: _r(x0, 4)}
    x1 = float(np.clip(x0 - h * np.sign(g0), lo, hi))
    g1, fig1 = evaluate(x1, fig0.trim)
    for _ in range(max_iter):
        if abs(g1) < tol:
            break
        slope = (g1 - g0) / (x1 - x0) if x1 != x0 else 0.0
        step = -g1 / slope if slope > 0 else -h * np.sign(g1)
        step = float(np.clip(step, -2 * h, 2 * h))
        for _half in range(5):
            x2 = float(np.clip(x1 + step, lo, hi))
            try:
                g2, fig2 = evaluate(x2, fig1.trim)
                break
            except TrimError:
                step *= 0.5
        else:
            break
        if x2 == x1:  # at a bound
            break
        x0, g0, x1, g1, fig1 = x1, g1, x2, g2, fig2
    return {name: _r(x1, 4)}


def calibrate(text: str, *, flight: bool = True, verbose: bool = False) -> CalibrationResult:
    """Solve both stages and return the rewritten text.

    With ``flight=False`` the flight-stage values are taken from ``text`` (no flight
    solve, no trim): the mass stage alone, as the file's check of its [cal] values.
    """
    start = flight_design_from_text(text)
    mass = calibrate_mass(text, start)
    fl = calibrate_flight(text, mass, start, verbose=verbose) if flight else start
    design = {**mass, **fl}
    out, veh, values = build(text, design)
    variation = stroke_variation(veh)
    return CalibrationResult(design, values, out, veh, variation, com_at_mean_stroke(veh))


def report(result: CalibrationResult) -> str:
    v = result.variation
    lines = ["design:"]
    lines += [f"  {k} = {x:.6g}" for k, x in result.design.items()]
    lines.append(f"  wing_hinge_x = {WING_HINGE_X} m (build frame), IMU at {IMU_LOCATION} m")
    lines.append("targets (achieved / target, +-20 %):")
    lines.append(f"  CoM excursion   {v.com_excursion:.4f} m / {TARGET_COM_EXCURSION} m")
    lines.append(f"  inertia change  {v.inertia_change.max():.4f} / {TARGET_INERTIA_CHANGE}"
                 f"  (x, y, z: {', '.join(f'{c:.3f}' for c in v.inertia_change)})")
    lines.append(f"  total mass      {result.vehicle.total_mass:.6f} kg / {TOTAL_MASS} kg")
    lines.append("  CoM at mean stroke " + " ".join(f"{c:+.2e}" for c in
                                                   result.com_at_mean_stroke) + " m")
    fig = result.flight
    if fig is not None:
        tr = fig.trim
        lines.append(f"  pitch rate      {fig.pitch_rate:.3f} rad/s / {TARGET_PITCH_RATE} rad/s")
        lines.append(f"  heave accel     {fig.heave_accel:.3f} m/s^2 / {TARGET_HEAVE_ACCEL} m/s^2")
        lines.append(f"  level trim at {tr.airspeed} m/s: f = {tr.frequency:.3f} Hz, " + ", ".join(
            f"{k} {x:.4f}" for k, x in tr.controls.items())
            + f", mean alpha {float(np.mean(tr.orbit['alpha'][:-1])):.4f} rad")
    return "\n".join(lines)


def _flight_ok(fig: FlightFigures) -> bool:
    """The flight figures reproduce what this calibration recorded (within 3 %)."""
    return bool(abs(fig.pitch_rate / ACHIEVED_PITCH_RATE - 1.0) <= 0.03
                and abs(fig.heave_accel / ACHIEVED_HEAVE_ACCEL - 1.0) <= 0.03)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="verify that the file is calibrated; do not write")
    parser.add_argument("--file", type=Path, default=TOML_PATH, help="vehicle TOML to rewrite")
    args = parser.parse_args(argv)
    text = args.file.read_text(encoding="utf-8")
    result = calibrate(text, flight=not args.check, verbose=not args.check)
    # the flight figures of the final vehicle, trimmed from the library's own start
    result = replace(result, flight=flight_figures(result.vehicle))
    print(report(result))
    ok = bool(np.all(np.abs(residuals(result.variation)) <= TOLERANCE))
    if not ok:
        print("error: mass-property targets not met", file=sys.stderr)
        return 1
    miss = flight_residuals(result.flight)
    for name, m in zip(("pitch rate", "heave accel"), miss):
        if abs(m) > TOLERANCE:
            print(f"note: {name} misses the book's figure by {100 * m:+.1f} % (module "
                  "docstring: why)")
    if args.check:
        if result.text != text:
            print("error: the file differs from the calibration (re-run without --check)",
                  file=sys.stderr)
            return 1
        if not _flight_ok(result.flight):
            print("error: the flight figures differ from ACHIEVED_* (re-run the calibration)",
                  file=sys.stderr)
            return 1
        print("file is calibrated")
        return 0
    if result.text != text:
        atomic_write_text(args.file, result.text)
        print(f"rewrote {args.file}")
    else:
        print("file already calibrated")
    if not _flight_ok(result.flight):
        print("note: update ACHIEVED_PITCH_RATE / ACHIEVED_HEAVE_ACCEL to the figures above")
    return 0


if __name__ == "__main__":
    sys.exit(main())
