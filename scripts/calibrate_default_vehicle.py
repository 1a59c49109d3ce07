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
   centred on the IMU location of the file's sensors section (given from that point);
4. rewrites the ``[cal]`` values of the TOML file in place (comments and every section
   it does not own are kept byte for byte; atomic write).

Usage::

    .venv/bin/python scripts/calibrate_default_vehicle.py           # rewrite the file
    .venv/bin/python scripts/calibrate_default_vehicle.py --check   # verify, no write

Later issues add flight-dynamic targets (pitch-rate and heave-acceleration amplitudes):
add a function to ``TARGETS`` and a design variable to ``DESIGN_VARIABLES``.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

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

# ----------------------------------------------------------------------------- geometry
# All [est] unless tagged; metres, in the "build frame": origin midway between the two
# wing hinges, FRD axes. The reference shift to the composite CoM is applied at the end.
SEMI_SPAN_WING = 0.60  # hinge to tip [m]: 2 (0.01 + 0.60) = 1.22 m span [book]
HINGE_Y = 0.01  # wing hinge offset from the centre line [m]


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

    Masses and inertias are rounded to 7 significant digits, positions to 1e-7 m; the
    fuselage mass is what the rounded others leave of the total, so the total is exact.
    """
    wm = _r(WING_MASS)
    tail_m = _r(TAIL_MASS)
    fus_m = _r(TOTAL_MASS - 2 * wm - tail_m, 9)
    right = wing_right(wm, planform)
    left = mirror_y(right)
    tail = tail_plate()
    shift = np.asarray(com_shift, float)
    avionics = None if imu_location is None else np.asarray(imu_location, float) + shift
    fus = fuselage(fus_m, avionics_centre=avionics)
    hinge = np.array([0.0, HINGE_Y, 0.0])
    pos = 7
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
        "bodies[2].joint.origin": _rv(np.array([0.0, -HINGE_Y, 0.0]) - shift, decimals=pos),
        "bodies[3].joint.origin": _rv(np.array([TAIL_HINGE_X, 0.0, 0.0]) - shift,
                                      decimals=pos),
        "bodies[4].mass": tail_m,
        "bodies[4].com": _rv(tail.com, decimals=pos),
        "bodies[4].inertia": _rv(tail.inertia),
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

    Only keys in [stroke], [[bodies]] and [bodies.joint] are touched; every ``[cal]`` line
    there must have a value in ``values`` and every value must find its line.
    """
    out = []
    ctx: str | None = None
    n_body = -1
    done = set()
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
            out.append(line)
            continue
        key = _KEY.match(body)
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


def imu_location_from_text(text: str) -> np.ndarray | None:
    """The IMU ``location`` [m] (fuselage axes, from the reference point) in ``text``."""
    import tomllib

    for sensor in tomllib.loads(text).get("sensors", []):
        if sensor.get("kind") == "imu" and "location" in sensor:
            return np.asarray(sensor["location"], float)
    return None


def build(text: str, x: Mapping[str, float]) -> tuple[str, Vehicle, dict[str, object]]:
    """TOML text and Vehicle for design ``x``, with the reference at the mean-stroke CoM.

    The reference shift c and the avionics position (at the IMU, whose location the file
    gives relative to the reference) depend on each other; the fixed point is found by
    iteration (contraction factor = avionics mass / total mass, about 0.1).
    """
    planform = planform_from_text(text)
    imu = imu_location_from_text(text)
    c = np.zeros(3)
    for _ in range(50):
        values = design_values(x, com_shift=c, planform=planform, imu_location=imu)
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


def calibrate(text: str) -> CalibrationResult:
    """Solve the design variables for the targets and return the rewritten text."""
    names = list(DESIGN_VARIABLES)
    x0 = np.array([DESIGN_VARIABLES[n][0] for n in names])
    lo = np.array([DESIGN_VARIABLES[n][1] for n in names])
    hi = np.array([DESIGN_VARIABLES[n][2] for n in names])

    def fun(x: np.ndarray) -> np.ndarray:
        _, veh, _ = build(text, dict(zip(names, x)))
        return residuals(stroke_variation(veh, n_phase=60))

    # the file rounds values to 6-7 digits: difference steps of 1e-4 (relative) see through it
    sol = least_squares(fun, x0, bounds=(lo, hi), x_scale=x0, diff_step=1e-4, xtol=1e-8,
                        ftol=1e-10)
    if not sol.success or np.abs(sol.fun).max() > 1e-3:
        print(f"warning: calibration residuals {sol.fun} ({sol.message})", file=sys.stderr)
    design = {n: float(v) for n, v in zip(names, sol.x)}
    out, veh, values = build(text, design)
    variation = stroke_variation(veh)
    return CalibrationResult(design, values, out, veh, variation, com_at_mean_stroke(veh))


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and os.replace."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def report(result: CalibrationResult) -> str:
    v = result.variation
    lines = ["design:"]
    lines += [f"  {k} = {x:.6g}" for k, x in result.design.items()]
    lines.append("targets (achieved / target, +-20 %):")
    lines.append(f"  CoM excursion   {v.com_excursion:.4f} m / {TARGET_COM_EXCURSION} m")
    lines.append(f"  inertia change  {v.inertia_change.max():.4f} / {TARGET_INERTIA_CHANGE}"
                 f"  (x, y, z: {', '.join(f'{c:.3f}' for c in v.inertia_change)})")
    lines.append(f"  total mass      {result.vehicle.total_mass:.6f} kg / {TOTAL_MASS} kg")
    lines.append("  CoM at mean stroke " + " ".join(f"{c:+.2e}" for c in
                                                   result.com_at_mean_stroke) + " m")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--check", action="store_true",
                        help="verify that the file is calibrated; do not write")
    parser.add_argument("--file", type=Path, default=TOML_PATH, help="vehicle TOML to rewrite")
    args = parser.parse_args(argv)
    text = args.file.read_text(encoding="utf-8")
    result = calibrate(text)
    print(report(result))
    ok = bool(np.all(np.abs(residuals(result.variation)) <= TOLERANCE))
    if not ok:
        print("error: targets not met", file=sys.stderr)
        return 1
    if args.check:
        if result.text != text:
            print("error: the file differs from the calibration (re-run without --check)",
                  file=sys.stderr)
            return 1
        print("file is calibrated")
        return 0
    if result.text != text:
        write_atomic(args.file, result.text)
        print(f"rewrote {args.file}")
    else:
        print("file already calibrated")
    return 0


if __name__ == "__main__":
    sys.exit(main())

