"""API hygiene of the log modules: every public parameter is documented (numpydoc),
options are keyword-only where the design says so, and misspelled keywords raise."""

from __future__ import annotations

import inspect
import re

import pytest

import ornithopter as orn
from ornithopter.data.io import read_log, read_table, write_log
from ornithopter.data.io.columns import axes_matrix, load_column_map
from ornithopter.data.io.ulog import read_ulog
from ornithopter.data.io.validate import sample_jitter, validate_log
from ornithopter.log import FlightLog, convert_to_si, parse_unit

PUBLIC = [
    read_log, write_log, read_table, validate_log, sample_jitter, load_column_map, axes_matrix,
    read_ulog, parse_unit, convert_to_si, FlightLog, FlightLog.from_arrays,
    FlightLog.from_pandas, FlightLog.resample, FlightLog.with_channels, FlightLog.merge,
]


def _params_section(doc: str) -> str:
    m = re.search(r"Parameters\n\s*-+\n(.*?)(\n\s*(Returns|Raises|Notes|Examples)\n\s*-+|\Z)",
                  doc, re.S)
    return m.group(1) if m else ""


@pytest.mark.parametrize("fn", PUBLIC, ids=lambda f: f.__qualname__)
def test_every_parameter_is_documented(fn):
    target = fn.__init__ if inspect.isclass(fn) else fn
    doc = inspect.getdoc(fn) or ""
    section = _params_section(doc)
    for name, par in inspect.signature(target).parameters.items():
        if name in ("self", "cls") or par.kind is par.VAR_KEYWORD:
            continue
        name = name.lstrip("*")
        assert re.search(rf"(^|[\s,*]){re.escape(name)}\b", section, re.M), (
            f"{fn.__qualname__}: parameter {name!r} is not documented"
        )


def test_options_are_keyword_only_and_misspellings_raise(tmp_path):
    sig = inspect.signature(read_log)
    assert all(p.kind is p.KEYWORD_ONLY for n, p in sig.parameters.items() if n != "path")
    log = FlightLog.from_arrays([0.0, 1.0], {"q": [0.0, 1.0]})
    orn.write_log(log, tmp_path / "f.csv")
    with pytest.raises(TypeError):
        orn.read_log(tmp_path / "f.csv", column="x.toml")
    with pytest.raises(TypeError):
        orn.write_log(log, tmp_path / "g.csv", fmt="csv")
    with pytest.raises(TypeError):
        orn.data.validate_log(log, max_jiter=0.1)
