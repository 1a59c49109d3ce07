"""Attitude determination and estimation: TRIAD, QUEST, Davenport's q-method, a
complementary filter and a multiplicative EKF with gyro-bias states and RTS smoother.

Every estimator returns q_nb (Hamilton, scalar first, q0 ≥ 0, rotating body vectors into
NED; DESIGN.md). One module per published algorithm:

- :func:`triad` — Black (1964); the first vector pair is matched exactly.
- :func:`quest` — Shuster & Oh (1981), Newton on the characteristic equation, sequential
  rotations near 180°.
- :func:`davenport` — Davenport's q-method (eigen-decomposition; the reference solver).
- :func:`complementary_filter` / :class:`ComplementaryFilter` — Mahony et al. (2008).
- :func:`mekf` / :class:`MEKF` — Lefferts, Markley & Shuster (1982), with the RTS smoother.

Under flapping the accelerometer is not a gravity sensor mid-stroke; the filters take a
``reference`` option (see :mod:`ornithopter.estimation.references`); the default
``"cycle_mean"`` averages the specific force over each stroke in a stroke-fixed frame.
"""

from __future__ import annotations

from ornithopter.estimation.complementary import ComplementaryFilter, complementary_filter
from ornithopter.estimation.davenport import davenport
from ornithopter.estimation.logs import estimate_attitude
from ornithopter.estimation.mekf import MEKF, mekf
from ornithopter.estimation.quest import quest
from ornithopter.estimation.references import GRAVITY, ReferenceWindows, reference_windows
from ornithopter.estimation.results import AttitudeEstimate
from ornithopter.estimation.triad import triad

__all__ = [
    "GRAVITY",
    "MEKF",
    "AttitudeEstimate",
    "ComplementaryFilter",
    "ReferenceWindows",
    "complementary_filter",
    "davenport",
    "estimate_attitude",
    "mekf",
    "quest",
    "reference_windows",
    "triad",
    "warm",
]


def warm() -> None:
    """Compile every estimation kernel (``make warm``)."""
    import importlib

    # import the modules by path: the package attributes of the same names are functions
    for name in ("triad", "quest", "mekf", "complementary"):
        importlib.import_module(f"ornithopter.estimation.{name}").warm()
