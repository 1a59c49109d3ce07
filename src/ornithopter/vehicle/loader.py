"""Read a vehicle description (TOML) into frozen data classes.

MINIMAL DRAFT: no validation yet (the vehicle issue adds the schema checks).
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from ornithopter.errors import VehicleError
from ornithopter.vehicle.model import Actuator, Body, Joint, Sensor, Stroke, Surface, Vehicle

__all__ = ["load_vehicle", "vehicle_from_dict"]

DEFAULT_SOURCE = "<embedded slowhawk2>"


def load_vehicle(path: str | Path | None = None) -> Vehicle:
    """Load a vehicle file, or the embedded default (Slow Hawk II class) when ``path`` is None."""
    if path is None:
        text = resources.files("ornithopter.vehicle").joinpath("data/slowhawk2.toml").read_text()
        source = DEFAULT_SOURCE
    else:
        source = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise VehicleError(f"cannot read vehicle file: {exc.strerror}", file=source) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise VehicleError(f"not valid TOML: {exc}", file=source) from None
    return vehicle_from_dict(data, source=source)


def vehicle_from_dict(data: dict[str, Any], *, source: str = "<dict>") -> Vehicle:
    """Build a Vehicle from the parsed TOML mapping (see ``load_vehicle``)."""
    names = [b["name"] for b in data["bodies"]]
    bodies = []
    for b in data["bodies"]:
        joint = None
        if "joint" in b:
            j = b["joint"]
            joint = Joint(
                axis=j["axis"],
                origin=j["origin"],
                rotation=j.get("rotation", [[1, 0, 0], [0, 1, 0], [0, 0, 1]]),
                stiffness=j.get("stiffness", 0.0),
                damping=j.get("damping", 0.0),
                limits=tuple(j["limits"]) if "limits" in j else None,
                role=j.get("role", ""),
            )
        parent = names.index(b["parent"]) if "parent" in b else -1
        bodies.append(Body(b["name"], parent, b["mass"], b["com"], b["inertia"], joint))
    s = data["stroke"]
    stroke = Stroke(s["frequency"], s["amplitude"], s.get("mean", 0.0),
                    tuple(tuple(h) for h in s.get("harmonics", [])))
    return Vehicle(
        name=data.get("name", ""),
        bodies=tuple(bodies),
        stroke=stroke,
        surfaces=tuple(Surface(x["name"], names.index(x["body"]), x["kind"],
                               {k: v for k, v in x.items() if k not in ("name", "body", "kind")})
                       for x in data.get("surfaces", [])),
        actuators=tuple(Actuator(x["name"], x["kind"], x) for x in data.get("actuators", [])),
        sensors=tuple(Sensor(x["name"], x["kind"], x) for x in data.get("sensors", [])),
        reference=data.get("reference", {}),
        source=source,
        schema_version=data.get("schema_version", 1),
    )
