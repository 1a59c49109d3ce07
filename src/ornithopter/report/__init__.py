"""Figures and reports. The only package that imports matplotlib, always lazily.

Each figure is a function taking result objects (or a Vehicle) and returning a
``matplotlib.figure.Figure``; nothing here is imported by the numerical core. Public
names are resolved on first use, so ``import ornithopter.report`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    "plot_vehicle": "ornithopter.report.vehicle_plot",
    "save_figure": "ornithopter.report.vehicle_plot",
    "stability_map": "ornithopter.report.batch_plots",
    "montecarlo_summary": "ornithopter.report.batch_plots",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'ornithopter.report' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
