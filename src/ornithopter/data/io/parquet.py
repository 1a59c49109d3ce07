"""Parquet flight logs (pyarrow): units, frames and meta in the schema metadata.

The file's schema metadata key ``ornithopter`` holds a JSON object
``{"format": 1, "units": {...}, "frames": {...}, "meta": {...}}``; each field also carries
its unit as field metadata ``unit`` so that other tools can find it. Foreign Parquet
files are read too: numeric columns become raw columns (non-numeric ones are skipped
with a :class:`~ornithopter.errors.LogWarning`), with units where the field metadata has
``unit``.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from ornithopter.data.io._raw import RawTable, atomic_write
from ornithopter.errors import LogError, LogWarning
from ornithopter.log import FlightLog, meta_to_json

__all__ = ["read_parquet", "write_parquet"]

_KEY = b"ornithopter"


def read_parquet(path: str | Path) -> RawTable:
    """Read a Parquet file into a :class:`RawTable`.

    Raises
    ------
    LogError
        If the file is missing, truncated or not Parquet.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    src = str(path)
    try:
        table = pq.read_table(path)
    except FileNotFoundError as exc:
        raise LogError(f"{src}: no such file") from exc
    except Exception as exc:  # pyarrow raises several types on corrupt input
        raise LogError(f"{src}: not a readable Parquet file ({type(exc).__name__}: {exc})") from exc
    schema = table.schema
    info: dict = {}
    md = schema.metadata or {}
    if _KEY in md:
        try:
            info = json.loads(md[_KEY].decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise LogError(f"{src}: corrupt 'ornithopter' schema metadata ({exc})") from exc
        if not isinstance(info, dict):
            raise LogError(f"{src}: corrupt 'ornithopter' schema metadata (not an object)")
    units: dict[str, str | None] = dict(info.get("units", {}) or {})
    columns: dict[str, np.ndarray] = {}
    skipped = []
    for fld in schema:
        name = fld.name
        if not (pa.types.is_floating(fld.type) or pa.types.is_integer(fld.type)
                or pa.types.is_boolean(fld.type)):
            skipped.append(name)
            continue
        col = table.column(name)
        try:
            arr = col.to_numpy(zero_copy_only=False)
        except Exception as exc:
            raise LogError(f"{src}: column {name!r} cannot be read ({exc})") from exc
        columns[name] = np.asarray(arr, dtype=np.float64)
        if name not in units and fld.metadata and b"unit" in fld.metadata:
            units[name] = fld.metadata[b"unit"].decode("utf-8", "replace")
    if skipped:
        warnings.warn(
            f"{src}: non-numeric columns skipped: {', '.join(skipped)}", LogWarning, stacklevel=3
        )
    frames = info.get("frames", {}) or {}
    meta = info.get("meta", {}) or {}
    if not isinstance(units, dict) or not isinstance(frames, dict) or not isinstance(meta, dict):
        raise LogError(f"{src}: corrupt 'ornithopter' schema metadata")
    time = "t" if "t" in columns else None
    return RawTable(src, columns, units, frames=frames, meta=meta, time=time)


def write_parquet(log: FlightLog, path: str | Path) -> Path:
    """Write ``log`` to a Parquet file atomically (float64 columns, zstd compression).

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
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = ["t", *log.channels]
    fields = [
        pa.field(n, pa.float64(), metadata={b"unit": log.units[n].encode("utf-8")})
        for n in names
    ]
    info = {
        "format": 1,
        "units": dict(log.units),
        "frames": {k: v for k, v in log.frames.items() if k != "t"},
        "meta": json.loads(meta_to_json(log.meta)),
    }
    schema = pa.schema(fields, metadata={_KEY: json.dumps(info, sort_keys=True).encode()})
    table = pa.table([pa.array(np.asarray(log[n])) for n in names], schema=schema)

    def writer(tmp: Path) -> None:
        pq.write_table(table, tmp, compression="zstd")

    return atomic_write(path, writer)
