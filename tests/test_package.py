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
