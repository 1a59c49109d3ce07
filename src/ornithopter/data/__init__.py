"""Flight-data processing: log I/O, validation, signals, spectra, strokes, ensembles.

Every public name is imported lazily from its submodule on first use, so that
``import ornithopter.data`` is cheap and a submodule that is missing (or not built yet)
does not break the others.

Examples
--------
>>> import ornithopter as orn
>>> log = orn.read_log("flight.csv")                          # doctest: +SKIP
>>> log = orn.read_log("cf.csv", columns="crazyflie.toml")    # doctest: +SKIP
>>> strokes = orn.data.detect_strokes(log)                    # doctest: +SKIP
"""

from __future__ import annotations

import importlib
from typing import Any

# public name -> submodule (relative to ornithopter.data) that defines it
_EXPORTS: dict[str, str] = {
    # log I/O (data/io)
    "read_log": "io",
    "write_log": "io",
    "read_table": "io",
    "validate_log": "io.validate",
    "ColumnMap": "io.columns",
    "load_column_map": "io.columns",
    "column_map_path": "io.columns",
    # flight-log container (re-exported for convenience)
    "FlightLog": "ornithopter.log",
    "CHANNELS": "ornithopter.log",
    "UNITS": "ornithopter.log",
    # stroke detection
    "detect_strokes": "strokes",
    "StrokeTable": "strokes",
}

# submodules searched (via their ``__all__``) for names not listed above
_SUBMODULES = ("io", "signal", "spectra", "strokes", "ensemble", "fourier")


def _import(sub: str) -> Any:
    name = sub if sub.startswith("ornithopter.") else f"ornithopter.data.{sub}"
    return importlib.import_module(name)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(_import(_EXPORTS[name]), name)
    if name in _SUBMODULES:
        return _import(name)
    if not name.startswith("_"):
        for sub in _SUBMODULES:
            try:
                module = _import(sub)
            except ModuleNotFoundError as exc:
                if exc.name and exc.name.startswith("ornithopter.data"):
                    continue  # that submodule does not exist (yet)
                raise
            if name in getattr(module, "__all__", ()):
                return getattr(module, name)
    raise AttributeError(f"module 'ornithopter.data' has no attribute {name!r}")


def __dir__() -> list[str]:
    names = set(_EXPORTS) | set(_SUBMODULES)
    for sub in _SUBMODULES:
        try:
            names.update(getattr(_import(sub), "__all__", ()))
        except ModuleNotFoundError:
            continue
    return sorted(names)
