"""Simulation: the assembled flight model, integrators and designed input signals.

Public names are imported lazily from their submodules (``inputs`` for the designed
inputs; the flight model and ``simulate`` are added by their module).
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> submodule (relative to ornithopter.sim) that defines it
_EXPORTS: dict[str, str] = {
    "Doublet": "inputs",
    "Input3211": "inputs",
    "Multisine": "inputs",
    "MultisineDesign": "inputs",
    "doublet": "inputs",
    "input_3211": "inputs",
    "design_multisines": "inputs",
    "relative_peak_factor": "inputs",
    "schroeder_phases": "inputs",
    "FlightModel": "flight",
    "FlightParams": "flight",
    "simulate": "simulation",
    "simulate_closed_loop": "closed_loop",
    "SampledFeedback": "closed_loop",
    "ClosedLoopResult": "closed_loop",
}


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        module = importlib.import_module(f"ornithopter.sim.{_EXPORTS[name]}")
        return getattr(module, name)
    if name in ("inputs", "flight", "simulation"):
        return importlib.import_module(f"ornithopter.sim.{name}")
    raise AttributeError(f"module 'ornithopter.sim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*_EXPORTS, "inputs"])


def warm() -> None:
    """Compile the flight-model kernels (``make warm``)."""
    from ornithopter.sim.flight import warm as _warm

    _warm()
