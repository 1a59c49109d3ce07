"""Ornithopter identification workflows: actuators, tail (wind tunnel), wings, output error.

Grauer & Hubbard (2013), ch. 5-7, as done for the book's vehicle:

- :func:`identify_drive`, :func:`identify_servo` (:mod:`.actuator`) — flapping drive
  (gain, offset, time constant) from throttle and stroke timing; servo (wn, zeta) from
  commands and tail angles;
- :func:`wind_tunnel_sweep` (:mod:`.wind_tunnel`) and :func:`identify_tail` (:mod:`.tail`)
  — balance sweeps of the tail and stepwise identification of the tail polynomial;
- :func:`identify_wing` (:mod:`.wing`) — wing loads from flight data through the
  multibody inverse dynamics, tail subtracted, stepwise regression;
- :class:`FlightOutputErrorModel` (:mod:`.flight_oe`) — the full flight model as an
  :func:`ornithopter.sysid.output_error` model.

Public names are imported lazily.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    "WindTunnelData": "wind_tunnel",
    "wind_tunnel_sweep": "wind_tunnel",
    "sweep_grid": "wind_tunnel",
    "TailIdentification": "tail",
    "identify_tail": "tail",
    "monomial_candidates": "tail",
    "DriveIdentification": "actuator",
    "ServoIdentification": "actuator",
    "identify_drive": "actuator",
    "identify_servo": "actuator",
    "WingIdentification": "wing",
    "identify_wing": "wing",
    "wing_loads": "wing",
    "FlightOutputErrorModel": "flight_oe",
    "RunCounter": "flight_oe",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        mod = importlib.import_module(f"ornithopter.sysid.workflows.{_EXPORTS[name]}")
        return getattr(mod, name)
    raise AttributeError(f"module 'ornithopter.sysid.workflows' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
