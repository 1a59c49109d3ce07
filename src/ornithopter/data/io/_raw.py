"""The intermediate table every reader returns, and the atomic-write helper.

Readers turn a file into a :class:`RawTable` (its columns as float64 arrays with the
units, frames and metadata the file states, or None where it states none); a column map
(or the identity map) then turns the raw table into a :class:`~ornithopter.log.FlightLog`.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ornithopter.errors import LogError

__all__ = ["RawTable", "atomic_write", "existing_source"]


@dataclass(frozen=True)
class RawTable:
    """Columns read from a file, before mapping to channels.

    Parameters
    ----------
    source : str
        The file the table came from (for error messages).
    columns : mapping of str to numpy.ndarray
        Column name -> float64 values (N,), all of one length, in file order.
    units : mapping of str to str or None
        Unit the file states for each column (None where it states none).
    frames : mapping of str to str
        Frame the file states for a column (only where it states one).
    meta : mapping
        File-level metadata (JSON-compatible).
    time : str or None
        The name of the column the file marks as time, when it marks one.
    """

    source: str
    columns: Mapping[str, np.ndarray]
    units: Mapping[str, str | None] = field(default_factory=dict)
    frames: Mapping[str, str] = field(default_factory=dict)
    meta: Mapping[str, Any] = field(default_factory=dict)
    time: str | None = None

    def __post_init__(self) -> None:
        cols = {}
        n = None
        for name, values in self.columns.items():
            arr = np.asarray(values, dtype=np.float64)
            if arr.ndim != 1:
                raise LogError(f"{self.source}: column {name!r} is not 1-D (shape {arr.shape})")
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise LogError(
                    f"{self.source}: column {name!r} has {arr.shape[0]} rows, expected {n}"
                )
            arr = np.array(arr, copy=True)
            arr.setflags(write=False)
            cols[name] = arr
        object.__setattr__(self, "columns", MappingProxyType(cols))
        object.__setattr__(
            self, "units", MappingProxyType({k: self.units.get(k) for k in cols})
        )
        object.__setattr__(self, "frames", MappingProxyType(dict(self.frames)))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    @property
    def n_rows(self) -> int:
        """Number of rows."""
        return next(iter(self.columns.values())).shape[0] if self.columns else 0


@contextlib.contextmanager
def _temp_beside(path: Path) -> Iterator[Path]:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def atomic_write(path: str | os.PathLike[str], writer: Callable[[Path], None]) -> Path:
    """Write a file atomically: ``writer(tmp)`` fills a temporary file in the same
    directory, which then replaces ``path`` with :func:`os.replace` (atomic on POSIX and
    Windows). On any failure the temporary file is removed and ``path`` is untouched.

    Parameters
    ----------
    path : path-like
        Destination.
    writer : callable
        Called with the temporary path; must write the whole file there.

    Returns
    -------
    pathlib.Path
        The destination.
    """
    dest = Path(path)
    if not dest.parent.exists():
        raise LogError(f"{dest}: directory {dest.parent} does not exist")
    with _temp_beside(dest) as tmp:
        writer(tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, dest)
    return dest


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """:func:`atomic_write` of a UTF-8 text file.

    Parameters
    ----------
    path : path-like
        Destination.
    text : str
        The whole content.

    Returns
    -------
    pathlib.Path
        The destination.
    """
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))


def existing_source(path: str | os.PathLike[str]) -> str:
    """``str(path)`` of a file that exists (the readers' name for it in messages).

    Raises
    ------
    LogError
        If there is no such file.
    """
    src = str(path)
    if not Path(path).exists():
        raise LogError(f"{src}: no such file")
    return src
