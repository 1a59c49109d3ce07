"""Stroke-dependent mass properties of a vehicle (SPEC.md section 2 definitions).

The vehicle layer does not import the multibody engine (it sits below it), so the function
computing composite mass properties is passed in, normally
``ornithopter.MultibodySystem(veh).mass_properties``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ornithopter.errors import VehicleError
from ornithopter.vehicle.model import Vehicle

__all__ = ["StrokeMassVariation", "stroke_mass_variation", "stroke_positions"]

_WING_ROLES = ("wing_right", "wing_left")


def stroke_positions(veh: Vehicle, phase: float | None, *, wing_angle: float | None = None
                     ) -> np.ndarray:
    """Generalized positions ``p = [r, q_nb, theta]`` with the wings on the default stroke.

    Parameters
    ----------
    veh : Vehicle
        Its joints with roles "wing_right" / "wing_left" (at least one) are set.
    phase : float or None
        Stroke phase [-] (0 = top of the stroke, DESIGN.md); None puts the wings at the
        stroke's mean angle (the reference configuration).
    wing_angle : float, optional
        Overrides the angle of both wings [rad].

    Returns
    -------
    numpy.ndarray, shape (7 + n_j,)
        r = 0, q = (1, 0, 0, 0), every other joint (the tail) at 0.
    """
    p = np.zeros(7 + veh.n_joints)
    p[3] = 1.0
    if wing_angle is None:
        wing_angle = veh.stroke.mean if phase is None else float(veh.stroke.angle(phase))
    found = 0
    for role in _WING_ROLES:
        try:
            k = veh.joint_index(role)
        except KeyError:
            continue
        p[7 + k] = wing_angle
        found += 1
    if not found:
        raise VehicleError("no joint with role 'wing_right' or 'wing_left'",
                           file=veh.source or None, field="bodies[].joint.role")
    return p


@dataclass(frozen=True)
class StrokeMassVariation:
    """Composite mass properties over one stroke of the default wing motion.

    Attributes
    ----------
    phase : numpy.ndarray, shape (n,)
        Stroke phase [-].
    com : numpy.ndarray, shape (n, 3)
        Composite CoM in fuselage axes [m].
    inertia_diagonal : numpy.ndarray, shape (n, 3)
        Diagonal of the composite inertia about the composite CoM, fuselage axes [kg m^2].
    com_excursion : float
        Largest distance between any two CoM positions over the stroke [m].
    inertia_change : numpy.ndarray, shape (3,)
        ``(max - min) / min`` of each diagonal moment over the stroke [-].
    max_inertia_change : float
        The largest of ``inertia_change`` [-] (the book's 53.6 % figure).
    """

    phase: np.ndarray
    com: np.ndarray
    inertia_diagonal: np.ndarray
    com_excursion: float
    inertia_change: np.ndarray
    max_inertia_change: float


def stroke_mass_variation(veh: Vehicle, mass_properties: Callable[[np.ndarray], Any], *,
                          n_phase: int = 240) -> StrokeMassVariation:
    """Composite-CoM excursion and inertia change over one stroke (SPEC.md section 2).

    Parameters
    ----------
    veh : Vehicle
        The vehicle; its ``stroke`` drives both wings, the tail stays neutral.
    mass_properties : callable
        ``mass_properties(p)`` returning an object with ``com`` (3,) [m] and ``inertia``
        (3, 3) [kg m^2] about the composite CoM in fuselage axes, e.g.
        ``MultibodySystem(veh).mass_properties``.
    n_phase : int
        Samples over the stroke [-], >= 4; even, so a cosine stroke's extremes are hit.

    Returns
    -------
    StrokeMassVariation
    """
    if isinstance(n_phase, bool) or not isinstance(n_phase, int) or n_phase < 4:
        raise VehicleError(f"n_phase must be an integer >= 4, got {n_phase!r}")
    phase = np.arange(n_phase) / n_phase
    com = np.empty((n_phase, 3))
    diag = np.empty((n_phase, 3))
    for k, s in enumerate(phase):
        mp = mass_properties(stroke_positions(veh, s))
        com[k] = np.asarray(mp.com, dtype=float)
        diag[k] = np.diag(np.asarray(mp.inertia, dtype=float))
    dist = np.linalg.norm(com[:, None, :] - com[None, :, :], axis=-1)
    change = (diag.max(axis=0) - diag.min(axis=0)) / diag.min(axis=0)
    for a in (phase, com, diag, change):
        a.setflags(write=False)
    return StrokeMassVariation(phase, com, diag, float(dist.max()), change,
                               float(change.max()))
