"""Compile and cache the numba kernels once (``make warm``), so tests do not pay for it.

Each module that owns compiled kernels registers a ``warm()`` function in ``_WARMERS``
below; this script imports and calls each.
"""

from __future__ import annotations

import importlib
import sys
import time

_WARMERS: tuple[str, ...] = (
    "ornithopter.rotations",
    "ornithopter.sim",
    "ornithopter.sim.sensitivity",
    "ornithopter.multibody",
    "ornithopter.aero",
    "ornithopter.actuators",
    "ornithopter.sysid.oem",
    "ornithopter.estimation",
    "ornithopter.estimation.compatibility",
    "ornithopter.linear.periodic_trim",
    "ornithopter.linear.linearization",
)


def main() -> int:
    for name in _WARMERS:
        t0 = time.perf_counter()
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("ornithopter"):
                continue  # not built yet
            raise
        warm = getattr(module, "warm", None)
        if warm is not None:
            warm()
            print(f"warmed {name} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
