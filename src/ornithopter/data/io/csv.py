"""CSV flight logs: units in the header (``q [rad/s]``), frames and meta in ``#`` lines.

Layout written by :func:`write_csv`::

    # ornithopter flight log, format 1
    # frames = {"q": "body", ...}
    # meta = {"vehicle": "slowhawk2", ...}
    t [s],q [rad/s],acc_z [m/s^2],...
    0.0,0.01,-9.81,...

Values are written in their shortest round-trip decimal form (pyarrow's CSV writer),
so reading a written file gives back the same float64 bits; NaN ("not sampled") is written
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
    if b"\x00" in raw:
        raise LogError(f"{src}: binary data (NUL bytes) in a CSV file")
    ends_with_newline = raw.endswith((b"\n", b"\r"))
    frames: dict[str, str] = {}
    meta: dict[str, Any] = {}
    pos = 3 if raw.startswith(b"\xef\xbb\xbf") else 0  # UTF-8 byte-order mark
    lineno = 0
    header_line = None
    while pos < len(raw):
        nl = raw.find(b"\n", pos)
        stop = len(raw) if nl < 0 else nl
        try:
            line = raw[pos:stop].decode("utf-8").rstrip("\r")
        except UnicodeDecodeError as exc:
            raise LogError(
                f"{src}, line {lineno + 1}: not UTF-8 text ({exc.reason} at byte "
                f"{pos + exc.start})"
            ) from exc
        lineno += 1
        pos = stop + 1
        if line.startswith("#") or not line.strip():
            for key in ("frames", "meta"):
                prefix = f"# {key} = "
                if line.startswith(prefix):
                    try:
                        value = json.loads(line[len(prefix):])
                    except json.JSONDecodeError as exc:
                        raise LogError(
                            f"{src}, line {lineno}: bad JSON in '# {key}' ({exc.msg})"
                        ) from exc
                    if not isinstance(value, dict):
                        raise LogError(f"{src}, line {lineno}: '# {key}' must be a JSON object")
                    (frames if key == "frames" else meta).update(value)
            continue
        header_line = line
        break
    if header_line is None:
        raise LogError(f"{src}: no header line (empty CSV file)")
    delim = _detect_delimiter(header_line)
    try:
        header = next(_csv.reader([header_line], delimiter=delim))
    except _csv.Error as exc:
        raise LogError(f"{src}, line {lineno}: malformed header ({exc})") from exc
    names: list[str] = []
    units: dict[str, str | None] = {}
    for j, field in enumerate(header):
        name, unit = _split_header_field(field)
        if not name:
            raise LogError(f"{src}, line {lineno}: empty column name in column {j + 1}")
        if name in units:
            raise LogError(f"{src}, line {lineno}: duplicated column {name!r}")
        names.append(name)
        units[name] = unit
    first_data = lineno + 1  # 1-based line number of the first data line
    # trailing blank lines go; a trailing tab stays when it is the delimiter (empty field)
    body = raw[pos:].rstrip(b"\r\n \x0b\x0c" + (b"" if delim == "\t" else b"\t"))
    ncol = len(names)
    if body:
        k = body.rfind(b"\n")
        last = body[k + 1:].decode("utf-8", "replace")
        # without a final newline, a last line ending in a delimiter was cut after it
        cut = not ends_with_newline and last.rstrip().endswith(delim)
        if cut or not _line_ok(last, delim, ncol):
            last_no = first_data + body.count(b"\n")
            warnings.warn(
                f"{src}, line {last_no}: truncated last line dropped "
                f"({'no final newline, ' if not ends_with_newline else ''}"
                f"{len(last.split(delim))} of {ncol} fields: {last[:60]!r})",
                LogWarning,
                stacklevel=3,
            )
            body = body[:k].rstrip(b"\r\n") if k >= 0 else b""
    values = _parse_body(body, delim, ncol, src, first_data)
    columns = {name: values[:, j] for j, name in enumerate(names)}
    time = "t" if "t" in names else None
    return RawTable(src, columns, units, frames=frames, meta=meta, time=time)


def _to_float(field: str) -> float:
    s = field.strip()
    if len(s) >= 2 and s[0] == s[-1] == '"':  # a quoted number
        s = s[1:-1].strip()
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


def _parse_body(body: bytes, delim: str, ncol: int, src: str, first: int) -> np.ndarray:
    if not body:
        return np.empty((0, ncol))
    import pandas as pd

    n_lines = body.count(b"\n") + 1
    # pandas raises on a line with too many fields and pads a short one with NaN: with
    # no error and the exact total of delimiters, every line has exactly ncol fields
    counts_ok = body.count(delim.encode()) == (ncol - 1) * n_lines
    # pandas >= 3 parses floats exactly by default (and deprecates the option)
    exact = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
    if counts_ok:
        try:
            df = pd.read_csv(
                io.BytesIO(body),
                sep=delim,
                header=None,
                names=list(range(ncol)),
                dtype=np.float64,
                skip_blank_lines=False,
                na_values=[""],
                keep_default_na=False,
                engine="c",
                quoting=_csv.QUOTE_NONE,
                index_col=False,
                **exact,
            )
            out = df.to_numpy(dtype=np.float64)
            if out.shape == (n_lines, ncol):
                return out
        except (ValueError, pd.errors.ParserError, UnicodeDecodeError):
            pass
    # slow path: find and name the offending line and column
    lines = body.decode("utf-8", "replace").split("\n")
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
    import pyarrow as pa
    import pyarrow.csv as pacsv

    names = ["t", *log.channels]
    header = ",".join(f"{n} [{log.units[n]}]" for n in names)
    frames = {k: v for k, v in log.frames.items() if k != "t"}
    # NaN -> null -> empty field; pyarrow writes doubles in their shortest round-trip form
    table = pa.table({f"c{j}": pa.array(np.asarray(log[n]), from_pandas=True)
                      for j, n in enumerate(names)})

    def writer(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            head = [_MAGIC, "# frames = " + json.dumps(frames, sort_keys=True),
                    "# meta = " + meta_to_json(log.meta), header]
            fh.write(("\n".join(head) + "\n").encode("utf-8"))
            if len(log):
                pacsv.write_csv(table, fh, pacsv.WriteOptions(include_header=False,
                                                              quoting_style="none"))

    return atomic_write(path, writer)
