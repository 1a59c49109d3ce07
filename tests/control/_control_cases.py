"""Plants shared by the control tests."""

import numpy as np

from ornithopter.linear import LTPModel


def mathieu_plant(a: float = 1.0, q: float = 1.0, n_t: int = 16) -> LTPModel:
    """x'' + (a - 2 q cos 2t) x = u: unstable inside the first tongue at (1, 1)."""
    return LTPModel.from_functions(
        lambda t: np.array([[0.0, 1.0], [-(a - 2.0 * q * np.cos(2.0 * t)), 0.0]]),
        lambda t: np.array([[0.0], [1.0]]),
        np.pi,
        n_t,
        state_names=("x", "xdot"),
        input_names=("u",),
    )


def random_plant(seed: int = 9, n: int = 4, m: int = 2, T: float = 0.25) -> LTPModel:
    rng = np.random.default_rng(seed)
    A0 = rng.normal(size=(n, n)) / np.sqrt(n) + 0.3 * np.eye(n)  # open-loop unstable
    A1 = 0.8 * rng.normal(size=(n, n)) / np.sqrt(n)
    B0 = rng.normal(size=(n, m))
    B1 = 0.5 * rng.normal(size=(n, m))
    w = 2 * np.pi / T
    return LTPModel.from_functions(
        lambda t: A0 + A1 * np.cos(w * t),
        lambda t: B0 + B1 * np.sin(w * t),
        T,
        16,
    )


def flight_dx0(model, **kw):
    """Reduced-state deviation of the flight model with the named entries set."""
    from ornithopter.sim.closed_loop import reduced_names

    names = reduced_names(model)
    d = np.zeros(len(names))
    for k, v in kw.items():
        d[names.index(k)] = v
    return d


def strokes_needed(rho, drop, *, extra=1, lo=8, hi=80):
    """Flight length [strokes] for the linear envelope 2 ρ^p to fall below ``drop`` (the
    vehicle, hence its stroke period and ρ per stroke, may be recalibrated)."""
    return int(min(hi, max(lo, np.ceil(np.log(drop / 2.0) / np.log(rho)) + extra)))
