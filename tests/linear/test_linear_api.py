"""API hygiene of ornithopter.linear and ornithopter.control (python-control style): every
public name resolves, every public function documents each of its parameters, options
are keyword-only, and a misspelled keyword raises."""

import inspect
import re

import pytest

import ornithopter as orn
import ornithopter.control as ctl
import ornithopter.linear as lin

_FLIGHT_MODEL = {"trim", "PeriodicTrim", "linearize"}  # built by the flight-model work


def _documented(doc):
    """Names listed in the numpydoc Parameters section ("a, b : type" or "a")."""
    m = re.search(r"Parameters\n-+\n(.*?)(\n\n[A-Z][a-z]+\n-+\n|\Z)", doc, re.S)
    if not m:
        return set()
    names = set()
    for line in m.group(1).splitlines():
        if line and not line.startswith(" "):
            head = line.split(" : ")[0]
            names.update(x.strip().lstrip("*") for x in head.split(","))
    return names


def _public(pkg):
    for name in pkg.__all__:
        if pkg is lin and name in _FLIGHT_MODEL:
            continue
        yield name, getattr(pkg, name)


@pytest.mark.parametrize("pkg", [lin, ctl], ids=["linear", "control"])
def test_every_parameter_is_documented(pkg):
    missing = []
    for name, obj in _public(pkg):
        if inspect.isclass(obj) or not callable(obj):
            continue
        doc = inspect.getdoc(obj) or ""
        assert doc, f"{name} has no docstring"
        documented = _documented(doc)
        for p in inspect.signature(obj).parameters:
            if p in ("self", "kwargs", "args"):
                continue
            if p not in documented:
                missing.append(f"{name}({p})")
    assert not missing, missing


@pytest.mark.parametrize("pkg", [lin, ctl], ids=["linear", "control"])
def test_options_are_keyword_only(pkg):
    for name, obj in _public(pkg):
        if inspect.isclass(obj) or not callable(obj):
            continue
        for p in inspect.signature(obj).parameters.values():
            if p.default is not inspect.Parameter.empty and p.kind is p.POSITIONAL_OR_KEYWORD:
                # a few established positional-with-default arguments (kind of Gramian)
                assert (name, p.name) in {("gramian", "kind")}, f"{name}({p.name}) positional"


def test_top_level_names():
    assert orn.floquet is lin.floquet
    assert callable(orn.linear.floquet_multipliers)
    with pytest.raises(AttributeError):
        lin.no_such_name  # noqa: B018
    with pytest.raises(AttributeError):
        ctl.no_such_name  # noqa: B018
    with pytest.raises(TypeError):
        lin.floquet_multipliers(lambda t: [[0.0]], 1.0, 4, nsteps=3)
