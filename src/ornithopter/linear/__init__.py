"""Linear models: LTI and linear time-periodic (LTP) models, Floquet analysis, averaged and
harmonic-balance models, modes, controllability and observability (SPEC §7).

Names are imported lazily. ``trim`` and ``linearize`` (periodic trim and LTP linearization of
the nonlinear flight model) live in ``ornithopter.linear.periodic_trim`` and
``ornithopter.linear.linearization``; everything else here works on matrices and on callables
``A(t)``, ``B(t)`` and does not need the flight model.

Examples
--------
>>> import numpy as np
>>> from ornithopter.linear import floquet_multipliers
>>> mu = floquet_multipliers(lambda t: np.array([[-1.0]]), 2.0, 10)
>>> bool(np.isclose(mu[0], np.exp(-2.0)))
True
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> module that defines it
_EXPORTS: dict[str, str] = {
    "LTPModel": "ornithopter.linear.ltp",
    "LinearModel": "ornithopter.linear.ltp",
    "Mode": "ornithopter.linear.modal",
    "modes": "ornithopter.linear.modal",
    "FloquetResult": "ornithopter.linear.floquet_analysis",
    "FloquetLyapunov": "ornithopter.linear.floquet_analysis",
    "NeutralMultiplier": "ornithopter.linear.floquet_analysis",
    "floquet": "ornithopter.linear.floquet_analysis",
    "floquet_multipliers": "ornithopter.linear.floquet_analysis",
    "monodromy": "ornithopter.linear.floquet_analysis",
    "transition_matrix": "ornithopter.linear.floquet_analysis",
    "floquet_lyapunov": "ornithopter.linear.floquet_analysis",
    "ExponentComparison": "ornithopter.linear.floquet_analysis",
    "compare_with_averaged": "ornithopter.linear.floquet_analysis",
    "expm_batch": "ornithopter.linear.floquet_analysis",
    "propagators": "ornithopter.linear.floquet_analysis",
    "HarmonicModel": "ornithopter.linear.harmonic",
    "harmonic_state_space": "ornithopter.linear.harmonic",
    "PeriodicDiscreteSystem": "ornithopter.linear.lifting",
    "discretize": "ornithopter.linear.lifting",
    "RankResult": "ornithopter.linear.controllability_observability",
    "controllability": "ornithopter.linear.controllability_observability",
    "observability": "ornithopter.linear.controllability_observability",
    "gramian": "ornithopter.linear.controllability_observability",
    "periodic_controllability": "ornithopter.linear.controllability_observability",
    "periodic_observability": "ornithopter.linear.controllability_observability",
    # built with the flight model (other modules of this package)
    "trim": "ornithopter.linear.periodic_trim",
    "PeriodicTrim": "ornithopter.linear.periodic_trim",
    "linearize": "ornithopter.linear.linearization",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        # cache the function on the package (the defining modules are not named like
        # the functions, so importing them never rebinds these names to modules)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ornithopter.linear' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
