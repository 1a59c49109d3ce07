"""Batch runs on Dask: Monte Carlo simulation, stability sweeps, many-log identification.

Every item is seeded from one master seed (NumPy ``SeedSequence`` spawning), runs on a Dask
cluster (a loopback ``LocalCluster`` by default, or an existing scheduler), and writes its
row to Parquet as it completes; a rerun skips the finished items (see
:mod:`ornithopter.batch._core` for the on-disk layout).

Examples
--------
>>> import ornithopter as orn
>>> plan = orn.batch.sweep_plan(airspeeds=[6.0, 8.0])             # doctest: +SKIP
>>> res = orn.batch.run_batch(plan, out="results/sweep")          # doctest: +SKIP
>>> res.table[["param_airspeed", "spectral_radius"]]              # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> submodule (relative to ornithopter.batch) that defines it
_EXPORTS: dict[str, str] = {
    "BatchItem": "_core",
    "BatchPlan": "_core",
    "BatchResult": "_core",
    "item_seed": "_core",
    "make_plan": "_core",
    "read_results": "_core",
    "run_batch": "_core",
    "Dispersion": "items",
    "montecarlo_plan": "items",
    "sweep_plan": "items",
    "identify_plan": "items",
    "montecarlo_item": "items",
    "sweep_item": "items",
    "identify_item": "items",
    "montecarlo": "items",
    "sweep": "items",
    "identify": "items",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f"ornithopter.batch.{_EXPORTS[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ornithopter.batch' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
