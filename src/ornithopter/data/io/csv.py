"""CSV flight logs: units in the header (``q [rad/s]``), frames and meta in ``#`` lines.

Layout written by :func:`write_csv`::

    # ornithopter flight log, format 1
    # frames = {"q": "body", ...}
    # meta = {"vehicle": "slowhawk2", ...}
    t [s],q [rad/s],acc_z [m/s^2],...
    0.0,0.01,-9.81,...

Values are written with Python's shortest round-trip representation (``repr``), so
reading a written file gives back the same float64 bits; NaN ("not sampled") is written
as an empty field. The reader accepts foreign CSV files too: any delimiter among ``,``
``;`` tab, header fields with or without ``[unit]``, leading ``#`` comment lines, and
a truncated last line (a logger that lost power: too few fields, a field that is not a
number, or no final newline after a trailing delimiter), which is dropped with a
:class:`~ornithopter.errors.LogWarning`; trailing NUL bytes (unwritten SD-card blocks)
are ignored. A number cut short without a final newline (``1.23`` of ``1.234``) cannot
be told from a complete one and is kept.
"""

from __future__ import annotations

import csv as _csv
import io
import json
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from ornithopter.data.io._raw import RawTable, atomic_write
from ornithopter.errors import LogError, LogWarning
from ornithopter.log import FlightLog, meta_to_json

__all__ = ["read_csv", "write_csv"]

_HEADER_RE = re.compile(r"^\s*(.*?)\s*\[([^\[\]]*)\]\s*$")
_MAGIC = "# ornithopter flight log, format 1"


def _split_header_field(field: str) -> tuple[str, str | None]:
    m = _HEADER_RE.match(field)
    if m:
        return m.group(1), m.group(2).strip()
    return field.strip(), None


def _detect_delimiter(header: str) -> str:
    for delim in (",", "\t", ";"):
        if delim in header:
            return delim
    return ","


