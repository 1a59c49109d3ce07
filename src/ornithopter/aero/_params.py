"""Validation of the free-form ``params`` of surfaces, actuators and sensors.

Every problem raises :class:`~ornithopter.errors.VehicleError` naming the vehicle file and
the field (e.g. ``surfaces[1].chord_root``); unknown keys are errors, so that a misspelt
parameter is never silently replaced by its default.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ornithopter.errors import VehicleError

_REQUIRED = object()


class ParamReader:
    """Read typed values from one attachment's ``params`` and reject what is left over."""

    def __init__(self, params: Mapping[str, Any], *, file: str | None, prefix: str):
        self._p = dict(params)
        self._used: set[str] = set()
        self.file = file or None
        self.prefix = prefix

    def fail(self, key: str, message: str) -> VehicleError:
        return VehicleError(message, file=self.file, field=f"{self.prefix}.{key}")

    def has(self, key: str) -> bool:
        return key in self._p

    def _get(self, key: str, default: Any) -> Any:
        self._used.add(key)
        if key in self._p:
            return self._p[key]
        if default is _REQUIRED:
            raise self.fail(key, "missing required parameter")
        return default

    def float(self, key: str, default: Any = _REQUIRED, *, lo: float | None = None,
              hi: float | None = None, lo_open: bool = False) -> float:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(key, f"must be finite, got {value}")
        if lo is not None and (value < lo or (lo_open and value == lo)):
            raise self.fail(key, f"must be {'>' if lo_open else '>='} {lo}, got {value}")
        if hi is not None and value > hi:
            raise self.fail(key, f"must be <= {hi}, got {value}")
        return value

    def int(self, key: str, default: Any = _REQUIRED, *, lo: int | None = None) -> int:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {value!r}")
        if lo is not None and value < lo:
            raise self.fail(key, f"must be >= {lo}, got {value}")
        return int(value)

    def bool(self, key: str, default: Any = _REQUIRED) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, f"must be true or false, got {value!r}")
        return value

    def str(self, key: str, default: Any = _REQUIRED, *, choices: tuple[str, ...] = ()) -> str:
        value = self._get(key, default)
        if not isinstance(value, str):
            raise self.fail(key, f"must be a string, got {value!r}")
        if choices and value not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)}; got {value!r}")
        return value

    def array(self, key: str, shape: tuple[int, ...], default: Any = _REQUIRED) -> np.ndarray:
        value = self._get(key, default)
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise self.fail(key, f"must be numbers of shape {shape}, got {value!r}") from None
        if arr.shape != shape:
            raise self.fail(key, f"must have shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise self.fail(key, "must be finite")
        return arr

    def unit(self, key: str, default: Any = _REQUIRED) -> np.ndarray:
        v = self.array(key, (3,), default)
        n = np.linalg.norm(v)
        if n < 1e-12:
            raise self.fail(key, "must be a non-zero direction")
        return v / n

    def table(self, key: str, default: Any = _REQUIRED) -> Mapping[str, Any]:
        value = self._get(key, default)
        if not isinstance(value, Mapping):
            raise self.fail(key, f"must be a table, got {value!r}")
        return value

    def finish(self) -> None:
        """Raise on any parameter that was not read (unknown or misspelt)."""
        left = sorted(set(self._p) - self._used)
        if left:
            raise self.fail(left[0], f"unknown parameter {left[0]!r}")
