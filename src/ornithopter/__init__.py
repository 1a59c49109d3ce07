"""ornithopter: flight dynamics, system identification and control of flapping-wing robots.

The public names are imported lazily, so that ``import ornithopter`` is cheap and the
numerical core never pulls in plotting or the command line.

Examples
--------
>>> import ornithopter as orn
>>> veh = orn.load_vehicle()
>>> veh.bodies[0].name
'fuselage'
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    "load_vehicle": "ornithopter.vehicle",
    "Vehicle": "ornithopter.vehicle",
    "Body": "ornithopter.vehicle",
    "Joint": "ornithopter.vehicle",
    "MultibodySystem": "ornithopter.multibody",
    "FlightLog": "ornithopter.log",
    "read_log": "ornithopter.data",
    "write_log": "ornithopter.data",
    "FlightModel": "ornithopter.sim",
    "simulate": "ornithopter.sim",
    "trim": "ornithopter.linear.periodic_trim",
    "linearize": "ornithopter.linear.linearization",
    "floquet": "ornithopter.linear",
    "simulate_closed_loop": "ornithopter.sim.closed_loop",
}
_SUBMODULES = {
    "errors",
    "rotations",
    "vehicle",
    "multibody",
    "log",
    "aero",
    "actuators",
    "sensors",
    "sim",
    "data",
    "estimation",
    "sysid",
    "linear",
    "control",
    "report",
    "batch",
}

__all__ = sorted([*_EXPORTS, *_SUBMODULES])


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    if name in _SUBMODULES:
        return importlib.import_module(f"ornithopter.{name}")
    raise AttributeError(f"module 'ornithopter' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
