"""Workflow API hygiene: exports resolve, are documented, options are keyword-only."""

from __future__ import annotations

import inspect

import pytest

import ornithopter.sysid.workflows as wf


@pytest.mark.parametrize("name", wf.__all__)
def test_export_documented(name):
    obj = getattr(wf, name)
    assert inspect.getdoc(obj), name


@pytest.mark.parametrize("name", ["identify_drive", "identify_servo", "identify_tail",
                                  "identify_wing", "wing_loads", "wind_tunnel_sweep"])
def test_options_keyword_only_and_documented(name):
    fn = getattr(wf, name)
    sig = inspect.signature(fn)
    doc = inspect.getdoc(fn)
    positional = [p for p in sig.parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    assert len(positional) <= 2
    for p in sig.parameters.values():
        assert p.name in doc, (name, p.name)
