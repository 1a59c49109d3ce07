"""Shared helpers of the benchmark scripts: timing, result records, machine description.

Convention (every ``benchmarks/bench_<area>.py``): ``run() -> dict`` returning
``{"name": str, "results": [{"case", "value", "unit", "peer", "ratio", "target"}],
"notes": str}``; ratio = ours / peer (lower is better) where a peer exists.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from importlib import metadata
from typing import Any

__all__ = ["best_of", "best_time", "machine", "result", "versions"]

#: Packages whose versions are recorded next to the figures.
PACKAGES = ("numpy", "scipy", "numba", "mujoco", "sympy", "control", "pandas", "pyarrow",
            "h5py", "ahrs", "dask")


def best_time(fn: Callable[[], object], *, repeat: int = 5, number: int = 1,
              max_seconds: float = 20.0) -> float:
    """Best wall time [s] of one call of ``fn`` over ``repeat`` rounds of ``number`` calls.

    Taking the best of several rounds filters out the interference of other processes on
    a shared machine (the minimum is the least disturbed estimate). Stops early once
    ``max_seconds`` have been spent (after at least one round).
    """
    best = float("inf")
    t_start = time.perf_counter()
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
        if time.perf_counter() - t_start > max_seconds:
            break
    return best


def best_of(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    """Best wall time [s] of ``repeat`` calls of ``fn`` (no time cap) and the last result.

    For benchmarks that need what they timed (a trim, a monodromy) as well as the time.
    """
    best = float("inf")
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def result(case: str, value: float, unit: str, *, peer: str | None = None,
           ratio: float | None = None, target: str = "") -> dict:
    """One row of a benchmark's ``results`` list."""
    return {"case": case, "value": float(value), "unit": unit, "peer": peer,
            "ratio": None if ratio is None else float(ratio), "target": target}


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict:
    """CPU model, logical cores, OS and the load average when called."""
    try:
        load = os.getloadavg()
    except OSError:
        load = (float("nan"),) * 3
    return {"cpu": _cpu_model(), "cores": os.cpu_count(), "os": platform.platform(),
            "load_average": [round(x, 2) for x in load]}


def versions() -> dict:
    """Python and the numerical packages' versions (absent ones are omitted)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out
