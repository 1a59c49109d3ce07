"""Feedback control on linear models: LQR on the averaged (LTI) model, stroke-synchronous
periodic LQR on the lifted LTP model, the periodic Kalman filter and periodic LQG (output
feedback), discrete controllers at an avionics rate with a zero-order hold and a
computation delay, closed-loop Floquet multipliers, loop margins, LQ costs, and the check
of the averaged model against Floquet analysis (SPEC §7, issue 6 item 7).

Names are imported lazily.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS: dict[str, str] = {
    "LQRResult": "ornithopter.control.averaged",
    "lqr": "ornithopter.control.averaged",
    "dlqr": "ornithopter.control.averaged",
    "PeriodicLQR": "ornithopter.control.periodic",
    "periodic_lqr": "ornithopter.control.periodic",
    "periodic_riccati_residual": "ornithopter.control.periodic",
    "closed_loop_multipliers": "ornithopter.control.periodic",
    "periodic_lq_cost": "ornithopter.control.periodic",
    "DiscreteController": "ornithopter.control.sampled",
    "discrete_controller": "ornithopter.control.sampled",
    "PeriodicKalman": "ornithopter.control.estimation",
    "periodic_kalman": "ornithopter.control.estimation",
    "kalman_riccati_residual": "ornithopter.control.estimation",
    "measured_plant": "ornithopter.control.estimation",
    "PeriodicLQG": "ornithopter.control.estimation",
    "periodic_lqg": "ornithopter.control.estimation",
    "lqg_closed_loop": "ornithopter.control.estimation",
    "AveragingCheck": "ornithopter.control.averaging",
    "averaging_check": "ornithopter.control.averaging",
    "FilteredLoop": "ornithopter.control.filtered",
    "stroke_filtered_loop": "ornithopter.control.filtered",
    "LoopMargins": "ornithopter.control.analysis",
    "loop_margins": "ornithopter.control.analysis",
    "lq_cost": "ornithopter.control.analysis",
    "DesignComparison": "ornithopter.control.analysis",
    "compare_designs": "ornithopter.control.analysis",
    "Robustness": "ornithopter.control.analysis",
    "robustness": "ornithopter.control.analysis",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ornithopter.control' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
