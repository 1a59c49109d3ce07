"""Package-level checks: import, lazy exports, errors."""

import subprocess
import sys

import pytest

import ornithopter as orn
from ornithopter.errors import ConvergenceError, OrnithopterError, TrimError, VehicleError


def test_unknown_attribute_raises():
    with pytest.raises(AttributeError):
        orn.no_such_thing  # noqa: B018


def test_vehicle_error_names_file_and_field():
    err = VehicleError("must be positive", file="v.toml", field="bodies[1].mass")
    assert "v.toml" in str(err) and "bodies[1].mass" in str(err)
    assert isinstance(err, OrnithopterError) and isinstance(err, ValueError)


def test_trim_error_carries_figures():
    err = TrimError("no trim", residual=0.3, iterations=12, last=[1.0])
    assert isinstance(err, ConvergenceError)
    assert err.residual == 0.3 and err.iterations == 12 and err.last == [1.0]


def test_import_is_lazy_and_has_no_plotting():
    code = "import ornithopter, sys; print('matplotlib' in sys.modules, 'typer' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_public_functions_survive_submodule_imports():
    """Importing every submodule first (as _warm, batch workers and the CLI do) must not
    turn a public function into a module object (a module named like its function would)."""
    code = (
        "import importlib, pkgutil, ornithopter\n"
        "for m in pkgutil.walk_packages(ornithopter.__path__, 'ornithopter.'):\n"
        "    if '.cli' not in m.name:\n"
        "        importlib.import_module(m.name)\n"
        "import ornithopter.linear as L, ornithopter.sim as S, ornithopter.sysid as Y\n"
        "from ornithopter.linear import trim, linearize\n"
        "fs = [trim, linearize, L.floquet_multipliers, L.modes, L.controllability, L.floquet,\n"
        "      S.simulate, Y.output_error, Y.lesq,\n"
        "      ornithopter.trim, ornithopter.linearize, ornithopter.simulate]\n"
        "print(all(callable(f) and not hasattr(f, '__path__') and type(f).__name__ != 'module'"
        " for f in fs))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"
