"""API hygiene of aero, actuators and sensors: parameters documented, options keyword-only."""

import importlib
import inspect

import pytest

MODULES = ["ornithopter.aero", "ornithopter.aero.model", "ornithopter.aero.wind",
           "ornithopter.aero.atmosphere", "ornithopter.aero.sections", "ornithopter.aero.strip",
           "ornithopter.aero.tail", "ornithopter.aero.regression", "ornithopter.actuators",
           "ornithopter.sensors"]


def _public_callables():
    seen = set()
    for name in MODULES:
        mod = importlib.import_module(name)
        for attr in getattr(mod, "__all__", []):
            obj = getattr(mod, attr)
            fn = getattr(obj, "py_func", obj)  # numba dispatchers
            if inspect.isfunction(fn) and fn not in seen:
                seen.add(fn)
                yield f"{name}.{attr}", fn
            elif inspect.isclass(obj):
                for meth_name, meth in vars(obj).items():
                    if not meth_name.startswith("_") and inspect.isfunction(meth):
                        yield f"{name}.{attr}.{meth_name}", meth


CALLABLES = list(_public_callables())


@pytest.mark.parametrize("qualname, fn", CALLABLES, ids=[q for q, _ in CALLABLES])
def test_every_parameter_is_documented(qualname, fn):
    doc = inspect.getdoc(fn) or ""
    assert doc, f"{qualname} has no docstring"
    params = [p for p in inspect.signature(fn).parameters if p not in ("self", "cls")]
    missing = [p for p in params if p not in doc]
    assert not missing, f"{qualname}: undocumented parameters {missing}"


def test_misspelt_keywords_raise():
    from ornithopter.aero import discrete_gust, dryden_turbulence, section_coefficients
    from ornithopter.sensors import measure

    with pytest.raises(TypeError):
        section_coefficients(0.1, lift_slop=5.0)
    with pytest.raises(TypeError):
        dryden_turbulence(airspeed=4.0, duration=1.0, dt=0.01, seed=0, sigma=(1, 1, 1),
                          length=(1, 1, 1), headng=0.0)
    with pytest.raises(TypeError):
        discrete_gust(amplitude=1.0, gradient_distance=1.0, airspeed=1.0, duration=1.0,
                      dt=0.1, strat=0.0)
    with pytest.raises(TypeError):
        measure((), t=[0, 1], quat=[[1, 0, 0, 0]] * 2, omega=[[0, 0, 0]] * 2, sed=0)
