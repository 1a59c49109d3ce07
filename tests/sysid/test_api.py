"""API hygiene (python-control style): every public parameter is documented."""

from __future__ import annotations

import inspect

import pytest

import ornithopter.data.fourier as fourier
import ornithopter.sim.inputs as inputs
import ornithopter.sysid as sysid
import ornithopter.sysid.frequency as frequency

PUBLIC = [
    *(getattr(sysid, n) for n in sysid.__all__ if n != "frequency"),
    *(getattr(frequency, n) for n in frequency.__all__),
    *(getattr(fourier, n) for n in fourier.__all__),
    *(getattr(inputs, n) for n in inputs.__all__),
]


@pytest.mark.parametrize("obj", PUBLIC, ids=lambda o: getattr(o, "__name__", str(o)))
def test_every_parameter_is_documented(obj):
    doc = inspect.getdoc(obj) or ""
    assert doc, f"{obj} has no docstring"
    if inspect.isclass(obj):
        return  # dataclasses document their attributes
    for name in inspect.signature(obj).parameters:
        if name in ("self",):
            continue
        assert f"{name} :" in doc or f", {name}" in doc or f"{name}," in doc, (
            f"{obj.__name__}: parameter {name!r} is not documented"
        )


def test_keyword_options_are_keyword_only():
    for fn in (sysid.lesq, sysid.stepwise, sysid.output_error, fourier.czt_spectrum):
        kinds = [p.kind for p in inspect.signature(fn).parameters.values()]
        assert inspect.Parameter.KEYWORD_ONLY in kinds
