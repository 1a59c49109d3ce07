"""System identification: equation error, model structure, output error, frequency domain.

Klein & Morelli, *Aircraft System Identification* (AIAA 2006), chapters 5-7, applied as in
Grauer & Hubbard (2013). Public names are imported lazily.

- :func:`lesq` — least squares with white and coloured-residual standard errors;
  :func:`format_table`, :func:`fit_statistics`, :func:`residual_diagnostics`.
- :func:`stepwise`, :func:`orthogonal_functions` — model structure by partial F and PSE;
  :func:`polynomial_candidates`, :func:`harmonic_candidates`.
- :func:`output_error` — maximum likelihood with Cramér–Rao bounds for any model with a
  ``simulate(theta, manoeuvre, x0)`` method (:class:`LinearStateSpaceModel`,
  :class:`NonlinearStateSpaceModel`), on one or several :class:`Manoeuvre` records.
- :mod:`ornithopter.sysid.frequency` — equation error and output error on Fourier
  transforms at chosen frequencies.

Examples
--------
>>> import numpy as np
>>> from ornithopter.sysid import lesq
>>> rng = np.random.default_rng(0)
>>> alpha = rng.uniform(-0.2, 0.2, 500)
>>> X = np.column_stack([np.ones(500), alpha])
>>> fit = lesq(X, 0.3 + 5.0 * alpha + 0.01 * rng.standard_normal(500), names=["CL0", "CLa"])
>>> bool(abs(fit.theta[1] - 5.0) < 4 * fit.std_err_corrected[1])
True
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
