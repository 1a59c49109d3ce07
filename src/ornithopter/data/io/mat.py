"""MATLAB .mat flight logs (scipy.io, format 5): a struct ``log`` with units and frames.

Layout written by :func:`write_mat`: one variable ``log``, a struct with fields
``format`` (1), ``t`` (N x 1 double), ``channels`` (a struct of N x 1 doubles, in order),
``names`` (a cell array of channel names, their order), ``units`` and ``frames`` (structs
of strings, one field per channel and ``t``) and ``meta`` (a JSON string). In MATLAB:
``s = load('f.mat'); plot(s.log.t, s.log.channels.q); s.log.units.q``.

Foreign .mat files are read too: every numeric vector (or N x k matrix, giving
``name[0]`` ..) among the top-level variables and inside structs (named ``a.b``)
becomes a raw column. MATLAB v7.3 files are HDF5 files and are read with the HDF5
reader.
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

__all__ = ["read_mat", "write_mat"]

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _as_str(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, np.ndarray):
        if value.size == 0:
            return ""
        if value.dtype.kind in "US":
            return "".join(str(x) for x in value.ravel())
    raise TypeError(f"expected a string, got {type(value).__name__}")


def _flatten(prefix: str, value: Any, out: list[tuple[str, np.ndarray]]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else k, v, out)
        return
    if isinstance(value, np.ndarray) and value.dtype.kind in "biuf" and value.ndim in (1, 2):
        arr = np.asarray(value, dtype=np.float64)
        if arr.ndim == 1:
            out.append((prefix, arr))
        elif 1 in arr.shape:
            out.append((prefix, arr.ravel()))
        else:
            for j in range(arr.shape[1]):
                out.append((f"{prefix}[{j}]", arr[:, j]))


def read_mat(path: str | Path, *, time: str | None = None) -> RawTable:
    """Read a MATLAB .mat file into a :class:`RawTable`.

    Parameters
    ----------
    path : path-like
        The file.
    time : str, optional
        Name of the time column, used to choose the row count (default ``t``).

    Raises
    ------
    LogError
        If the file is missing, truncated or not a .mat file.
    """
    import scipy.io

    src = existing_source(path)
    p = Path(path)
    with open(p, "rb") as fh:
        head = fh.read(1024)
    if _HDF5_SIGNATURE in head[:1024]:
        from ornithopter.data.io.hdf5 import read_hdf5

        return read_hdf5(p, time=time)
    try:
        data = scipy.io.loadmat(p, simplify_cells=True, mat_dtype=False)
    except Exception as exc:  # scipy raises ValueError, TypeError, OSError... on corruption
        raise LogError(f"{src}: not a readable .mat file ({type(exc).__name__}: {exc})") from exc
    data = {k: v for k, v in data.items() if not k.startswith("__")}
    log = data.get("log")
    if isinstance(log, dict) and "channels" in log and "t" in log and "format" in log:
        return _read_ours(src, log)
    found: list[tuple[str, np.ndarray]] = []
    for k, v in data.items():
        _flatten(k, v, found)
    if not found:
        raise LogError(f"{src}: no numeric vectors in the .mat file")
    lengths = Counter(a.shape[0] for _, a in found)
    by_name = dict(found)
    tname = time or "t"
    n = by_name[tname].shape[0] if tname in by_name else lengths.most_common(1)[0][0]
    skipped = [name for name, a in found if a.shape[0] != n]
    if skipped:
        warnings.warn(
            f"{src}: variables of another length than {n} skipped: {', '.join(skipped)}",
            LogWarning,
            stacklevel=3,
        )
    columns = {name: a for name, a in found if a.shape[0] == n}
    return RawTable(src, columns, {}, time="t" if "t" in columns else None)


def _read_ours(src: str, log: dict[str, Any]) -> RawTable:
    try:
        t = np.atleast_1d(np.asarray(log["t"], dtype=np.float64)).ravel()
        channels = log["channels"]
        if isinstance(channels, np.ndarray) and channels.size == 0:
            channels = {}
        names = log.get("names", [])
        if isinstance(names, str):
            names = [names]
        names = [_as_str(n) for n in np.atleast_1d(np.asarray(names, dtype=object)).tolist()]
        names = [n for n in names if n]
        if set(names) != set(channels):
            names = list(channels)
        columns = {"t": t}
        for name in names:
            columns[name] = np.atleast_1d(np.asarray(channels[name], dtype=np.float64)).ravel()
        units_s = log.get("units", {})
        frames_s = log.get("frames", {})
        units = {k: _as_str(v) for k, v in units_s.items()} if isinstance(units_s, dict) else {}
        frames = (
            {k: _as_str(v) for k, v in frames_s.items()} if isinstance(frames_s, dict) else {}
        )
        meta_text = _as_str(log.get("meta", "")) or "{}"
        meta = json.loads(meta_text)
        if not isinstance(meta, dict):
            raise TypeError("meta is not a JSON object")
    except LogError:
        raise
    except (TypeError, ValueError, KeyError, AttributeError) as exc:
        raise LogError(f"{src}: malformed 'log' struct ({type(exc).__name__}: {exc})") from exc
    frames.pop("t", None)
    return RawTable(src, columns, units, frames=frames, meta=meta, time="t")


def write_mat(log: FlightLog, path: str | Path) -> Path:
    """Write ``log`` to a MATLAB .mat (v5) file atomically (see the module docstring).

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
    import scipy.io

    names = list(log.channels)
    struct = {
        "format": 1,
        "t": np.asarray(log.t).reshape(-1, 1),
        "channels": {n: np.asarray(log[n]).reshape(-1, 1) for n in names},
        "names": np.array(names, dtype=object),
        "units": dict(log.units),
        "frames": dict(log.frames),
        "meta": meta_to_json(log.meta),
    }

    def writer(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            scipy.io.savemat(fh, {"log": struct}, format="5", do_compression=True,
                             oned_as="column", long_field_names=True)

    return atomic_write(path, writer)
