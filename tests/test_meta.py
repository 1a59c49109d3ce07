"""House rules, checked over the whole public API (issue 7 item 7):

- every public function and class has a numpydoc docstring documenting each parameter;
- keyword-only options reject misspellings (TypeError);
- the examples in docstrings run (doctest);
- the numerical core imports neither matplotlib nor the command line.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import pkgutil
import re
import subprocess
import sys

import pytest

import ornithopter

#: packages and modules whose ``__all__`` is the public API
PUBLIC = ("ornithopter", "ornithopter.vehicle", "ornithopter.multibody", "ornithopter.log",
          "ornithopter.aero", "ornithopter.actuators", "ornithopter.sensors",
          "ornithopter.sim", "ornithopter.data", "ornithopter.estimation", "ornithopter.sysid",
          "ornithopter.linear", "ornithopter.control", "ornithopter.report",
          "ornithopter.rotations", "ornithopter.pipeline", "ornithopter.report.html",
          "ornithopter.report.figures", "ornithopter.batch", "ornithopter.sysid.workflows")

#: the numerical core (everything except report/ and cli/)
CORE = ("ornithopter", "ornithopter.errors", "ornithopter.rotations", "ornithopter.vehicle",
        "ornithopter.log", "ornithopter.multibody", "ornithopter.aero",
        "ornithopter.actuators", "ornithopter.sensors", "ornithopter.sim", "ornithopter.data",
        "ornithopter.estimation", "ornithopter.sysid", "ornithopter.linear",
        "ornithopter.control", "ornithopter.pipeline")


def _public_objects() -> list[tuple[str, object]]:
    seen: dict[int, tuple[str, object]] = {}
    for modname in PUBLIC:
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError:
            continue
        for name in getattr(mod, "__all__", ()):
            try:
                obj = getattr(mod, name)
            except AttributeError:
                continue
            if inspect.ismodule(obj) or not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            if not getattr(obj, "__module__", "").startswith("ornithopter"):
                continue
            if name.endswith("_k"):  # compiled kernels: array-in/array-out internals
                continue
            seen.setdefault(id(obj), (f"{modname}.{name}", obj))
    return sorted(seen.values(), key=lambda t: t[0])


OBJECTS = _public_objects()
FUNCTIONS = [(n, o) for n, o in OBJECTS if inspect.isfunction(o)]
CLASSES = [(n, o) for n, o in OBJECTS if inspect.isclass(o)]

_SECTION = re.compile(r"^\s*(?P<name>[A-Z][A-Za-z ]+)\n\s*-{3,}\s*$", re.M)


def numpydoc_section(doc: str, title: str) -> list[str]:
    """Names documented in a numpydoc section ("Parameters", "Attributes"...).

    A small parser: the section runs from its dashed heading to the next heading; each
    entry starts on a line with the section's indentation, ``name : type`` or ``name``;
    several names may share an entry (``a, b : float``); ``*args`` and ``**kwargs`` keep
    their stars stripped.
    """
    doc = inspect.cleandoc(doc)
    heads = list(_SECTION.finditer(doc))
    for i, m in enumerate(heads):
        if m.group("name").strip() != title:
            continue
        end = heads[i + 1].start() if i + 1 < len(heads) else len(doc)
        body = doc[m.end():end].splitlines()
        names: list[str] = []
        for line in body:
            if not line.strip() or line.startswith((" ", "\t")):
                continue
            head = line.split(" : ")[0] if " : " in line else line.rstrip(":")
            for part in head.split(","):
                part = part.strip().lstrip("*")
                if re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", part):
                    names.append(part)
        return names
    return []


def test_parser_on_a_known_docstring() -> None:
    doc = """Summary.

    Parameters
    ----------
    a, b : float
        Two numbers [m].
    c : int, optional
        More.
    **options
        Extra.

    Returns
    -------
    float
    """
    assert numpydoc_section(doc, "Parameters") == ["a", "b", "c", "options"]
    assert numpydoc_section(doc, "Returns") == ["float"]
    assert numpydoc_section(doc, "Raises") == []


def _parameters(obj) -> list[str]:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return []
    return [p.name for p in sig.parameters.values() if p.name not in ("self", "cls")
            and not p.name.startswith("_")]


@pytest.mark.parametrize("name,obj", FUNCTIONS, ids=[n for n, _ in FUNCTIONS])
def test_function_documents_every_parameter(name: str, obj) -> None:
    doc = inspect.getdoc(obj)
    assert doc and len(doc.strip()) > 10, f"{name} has no docstring"
    params = _parameters(obj)
    if not params:
        return
    documented = set(numpydoc_section(doc, "Parameters"))
    missing = [p for p in params if p not in documented]
    assert not missing, f"{name}: parameters not documented: {missing}"


@pytest.mark.parametrize("name,obj", CLASSES, ids=[n for n, _ in CLASSES])
def test_class_documents_its_fields(name: str, obj) -> None:
    doc = inspect.getdoc(obj)
    assert doc and len(doc.strip()) > 10, f"{name} has no docstring"
    if issubclass(obj, BaseException):
        return
    own_init = "__init__" in vars(obj) or hasattr(obj, "__dataclass_fields__")
    if not own_init:
        return
    params = _parameters(obj)
    documented = set(numpydoc_section(doc, "Parameters")) | set(
        numpydoc_section(doc, "Attributes"))
    if not documented and hasattr(obj, "__init__") and "__init__" in vars(obj):
        documented = set(numpydoc_section(inspect.getdoc(obj.__init__) or "", "Parameters"))
    missing = [p for p in params if p not in documented]
    assert not missing, f"{name}: fields/parameters not documented: {missing}"


def _keyword_only(obj) -> bool:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return False
    return any(p.kind in (p.KEYWORD_ONLY, p.VAR_KEYWORD) for p in sig.parameters.values())


KW_FUNCTIONS = [(n, o) for n, o in FUNCTIONS if _keyword_only(o)]


@pytest.mark.parametrize("name,obj", KW_FUNCTIONS, ids=[n for n, _ in KW_FUNCTIONS])
def test_misspelled_keyword_raises(name: str, obj) -> None:
    sig = inspect.signature(obj)
    kw = [p.name for p in sig.parameters.values() if p.kind == p.KEYWORD_ONLY]
    wrong = (kw[0] + "x") if kw else "not_an_option"
    with pytest.raises(TypeError):
        obj(**{wrong: 1})


def _modules() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(ornithopter.__path__, "ornithopter."):
        if info.name.startswith(("ornithopter.cli", "ornithopter._warm")):
            continue
        names.append(info.name)
    return sorted(names)


MODULES = _modules()


@pytest.mark.parametrize("modname", MODULES)
def test_docstring_examples_run(modname: str) -> None:
    try:
        mod = importlib.import_module(modname)
    except ModuleNotFoundError as exc:
        pytest.skip(f"optional dependency missing: {exc.name}")
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in finder.find(mod, modname):
        if test.examples:
            runner.run(test)
    assert runner.failures == 0, f"{runner.failures} doctest failure(s) in {modname}"


@pytest.mark.parametrize("modname", CORE)
def test_core_imports_neither_matplotlib_nor_the_cli(modname: str) -> None:
    code = f"""
import importlib, sys
m = importlib.import_module({modname!r})
for n in getattr(m, "__all__", ()):
    try:
        getattr(m, n)
    except (AttributeError, ModuleNotFoundError):
        pass
bad = sorted(k for k in sys.modules if k.split(".")[0] in ("matplotlib", "typer", "rich")
             or k.startswith("ornithopter.cli"))
print(",".join(bad))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "", f"{modname} imports {out.stdout.strip()}"
