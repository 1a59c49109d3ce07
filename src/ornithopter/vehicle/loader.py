"""Read a vehicle description (TOML) into frozen data classes, with full schema validation.

File format (``schema_version = 1``; SI units, angles in radians; DESIGN.md frames)::

    schema_version = 1              # required, integer
    name = "slowhawk2"              # required, string

    [reference]                     # optional: reference geometry of aero coefficients
    area = 0.30                     # [m^2] > 0      span, chord, tail_area, tail_span,
    point = [0.0, 0.0, 0.0]         # [m] (3,)       tail_chord: [m] or [m^2] > 0
    rates = "dimensional"           # "dimensional" (rad/s) or "normalized" (q c / 2V)
    dynamic_pressure = "fuselage"   # free text: whose airspeed sets the reference q

    [stroke]                        # required: the default wing motion (vehicle.Stroke)
    frequency = 4.0                 # [Hz] > 0
    amplitude = 0.6                 # [rad] >= 0
    mean = 0.1                      # [rad], default 0
    harmonics = [[0.0, 0.0]]        # [rad] (a_k, b_k) for k = 2, 3, ..., default []

    [[bodies]]                      # required, tree order; the first is the fuselage (root)
    name = "fuselage"               # unique, non-empty
    mass = 0.37                     # [kg] > 0 (0 only for a massless link with a child,
    com = [0.0, 0.0, 0.01]          #      which must then have zero inertia)
    inertia = [[...], [...], [...]] # [kg m^2] about the CoM, body axes, symmetric positive
                                    # definite, principal moments obey the triangle inequality
    [[bodies]]
    name = "wing_right"
    parent = "fuselage"             # required for every body but the first; must come earlier
    ...
    [bodies.joint]                  # required for every body but the first
    axis = [-1.0, 0.0, 0.0]         # parent frame, nonzero; non-unit axes are normalised
    origin = [0.0, 0.01, -0.03]     # [m] parent frame
    rotation = [[1,0,0],[0,1,0],[0,0,1]]  # optional; orthonormal within 1e-6, det +1
    stiffness = 0.0                 # [N m/rad] >= 0, optional
    damping = 0.0                   # [N m s/rad] >= 0, optional
    limits = [-1.2, 1.2]            # [rad] lower < upper, optional
    role = "wing_right"             # optional, one of vehicle.JOINT_ROLES, each used once

    [[surfaces]]                    # optional: name (unique), kind (string), body (a body
    [[actuators]]                   # name, surfaces only); every other key is the model's
    [[sensors]]                     # params, stored read-only as read
                                    # (tables -> mappings, arrays -> tuples; aero/ etc.
                                    # validate them)

Decisions (documented here so they are no surprise): a non-unit joint axis is divided
by its norm (a zero axis is an error); a joint rotation that is orthonormal to within
1e-6 is projected onto the nearest rotation (polar decomposition) so typed cosines such
as 0.7071 are accepted; TOML integers are accepted where floats are expected, booleans
are not. Unknown keys are errors everywhere except inside surface / actuator / sensor
params. Files are only read, never written.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ornithopter.errors import VehicleError
from ornithopter.vehicle.model import (
    JOINT_ROLES,
    Actuator,
    Body,
    Joint,
    Sensor,
    Stroke,
    Surface,
    Vehicle,
)

__all__ = ["DEFAULT_SOURCE", "SCHEMA_VERSION", "default_vehicle_text", "load_vehicle",
           "vehicle_from_dict"]

DEFAULT_SOURCE = "<embedded slowhawk2>"
SCHEMA_VERSION = 1

_TOP_KEYS = {"schema_version", "name", "reference", "stroke", "bodies", "surfaces",
             "actuators", "sensors"}
_REQUIRED_TOP = ("schema_version", "name", "stroke", "bodies")
_REFERENCE_POSITIVE = ("area", "span", "chord", "tail_area", "tail_span", "tail_chord")
_REFERENCE_KEYS = {*_REFERENCE_POSITIVE, "point", "rates", "dynamic_pressure"}
_RATE_CONVENTIONS = ("dimensional", "normalized")
_STROKE_KEYS = {"frequency", "amplitude", "mean", "harmonics"}
_BODY_KEYS = {"name", "parent", "mass", "com", "inertia", "joint"}
_JOINT_KEYS = {"axis", "origin", "rotation", "stiffness", "damping", "limits", "role"}
_ROTATION_TOL = 1e-6
_SYMMETRY_TOL = 1e-9  # relative to the largest inertia element
_TRIANGLE_TOL = 1e-9  # relative to the trace


def default_vehicle_text() -> str:
    """The text of the embedded default vehicle file ``data/slowhawk2.toml``."""
    return resources.files("ornithopter.vehicle").joinpath("data/slowhawk2.toml").read_text(
        encoding="utf-8")


def load_vehicle(path: str | Path | None = None) -> Vehicle:
    """Load and validate a vehicle file, or the embedded default when ``path`` is None.

    Parameters
    ----------
    path : str or pathlib.Path, optional
        A TOML vehicle description (format in this module's docstring). None loads the
        embedded Slow Hawk II-class default (``Vehicle.source == "<embedded slowhawk2>"``).

    Returns
    -------
    Vehicle
        Frozen; bodies in tree order, bodies[0] the fuselage.

    Raises
    ------
    VehicleError
        Naming the file and the offending field (e.g. ``bodies[2].inertia``) on a missing
        or unreadable file, corrupt TOML, or any schema violation.

    Examples
    --------
    >>> import ornithopter as orn
    >>> veh = orn.load_vehicle()
    >>> [b.name for b in veh.bodies][:3]
    ['fuselage', 'wing_right', 'wing_left']
    """
    if path is None:
        text = default_vehicle_text()
        source = DEFAULT_SOURCE
    else:
        if not isinstance(path, (str, Path)):
            raise VehicleError(f"path must be a str or Path, got {type(path).__name__}")
        source = str(path)
        p = Path(path)
        if p.is_dir():
            raise VehicleError("is a directory, not a vehicle file", file=source)
        try:
            text = p.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise VehicleError("vehicle file not found", file=source) from None
        except UnicodeDecodeError as exc:
            raise VehicleError(f"not UTF-8 text: {exc.reason}", file=source) from None
        except OSError as exc:
            raise VehicleError(f"cannot read vehicle file: {exc.strerror}", file=source) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise VehicleError(f"not valid TOML: {exc}", file=source) from None
    return vehicle_from_dict(data, source=source)


def vehicle_from_dict(data: Mapping[str, Any], *, source: str = "<dict>") -> Vehicle:
    """Validate a parsed vehicle mapping (the TOML document) and build the Vehicle.

    Parameters
    ----------
    data : Mapping
        The document, as ``tomllib`` returns it (not modified).
    source : str
        Named in error messages and stored as ``Vehicle.source``.

    Returns
    -------
    Vehicle

    Raises
    ------
    VehicleError
        On any schema violation (see ``load_vehicle``).
    """
    return _Reader(source).vehicle(data)


class _Reader:
    """Validation helpers bound to one source (for the error messages)."""

    def __init__(self, source: str):
        self.source = source

    # ------------------------------------------------------------------ primitives
    def fail(self, field: str | None, message: str) -> VehicleError:
        return VehicleError(message, file=self.source, field=field)

    def table(self, value: Any, field: str) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(field, f"must be a table, got {_tname(value)}")
        return value

    def keys(self, table: Mapping[str, Any], field: str | None, allowed: set[str],
             required: tuple[str, ...] = ()) -> None:
        prefix = f"{field}." if field else ""
        for key in required:
            if key not in table:
                raise self.fail(f"{prefix}{key}", "missing required key")
        unknown = sorted(set(table) - allowed)
        if unknown:
            raise self.fail(f"{prefix}{unknown[0]}",
                            f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def string(self, value: Any, field: str, *, nonempty: bool = True) -> str:
        if not isinstance(value, str):
            raise self.fail(field, f"must be a string, got {_tname(value)}")
        if nonempty and not value.strip():
            raise self.fail(field, "must not be empty")
        return value

    def number(self, value: Any, field: str, *, minimum: float | None = None,
               positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(field, f"must be a number, got {_tname(value)}")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(field, f"must be finite, got {x}")
        if positive and x <= 0.0:
            raise self.fail(field, f"must be > 0, got {x:g}")
        if minimum is not None and x < minimum:
            raise self.fail(field, f"must be >= {minimum:g}, got {x:g}")
        return x

    def array(self, value: Any, field: str, shape: tuple[int, ...]) -> np.ndarray:
        def walk(v: Any, dims: tuple[int, ...], path: str) -> list:
            if not dims:
                return self.number(v, field)
            if not isinstance(v, list) or len(v) != dims[0]:
                got = f"a list of {len(v)}" if isinstance(v, list) else _tname(v)
                raise self.fail(field, f"must have shape {shape}, got {got}"
                                + (f" at {path}" if path else ""))
            return [walk(x, dims[1:], f"{path}[{i}]") for i, x in enumerate(v)]

        return np.array(walk(value, shape, ""), dtype=float)

    def array_of_tables(self, value: Any, field: str) -> list[Mapping[str, Any]]:
        if not isinstance(value, list):
            raise self.fail(field, f"must be an array of tables, got {_tname(value)}")
        for i, item in enumerate(value):
            self.table(item, f"{field}[{i}]")
        return value

    # ------------------------------------------------------------------ sections
    def vehicle(self, data: Any) -> Vehicle:
        data = self.table(data, "<document>")
        self.keys(data, None, _TOP_KEYS, _REQUIRED_TOP)
        version = data["schema_version"]
        if isinstance(version, bool) or not isinstance(version, int):
            raise self.fail("schema_version", f"must be an integer, got {_tname(version)}")
        if version != SCHEMA_VERSION:
            raise self.fail("schema_version",
                            f"unsupported version {version} (this library reads "
                            f"{SCHEMA_VERSION})")
        name = self.string(data["name"], "name")
        reference = self.reference(data.get("reference", {}))
        stroke = self.stroke(data["stroke"])
        bodies = self.bodies(data["bodies"])
        names = [b.name for b in bodies]
        surfaces = tuple(self.attachments(data.get("surfaces", []), "surfaces", names))
        actuators = tuple(self.attachments(data.get("actuators", []), "actuators", None))
        sensors = tuple(self.attachments(data.get("sensors", []), "sensors", None))
        return Vehicle(
            name=name,
            bodies=tuple(bodies),
            stroke=stroke,
            surfaces=tuple(Surface(n, b, k, p) for n, k, p, b in surfaces),
            actuators=tuple(Actuator(n, k, p) for n, k, p, _ in actuators),
            sensors=tuple(Sensor(n, k, p) for n, k, p, _ in sensors),
            reference=reference,
            source=self.source,
            schema_version=version,
        )

    def reference(self, value: Any) -> dict[str, Any]:
        ref = self.table(value, "reference")
        self.keys(ref, "reference", _REFERENCE_KEYS)
        out: dict[str, Any] = {}
        for key in _REFERENCE_POSITIVE:
            if key in ref:
                out[key] = self.number(ref[key], f"reference.{key}", positive=True)
        if "point" in ref:
            out["point"] = tuple(self.array(ref["point"], "reference.point", (3,)).tolist())
        if "rates" in ref:
            rates = self.string(ref["rates"], "reference.rates")
            if rates not in _RATE_CONVENTIONS:
                raise self.fail("reference.rates",
                                f"must be one of {', '.join(_RATE_CONVENTIONS)}, got {rates!r}")
            out["rates"] = rates
        if "dynamic_pressure" in ref:
            out["dynamic_pressure"] = self.string(ref["dynamic_pressure"],
                                                  "reference.dynamic_pressure")
        return out

    def stroke(self, value: Any) -> Stroke:
        s = self.table(value, "stroke")
        self.keys(s, "stroke", _STROKE_KEYS, ("frequency", "amplitude"))
        freq = self.number(s["frequency"], "stroke.frequency", positive=True)
        amp = self.number(s["amplitude"], "stroke.amplitude", minimum=0.0)
        mean = self.number(s.get("mean", 0.0), "stroke.mean")
        harm = s.get("harmonics", [])
        if not isinstance(harm, list):
            raise self.fail("stroke.harmonics", f"must be a list of [a, b] pairs, got "
                                                f"{_tname(harm)}")
        pairs = tuple(
            tuple(self.array(h, f"stroke.harmonics[{i}]", (2,)).tolist())
            for i, h in enumerate(harm)
        )
        return Stroke(freq, amp, mean, pairs)

    def bodies(self, value: Any) -> list[Body]:
        items = self.array_of_tables(value, "bodies")
        if not items:
            raise self.fail("bodies", "needs at least one body (the fuselage)")
        names: list[str] = []
        for i, b in enumerate(items):
            self.keys(b, f"bodies[{i}]", _BODY_KEYS, ("name", "mass", "com", "inertia"))
            name = self.string(b["name"], f"bodies[{i}].name")
            if name in names:
                raise self.fail(f"bodies[{i}].name",
                                f"duplicate body name {name!r} (also bodies[{names.index(name)}])")
            names.append(name)
        parents = self.tree(items, names)
        has_child = {p for p in parents if p >= 0}
        roles: dict[str, int] = {}
        out = []
        for i, b in enumerate(items):
            f = f"bodies[{i}]"
            mass = self.number(b["mass"], f"{f}.mass", minimum=0.0)
            com = self.array(b["com"], f"{f}.com", (3,))
            inertia = self.array(b["inertia"], f"{f}.inertia", (3, 3))
            if mass == 0.0:
                if i not in has_child:
                    raise self.fail(f"{f}.mass", "must be > 0 (mass 0 is allowed only for a "
                                                 "massless link that has a child)")
                if np.any(inertia != 0.0):
                    raise self.fail(f"{f}.inertia", "must be all zero for a massless link")
            else:
                self.check_inertia(inertia, f"{f}.inertia")
            joint = None
            if i == 0:
                if "joint" in b:
                    raise self.fail(f"{f}.joint", "the root body (fuselage) has no joint")
            else:
                if "joint" not in b:
                    raise self.fail(f"{f}.joint", "missing required key")
                joint = self.joint(b["joint"], f"{f}.joint")
                if joint.role:
                    if joint.role in roles:
                        raise self.fail(f"{f}.joint.role",
                                        f"role {joint.role!r} already used by "
                                        f"bodies[{roles[joint.role]}]")
                    roles[joint.role] = i
            out.append(Body(names[i], parents[i], mass, com, inertia, joint))
        return out

    def tree(self, items: list[Mapping[str, Any]], names: list[str]) -> list[int]:
        """Parent indices; the parent must exist and come before its child."""
        index = {n: i for i, n in enumerate(names)}
        parent_names: list[str | None] = []
        for i, b in enumerate(items):
            f = f"bodies[{i}].parent"
            if i == 0:
                if "parent" in b:
                    raise self.fail(f, "the first body is the root (fuselage) and has no parent")
                parent_names.append(None)
                continue
            if "parent" not in b:
                raise self.fail(f, "missing required key (only the first body is the root)")
            parent_names.append(self.string(b["parent"], f))
        parents = [-1]
        for i in range(1, len(items)):
            f = f"bodies[{i}].parent"
            pname = parent_names[i]
            if pname not in index:
                raise self.fail(f, f"unknown parent {pname!r}")
            j = index[pname]
            if j == i:
                raise self.fail(f, f"cycle: body {names[i]!r} is its own parent")
            if j > i:
                # follow the parent chain from j: does it come back to i?
                chain, visited, k = [names[i], names[j]], {i, j}, j
                while parent_names[k] in index:
                    k = index[parent_names[k]]
                    if k == i:
                        raise self.fail(f, "cycle in the body tree: "
                                           + " -> ".join([*chain, names[i]]))
                    if k in visited:
                        break
                    chain.append(names[k])
                    visited.add(k)
                raise self.fail(f, f"parent {pname!r} (bodies[{j}]) comes after its child: "
                                   "list bodies in tree order")
            parents.append(j)
        return parents

    def check_inertia(self, I: np.ndarray, field: str) -> None:
        scale = float(np.abs(I).max())
        asym = float(np.abs(I - I.T).max())
        if asym > _SYMMETRY_TOL * max(scale, 1e-300):
            raise self.fail(field, f"not symmetric (max |I - I^T| = {asym:.3g} kg m^2)")
        lam = np.linalg.eigvalsh(0.5 * (I + I.T))
        if lam[0] <= 0.0:
            raise self.fail(field, "not positive definite (principal moments "
                                   f"{', '.join(f'{x:.4g}' for x in lam)} kg m^2)")
        tol = _TRIANGLE_TOL * float(lam.sum())
        if lam[2] > lam[0] + lam[1] + tol:
            raise self.fail(field, "principal moments violate the triangle inequality "
                                   f"({lam[2]:.4g} > {lam[0]:.4g} + {lam[1]:.4g} kg m^2): "
                                   "no rigid mass distribution has them")

    def joint(self, value: Any, f: str) -> Joint:
        j = self.table(value, f)
        self.keys(j, f, _JOINT_KEYS, ("axis", "origin"))
        axis = self.array(j["axis"], f"{f}.axis", (3,))
        n = float(np.linalg.norm(axis))
        if n < 1e-12:
            raise self.fail(f"{f}.axis", "zero joint axis")
        axis = axis / n
        origin = self.array(j["origin"], f"{f}.origin", (3,))
        rot = np.eye(3)
        if "rotation" in j:
            rot = self.array(j["rotation"], f"{f}.rotation", (3, 3))
            err = float(np.abs(rot.T @ rot - np.eye(3)).max())
            if err > _ROTATION_TOL:
                raise self.fail(f"{f}.rotation",
                                f"not orthonormal (max |R^T R - I| = {err:.3g} > "
                                f"{_ROTATION_TOL:g})")
            if np.linalg.det(rot) <= 0.0:
                raise self.fail(f"{f}.rotation", "det = -1: a reflection, not a rotation")
            u, _, vt = np.linalg.svd(rot)
            rot = u @ vt  # nearest rotation (polar factor)
        stiffness = self.number(j.get("stiffness", 0.0), f"{f}.stiffness", minimum=0.0)
        damping = self.number(j.get("damping", 0.0), f"{f}.damping", minimum=0.0)
        limits = None
        if "limits" in j:
            lo, hi = self.array(j["limits"], f"{f}.limits", (2,))
            if not lo < hi:
                raise self.fail(f"{f}.limits", f"lower limit {lo:g} must be < upper {hi:g}")
            limits = (float(lo), float(hi))
        role = ""
        if "role" in j:
            role = self.string(j["role"], f"{f}.role")
            if role not in JOINT_ROLES:
                raise self.fail(f"{f}.role",
                                f"unknown joint role {role!r} (known: {', '.join(JOINT_ROLES)})")
        return Joint(axis=axis, origin=origin, rotation=rot, stiffness=stiffness,
                     damping=damping, limits=limits, role=role)

    def attachments(self, value: Any, section: str,
                    body_names: list[str] | None) -> list[tuple[str, str, dict, int]]:
        items = self.array_of_tables(value, section)
        out = []
        seen: dict[str, int] = {}
        required = ("name", "kind", "body") if body_names is not None else ("name", "kind")
        for i, x in enumerate(items):
            f = f"{section}[{i}]"
            for key in required:
                if key not in x:
                    raise self.fail(f"{f}.{key}", "missing required key")
            name = self.string(x["name"], f"{f}.name")
            if name in seen:
                raise self.fail(f"{f}.name", f"duplicate name {name!r} (also {section}"
                                             f"[{seen[name]}])")
            seen[name] = i
            kind = self.string(x["kind"], f"{f}.kind")
            body = -1
            if body_names is not None:
                bname = self.string(x["body"], f"{f}.body")
                if bname not in body_names:
                    raise self.fail(f"{f}.body", f"unknown body {bname!r}")
                body = body_names.index(bname)
            params = {k: _deep_freeze(v) for k, v in x.items()
                      if k not in ("name", "kind", "body")}
            out.append((name, kind, params, body))
        return out


def _deep_freeze(value: Any) -> Any:
    """Read-only copy of a TOML value: tables -> MappingProxyType, arrays -> tuples."""
    if isinstance(value, Mapping):
        return MappingProxyType({k: _deep_freeze(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(_deep_freeze(v) for v in value)
    return value


def _tname(value: Any) -> str:
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list):
        return "a list"
    return type(value).__name__
