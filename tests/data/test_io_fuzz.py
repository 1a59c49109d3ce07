"""Fuzzing the readers: random and mutated files give a FlightLog or a LogError, nothing else."""

from __future__ import annotations

import tempfile
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import ornithopter as orn
from ornithopter.errors import LogError
from ornithopter.log import FlightLog

EXTS = ("csv", "parquet", "h5", "mat", "ulg")
_FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


def _read_or_log_error(path: Path, **kw) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            out = orn.read_log(path, **kw)
        except LogError:
            return
    assert isinstance(out, FlightLog)


def _valid_bytes(ext: str) -> bytes:
    t = np.arange(30) * 0.01
    log = FlightLog.from_arrays(t, {"q": np.sin(t), "acc_z": -9.8 + 0 * t,
                                    "lift": np.where(t > 0.1, 1.0, np.nan)},
                                units={"lift": "N"}, meta={"k": "v"})
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"f.{ext}"
        orn.write_log(log, p)
        return p.read_bytes()


_VALID = {ext: _valid_bytes(ext) for ext in ("csv", "parquet", "h5", "mat")}


@pytest.mark.parametrize("ext", EXTS)
@_FUZZ
@given(data=st.binary(max_size=2000))
def test_random_bytes(ext, data):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"r.{ext}"
        p.write_bytes(data)
        _read_or_log_error(p)


@pytest.mark.parametrize("ext", sorted(_VALID))
@_FUZZ
@given(st.data())
def test_mutated_valid_files(ext, data):
    buf = bytearray(_VALID[ext])
    kind = data.draw(st.sampled_from(["flip", "truncate", "insert", "zero"]))
    if kind == "truncate":
        buf = buf[: data.draw(st.integers(0, len(buf) - 1))]
    elif kind == "insert":
        at = data.draw(st.integers(0, len(buf)))
        buf[at:at] = data.draw(st.binary(min_size=1, max_size=16))
    else:
        for _ in range(data.draw(st.integers(1, 8))):
            i = data.draw(st.integers(0, len(buf) - 1))
            buf[i] = 0 if kind == "zero" else data.draw(st.integers(0, 255))
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"m.{ext}"
        p.write_bytes(bytes(buf))
        _read_or_log_error(p)


@_FUZZ
@given(text=st.text(alphabet=st.sampled_from(list("t,q0123456789.e-+[]nai; \n#\r")),
                    max_size=300))
def test_csv_like_text(text):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "c.csv"
        p.write_text(text)
        _read_or_log_error(p)
