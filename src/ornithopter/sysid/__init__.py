"""System identification: equation error, model structure, output error, frequency domain.

Klein & Morelli, *Aircraft System Identification* (AIAA 2006), chapters 5-7, applied as in
Grauer & Hubbard (2013). Public names are imported lazily.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    "lesq": "ornithopter.sysid.regression",
    "LesqResult": "ornithopter.sysid.regression",
    "format_table": "ornithopter.sysid.regression",
    "fit_statistics": "ornithopter.sysid.regression",
    "FitStatistics": "ornithopter.sysid.regression",
    "residual_diagnostics": "ornithopter.sysid.regression",
    "ResidualDiagnostics": "ornithopter.sysid.regression",
    "stepwise": "ornithopter.sysid.structure",
    "StepwiseResult": "ornithopter.sysid.structure",
    "StepRecord": "ornithopter.sysid.structure",
    "orthogonal_functions": "ornithopter.sysid.structure",
    "OrthogonalFunctionsResult": "ornithopter.sysid.structure",
    "Candidates": "ornithopter.sysid.structure",
    "polynomial_candidates": "ornithopter.sysid.structure",
    "harmonic_candidates": "ornithopter.sysid.structure",
    "output_error": "ornithopter.sysid.oem",
    "OutputErrorResult": "ornithopter.sysid.oem",
    "Manoeuvre": "ornithopter.sysid.oem",
    "LinearStateSpaceModel": "ornithopter.sysid.oem",
    "NonlinearStateSpaceModel": "ornithopter.sysid.oem",
    "frequency": "ornithopter.sysid.frequency",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name == "frequency":
        return importlib.import_module("ornithopter.sysid.frequency")
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'ornithopter.sysid' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
