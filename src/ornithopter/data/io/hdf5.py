"""HDF5 flight logs (h5py): one dataset per channel, units and frames as attributes.

Layout written by :func:`write_hdf5`: datasets ``/t`` and ``/<channel>`` (float64, (N,)),
each with attributes ``unit`` and ``frame``; root attributes ``ornithopter_format = 1``
and ``meta`` (a JSON string). Foreign HDF5 files are read too: every numeric dataset of
one or two dimensions anywhere in the file becomes raw columns named by its path without
the leading ``/`` (``imu/gyro``), and a (N, k) dataset gives ``name[0]`` .. ``name[k-1]``;
a ``unit`` or ``units`` attribute is taken as the unit. Datasets whose length differs
from the time column's (``t`` or the most common length) are skipped with a
:class:`~ornithopter.errors.LogWarning`.
"""

from __future__ import annotations

import json
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from ornithopter.data.io._raw import RawTable, atomic_write, existing_source
from ornithopter.errors import LogError, LogWarning
from ornithopter.log import FlightLog, meta_to_json

__all__ = ["read_hdf5", "write_hdf5"]


def _attr_str(value: Any) -> str | None:
    if value is None:
        return None
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.size == 1:
        return _attr_str(value.reshape(()).item())
    return str(value)


def read_hdf5(path: str | Path, *, time: str | None = None) -> RawTable:
    """Read an HDF5 file into a :class:`RawTable`.

    Parameters
    ----------
    path : path-like
        The file.
    time : str, optional
        Name of the time column, used to choose the row count (default ``t``).

    Raises
    ------
    LogError
        If the file is missing, truncated or not HDF5.
    """
    import h5py

    src = existing_source(path)
    found: list[tuple[str, np.ndarray, str | None, str | None]] = []
    meta: dict[str, Any] = {}
    order: list[str] = []
    try:
        with h5py.File(path, "r") as fh:
            if "meta" in fh.attrs:
                text = _attr_str(fh.attrs["meta"])
                try:
                    meta = json.loads(text) if text else {}
                except json.JSONDecodeError as exc:
                    raise LogError(f"{src}: root attribute 'meta' is not JSON ({exc.msg})") from exc
                if not isinstance(meta, dict):
                    raise LogError(f"{src}: root attribute 'meta' is not a JSON object")

            if "channels" in fh.attrs:
                try:
                    order = list(json.loads(_attr_str(fh.attrs["channels"]) or "[]"))
                except (json.JSONDecodeError, TypeError) as exc:
                    raise LogError(f"{src}: root attribute 'channels' is not a JSON list") from exc

            def visit(name: str, obj: Any) -> None:
                if not isinstance(obj, h5py.Dataset) or obj.dtype.kind not in "biuf":
                    return
                if obj.ndim not in (1, 2):
                    return
                data = np.asarray(obj[()], dtype=np.float64)
                unit = _attr_str(obj.attrs.get("unit", obj.attrs.get("units")))
                frame = _attr_str(obj.attrs.get("frame"))
                if data.ndim == 1:
                    found.append((name, data, unit, frame))
                else:
                    for j in range(data.shape[1]):
                        found.append((f"{name}[{j}]", data[:, j], unit, frame))

            fh.visititems(visit)
    except LogError:
        raise
    except Exception as exc:  # h5py raises OSError, KeyError, ValueError... on corruption
        raise LogError(f"{src}: not a readable HDF5 file ({type(exc).__name__}: {exc})") from exc
    if not found:
        raise LogError(f"{src}: no numeric datasets in the HDF5 file")
    rank = {name: k for k, name in enumerate(order)}
    found.sort(key=lambda item: rank.get(item[0], len(rank)))
    lengths = {name: data.shape[0] for name, data, _, _ in found}
    tname = time or "t"
    n = lengths.get(tname, Counter(lengths.values()).most_common(1)[0][0])
    skipped = [name for name, m in lengths.items() if m != n]
    if skipped:
        warnings.warn(
            f"{src}: datasets of another length than {n} skipped: {', '.join(skipped)}",
            LogWarning,
            stacklevel=3,
        )
    columns = {name: data for name, data, _, _ in found if data.shape[0] == n}
    units = {name: unit for name, data, unit, _ in found if data.shape[0] == n}
    frames = {name: f for name, data, _, f in found if data.shape[0] == n and f is not None}
    return RawTable(src, columns, units, frames=frames, meta=meta,
                    time="t" if "t" in columns else None)


def write_hdf5(log: FlightLog, path: str | Path) -> Path:
    """Write ``log`` to an HDF5 file atomically (see the module docstring).

    Parameters
    ----------
    log : FlightLog
        The log; not modified.
    path : path-like
        Destination.

    Returns
    -------
    pathlib.Path
    """
    import h5py

    def writer(tmp: Path) -> None:
        with h5py.File(tmp, "w") as fh:
            fh.attrs["ornithopter_format"] = 1
            fh.attrs["meta"] = meta_to_json(log.meta)
            fh.attrs["channels"] = json.dumps(["t", *log.channels])
            for name in ["t", *log.channels]:
                ds = fh.create_dataset(name, data=np.asarray(log[name]), dtype="f8")
                ds.attrs["unit"] = log.units[name]
                ds.attrs["frame"] = log.frames[name]

    return atomic_write(path, writer)