def read_csv(path: str | Path) -> RawTable:
    """Read a CSV file into a :class:`RawTable`.

    Parameters
    ----------
    path : path-like
        The file.

    Returns
    -------
    RawTable

    Raises
    ------
    LogError
        On an unreadable or malformed file (names the file, line and column).
    """
    path = Path(path)
    src = str(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise LogError(f"{src}: cannot read ({exc.strerror or exc})") from exc
    raw = raw.rstrip(b"\x00")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LogError(
            f"{src}: not a text (UTF-8) CSV file ({exc.reason} at byte {exc.start})"
        ) from exc
    if "\x00" in text:
        raise LogError(f"{src}: binary data (NUL bytes) in a CSV file")
    lines = text.splitlines()
    ends_with_newline = text.endswith(("\n", "\r"))
    frames: dict[str, str] = {}
    meta: dict[str, Any] = {}
    i = 0
    while i < len(lines) and (lines[i].startswith("#") or not lines[i].strip()):
        line = lines[i]
        for key in ("frames", "meta"):
            prefix = f"# {key} = "
            if line.startswith(prefix):
                try:
                    value = json.loads(line[len(prefix):])
                except json.JSONDecodeError as exc:
                    raise LogError(
                        f"{src}, line {i + 1}: bad JSON in '# {key}' ({exc.msg})"
                    ) from exc
                if not isinstance(value, dict):
                    raise LogError(f"{src}, line {i + 1}: '# {key}' must be a JSON object")
                (frames if key == "frames" else meta).update(value)
        i += 1
    if i >= len(lines):
        raise LogError(f"{src}: no header line (empty CSV file)")
    header_line = lines[i]
    delim = _detect_delimiter(header_line)
    try:
        header = next(_csv.reader([header_line], delimiter=delim))
    except _csv.Error as exc:
        raise LogError(f"{src}, line {i + 1}: malformed header ({exc})") from exc
    names: list[str] = []
    units: dict[str, str | None] = {}
    for j, field in enumerate(header):
        name, unit = _split_header_field(field)
        if not name:
            raise LogError(f"{src}, line {i + 1}: empty column name in column {j + 1}")
        if name in units:
            raise LogError(f"{src}, line {i + 1}: duplicated column {name!r}")
        names.append(name)
        units[name] = unit
    data_lines = lines[i + 1:]
    first_data = i + 2  # 1-based line number of data_lines[0]
    while data_lines and not data_lines[-1].strip():
        data_lines.pop()
    ncol = len(names)
    if data_lines:
        last = data_lines[-1]
        # without a final newline, a last line ending in a delimiter was cut after it
        cut = not ends_with_newline and last.rstrip().endswith(delim)
        if cut or not _line_ok(last, delim, ncol):
            warnings.warn(
                f"{src}, line {first_data + len(data_lines) - 1}: truncated last line dropped "
                f"({'no final newline, ' if not ends_with_newline else ''}"
                f"{len(last.split(delim))} of {ncol} fields: {last[:60]!r})",
                LogWarning,
                stacklevel=3,
            )
            data_lines.pop()
    values = _parse_rows(data_lines, delim, ncol, src, first_data)
    columns = {name: values[:, j] for j, name in enumerate(names)}
    time = "t" if "t" in names else None
    return RawTable(src, columns, units, frames=frames, meta=meta, time=time)


def _to_float(field: str) -> float:
    s = field.strip()
    return float("nan") if s == "" else float(s)


def _line_ok(line: str, delim: str, ncol: int) -> bool:
    fields = line.split(delim)
    if len(fields) != ncol:
        return False
    try:
        for f in fields:
            _to_float(f)
    except ValueError:
        return False
    return True


def _parse_rows(lines: list[str], delim: str, ncol: int, src: str, first: int) -> np.ndarray:
    if not lines:
        return np.empty((0, ncol))
    import pandas as pd

    # pandas >= 3 parses floats exactly by default (and deprecates the option)
    exact = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
    counts = np.fromiter((line.count(delim) for line in lines), dtype=np.int64, count=len(lines))
    try:
        if (counts != ncol - 1).any():
            raise ValueError("field count")
        df = pd.read_csv(
            io.StringIO("\n".join(lines)),
            sep=delim,
            header=None,
            names=list(range(ncol)),
            dtype=np.float64,
            **exact,
            skip_blank_lines=False,
            na_values=[""],
            keep_default_na=False,
            engine="c",
            quoting=_csv.QUOTE_NONE,
            index_col=False,
        )
        out = df.to_numpy(dtype=np.float64)
        if out.shape != (len(lines), ncol):
            raise ValueError("shape")
        return out
    except (ValueError, pd.errors.ParserError):
        pass
    # slow path: find and name the offending line and column
    out = np.empty((len(lines), ncol))
    for k, line in enumerate(lines):
        fields = line.split(delim)
        if len(fields) != ncol:
            raise LogError(
                f"{src}, line {first + k}: {len(fields)} fields, the header has {ncol}"
            )
        for j, f in enumerate(fields):
            try:
                out[k, j] = _to_float(f)
            except ValueError:
                raise LogError(
                    f"{src}, line {first + k}, column {j + 1}: not a number: {f[:40]!r}"
                ) from None
    return out


def _fmt(x: float) -> str:
    return "" if x != x else repr(x)


def write_csv(log: FlightLog, path: str | Path) -> Path:
    """Write ``log`` to a CSV file atomically (see the module docstring for the layout).

    Parameters
    ----------
    log : FlightLog
        The log; not modified.
    path : path-like
        Destination (replaced atomically).

    Returns
    -------
    pathlib.Path
    """
    names = ["t", *log.channels]
    header = ",".join(f"{n} [{log.units[n]}]" for n in names)
    frames = {k: v for k, v in log.frames.items() if k != "t"}
    data = np.column_stack([log[n] for n in names])

    def writer(tmp: Path) -> None:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(_MAGIC + "\n")
            fh.write("# frames = " + json.dumps(frames, sort_keys=True) + "\n")
            fh.write("# meta = " + meta_to_json(log.meta) + "\n")
            fh.write(header + "\n")
            for row in data.tolist():
                fh.write(",".join(map(_fmt, row)) + "\n")

    return atomic_write(path, writer)
