"""Flight-log readers and writers: CSV, Parquet, HDF5, MATLAB .mat, PX4 ULog (read).

``read_log(path)`` picks the reader by extension, maps the file's columns to channels
(directly, or through a column map for foreign logs), converts units to SI and axes to
FRD / NED, and validates the result (:func:`~ornithopter.data.io.validate.validate_log`).
``write_log(log, path)`` writes atomically (a temporary file in the same directory, then
``os.replace``). A log written and read back through any format is equal to the
original (data bit for bit, units, frames, meta).

=========================  ===========  ======
format                     extensions   write
=========================  ===========  ======
CSV (units in the header)  .csv .tsv    yes
Parquet                    .parquet     yes
HDF5                       .h5 .hdf5    yes
MATLAB (v5; v7.3 = HDF5)   .mat         yes
PX4 ULog                   .ulg         no
=========================  ===========  ======
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from ornithopter.data.io._raw import RawTable
from ornithopter.data.io.validate import MAX_RATE, validate_log
from ornithopter.errors import LogError
from ornithopter.log import CHANNELS, FlightLog, _check_name

__all__ = ["FORMATS", "RawTable", "read_log", "read_table", "validate_log", "write_log"]

#: extension -> format name
FORMATS: Mapping[str, str] = {
    ".csv": "csv",
    ".tsv": "csv",
    ".txt": "csv",
    ".parquet": "parquet",
    ".pq": "parquet",
    ".h5": "hdf5",
    ".hdf5": "hdf5",
    ".hdf": "hdf5",
    ".mat": "mat",
    ".ulg": "ulog",
}
_WRITABLE = ("csv", "parquet", "hdf5", "mat")


def _format_of(path: Path, fmt: str | None) -> str:
    if fmt is not None:
        if fmt not in set(FORMATS.values()):
            known = ", ".join(sorted(set(FORMATS.values())))
            raise LogError(f"unknown format {fmt!r}; known: {known}")
        return fmt
    ext = path.suffix.lower()
    if ext not in FORMATS:
        raise LogError(
            f"{path}: unknown log format {ext or '(no extension)'!r}; known extensions: "
            f"{', '.join(FORMATS)} (or pass format=)"
        )
    return FORMATS[ext]


def read_table(
    path: str | os.PathLike[str], *, format: str | None = None, time: str | None = None
) -> RawTable:
    """Read a file's columns without mapping them to channels.

    Parameters
    ----------
    path : path-like
        The file.
    format : str, optional
        Override the format chosen from the extension ("csv", "parquet", "hdf5", "mat",
        "ulog").
    time : str, optional
        Name of the time column; HDF5 and .mat files keep the datasets of its length.

    Returns
    -------
    RawTable
        The columns as float64 arrays with the units, frames and meta the file states.

    Raises
    ------
    LogError
        Missing, unreadable or corrupt file.
    """
    p = Path(path)
    fmt = _format_of(p, format)
    if not p.exists():
        raise LogError(f"{p}: no such file")
    if p.is_dir():
        raise LogError(f"{p}: is a directory, not a log file")
    if fmt == "csv":
        from ornithopter.data.io.csv import read_csv

        return read_csv(p)
    if fmt == "parquet":
        from ornithopter.data.io.parquet import read_parquet

        return read_parquet(p)
    if fmt == "hdf5":
        from ornithopter.data.io.hdf5 import read_hdf5

        return read_hdf5(p, time=time)
    if fmt == "mat":
        from ornithopter.data.io.mat import read_mat

        return read_mat(p, time=time)
    from ornithopter.data.io.ulog import read_ulog

    return read_ulog(p)


def _identity(raw: RawTable) -> FlightLog:
    """Columns named like channels, units from the file (SI assumed for standard ones)."""
    src = raw.source
    tname = raw.time or next((c for c in ("t", "time") if c in raw.columns), None)
    if tname is None:
        raise LogError(
            f"{src}: no time column 't' (columns: {', '.join(list(raw.columns)[:20])}); "
            "name it 't [s]' or read the file with a column map (columns=...)"
        )
    channels, units, frames = {}, {}, {}
    for name, values in raw.columns.items():
        if name == tname:
            continue
        try:
            _check_name(name)
        except LogError as exc:
            raise LogError(f"{src}: column {name!r}: {exc}; use a column map (columns=...) "
                           "for foreign column names") from None
        unit = raw.units.get(name)
        if unit is None:
            if name not in CHANNELS:
                raise LogError(
                    f"{src}: channel {name!r}: no unit in the file and not a standard channel; "
                    f"write it as '{name} [unit]' in the header or use a column map"
                )
            unit = CHANNELS[name].unit
        channels[name] = values
        units[name] = unit
        if name in raw.frames:
            frames[name] = raw.frames[name]
    units["t"] = raw.units.get(tname) or "s"
    try:
        return FlightLog(raw.columns[tname], channels, units=units, frames=frames,
                         meta=dict(raw.meta))
    except LogError as exc:
        raise LogError(f"{src}: {exc}") from None


def read_log(
    path: str | os.PathLike[str],
    *,
    columns: Any = None,
    format: str | None = None,
    required: Iterable[str] = (),
    validate: bool = True,
    check_degrees: bool = True,
    max_rate: float = MAX_RATE,
    max_jitter: float | None = None,
) -> FlightLog:
    """Read a flight log (CSV, Parquet, HDF5, .mat or PX4 .ulg) into a :class:`FlightLog`.

    Parameters
    ----------
    path : path-like
        The log file; the format follows the extension (see :data:`FORMATS`).
    columns : str, path, dict or ColumnMap, optional
        A column map for foreign logs (a TOML file, the name of a shipped map such as
        ``"crazyflie.toml"``, or the dict form); see
        :mod:`ornithopter.data.io.columns`. Without one, columns must be named like
        channels, with time ``t`` and units in the file (SI assumed for standard channels
        that state none). PX4 .ulg files are mapped by the ULog reader itself.
    format : str, optional
        Override the format chosen from the extension.
    required : iterable of str
        Channels that must be present.
    validate : bool
        Run :func:`validate_log` (default True).
    check_degrees, max_rate, max_jitter
        Passed to :func:`validate_log`.

    Returns
    -------
    FlightLog

    Raises
    ------
    LogError
        Naming the file (and channel, line, map key) on any problem.
    """
    p = Path(path)
    fmt = _format_of(p, format)
    if fmt == "ulog" and columns is None:
        from ornithopter.data.io.ulog import read_ulog_log

        log = read_ulog_log(p)
    else:
        if columns is not None:
            from ornithopter.data.io.columns import load_column_map

            cmap = load_column_map(columns)
            if fmt == "ulog" and not cmap.keep_unmapped:
                # read only the topics the map uses ("topic.field", "topic_k.field")
                from ornithopter.data.io.ulog import read_ulog, topics_of

                raw = read_ulog(p, topics=topics_of(cmap.source_columns()))
            else:
                raw = read_table(p, format=fmt, time=cmap.time.column)
            log = cmap.apply(raw)
        else:
            log = _identity(read_table(p, format=fmt))
    if validate:
        validate_log(log, source=str(p), required=required, check_degrees=check_degrees,
                     max_rate=max_rate, max_jitter=max_jitter)
    return log


def write_log(log: FlightLog, path: str | os.PathLike[str], *, format: str | None = None) -> Path:
    """Write a log atomically; the format follows the extension.

    Parameters
    ----------
    log : FlightLog
        The log (not modified).
    path : path-like
        Destination: .csv, .parquet, .h5/.hdf5 or .mat.
    format : str, optional
        Override the format chosen from the extension.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    if not isinstance(log, FlightLog):
        raise LogError(f"write_log expects a FlightLog, got {type(log).__name__}")
    p = Path(path)
    fmt = _format_of(p, format)
    if fmt not in _WRITABLE:
        raise LogError(f"{p}: cannot write {fmt} files; writable: {', '.join(_WRITABLE)}")
    if fmt == "csv":
        from ornithopter.data.io.csv import write_csv

        return write_csv(log, p)
    if fmt == "parquet":
        from ornithopter.data.io.parquet import write_parquet

        return write_parquet(log, p)
    if fmt == "hdf5":
        from ornithopter.data.io.hdf5 import write_hdf5

        return write_hdf5(log, p)
    from ornithopter.data.io.mat import write_mat

    return write_mat(log, p)
