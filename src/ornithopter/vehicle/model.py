"""Plain, frozen data describing a vehicle: a tree of rigid bodies and what is attached.

These classes hold numbers only; every analysis lives elsewhere (multibody/, aero/, ...).
Arrays are stored read-only, so a Vehicle can be shared freely between analyses and
threads without any of them writing back onto it.

Frames (DESIGN.md): a child's frame origin sits at its joint; its orientation in the
parent frame is ``Rot(axis, theta) @ rotation``, where ``axis`` is a unit vector in the
parent frame and the columns of ``rotation`` are the child's axes in the parent frame at
``theta = 0``. Joint ``k`` (tree order) belongs to ``bodies[k + 1]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = [
    "JOINT_ROLES",
    "Actuator",
    "Body",
    "Joint",
    "Sensor",
    "Stroke",
    "Surface",
    "Vehicle",
]

#: Joint roles the flight model understands (others may be left without a role).
JOINT_ROLES = ("wing_right", "wing_left", "tail_roll", "tail_pitch")


def _frozen_array(value: Any, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"expected shape {shape}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


def _frozen_mapping(value: Mapping[str, Any] | None) -> Mapping[str, Any]:
    return MappingProxyType(dict(value or {}))


class _FrozenParams:
    """Stores the ``params`` field of a frozen dataclass as a read-only mapping."""

    params: Mapping[str, Any]

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _frozen_mapping(self.params))


@dataclass(frozen=True)
class _Part(_FrozenParams):
    """An attached part described by ``name``, ``kind`` and read-only ``params``."""

    name: str
    kind: str
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Joint:
    """A revolute joint (hinge) connecting a body to its parent.

    Parameters
    ----------
    axis : array_like, shape (3,)
        Unit hinge axis in the parent frame [-].
    origin : array_like, shape (3,)
        Joint location in the parent frame [m]; the child frame's origin.
    rotation : array_like, shape (3, 3)
        Columns are the child's axes in the parent frame at zero joint angle [-].
    stiffness : float
        Torsional spring about the axis [N m / rad], rest angle 0.
    damping : float
        Torsional viscous damper [N m s / rad].
    limits : tuple of float, optional
        (lower, upper) joint angle limits [rad], or None.
    role : str
        What the flight model drives with this joint: one of ``JOINT_ROLES`` or "".
    """

    axis: np.ndarray
    origin: np.ndarray
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    stiffness: float = 0.0
    damping: float = 0.0
    limits: tuple[float, float] | None = None
    role: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "axis", _frozen_array(self.axis, (3,)))
        object.__setattr__(self, "origin", _frozen_array(self.origin, (3,)))
        object.__setattr__(self, "rotation", _frozen_array(self.rotation, (3, 3)))
        object.__setattr__(self, "stiffness", float(self.stiffness))
        object.__setattr__(self, "damping", float(self.damping))
        if self.limits is not None:
            object.__setattr__(self, "limits", (float(self.limits[0]), float(self.limits[1])))


@dataclass(frozen=True)
class Body:
    """One rigid body of the tree.

    Parameters
    ----------
    name : str
        Unique name.
    parent : int
        Index of the parent body in ``Vehicle.bodies``; -1 for the fuselage (root).
    mass : float
        Mass [kg]; 0 only for a massless link that has a child.
    com : array_like, shape (3,)
        Centre of mass in the body's own frame [m].
    inertia : array_like, shape (3, 3)
        Inertia tensor about the CoM in body axes [kg m^2]; off-diagonals are the
        tensor's own elements (I_xy = -sum(x y dm)).
    joint : Joint or None
        The joint to the parent; None for the fuselage.
    """

    name: str
    parent: int
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    joint: Joint | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", float(self.mass))
        object.__setattr__(self, "com", _frozen_array(self.com, (3,)))
        object.__setattr__(self, "inertia", _frozen_array(self.inertia, (3, 3)))


@dataclass(frozen=True)
class Stroke:
    """The default wing motion driven by the flapping mechanism (crank).

    The wing angle (tip up positive, both wings alike) over stroke phase s in [0, 1)
    is ``mean + amplitude * cos(2 pi s) + sum_k (a_k cos(2 pi k s) + b_k sin(2 pi k s))``
    for k = 2..; phase 0 is the top of the stroke (DESIGN.md).

    Parameters
    ----------
    frequency : float
        Flapping frequency [Hz].
    amplitude : float
        Stroke amplitude of the fundamental [rad] (half the peak-to-peak sweep).
    mean : float
        Mean dihedral angle [rad].
    harmonics : tuple of (float, float)
        Higher-harmonic coefficients (a_k, b_k) [rad] for k = 2, 3, ...
    """

    frequency: float
    amplitude: float
    mean: float = 0.0
    harmonics: tuple[tuple[float, float], ...] = ()

    def angle(self, phase: np.ndarray | float) -> np.ndarray:
        """Wing angle [rad] at stroke phase ``phase`` [-]."""
        s = 2.0 * np.pi * np.asarray(phase, dtype=float)
        out = self.mean + self.amplitude * np.cos(s)
        for k, (a, b) in enumerate(self.harmonics, start=2):
            out = out + a * np.cos(k * s) + b * np.sin(k * s)
        return out

    def derivatives(self, phase: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Wing angle [rad], rate [rad/s] and acceleration [rad/s^2] at ``frequency``."""
        w = 2.0 * np.pi * self.frequency
        s = 2.0 * np.pi * np.asarray(phase, dtype=float)
        ang = self.mean + self.amplitude * np.cos(s)
        rate = -self.amplitude * w * np.sin(s)
        acc = -self.amplitude * w**2 * np.cos(s)
        for k, (a, b) in enumerate(self.harmonics, start=2):
            ang = ang + a * np.cos(k * s) + b * np.sin(k * s)
            rate = rate + k * w * (-a * np.sin(k * s) + b * np.cos(k * s))
            acc = acc - (k * w) ** 2 * (a * np.cos(k * s) + b * np.sin(k * s))
        return ang, rate, acc


@dataclass(frozen=True)
class Surface(_FrozenParams):
    """An aerodynamic surface attached to a body (its model is chosen by ``kind``).

    Parameters
    ----------
    name : str
        Unique name.
    body : int
        Index of the body carrying it.
    kind : str
        Model kind (e.g. "strip_wing", "flat_plate", "regression"): aero/ interprets it.
    params : Mapping
        The model's parameters as read from the file (read-only).
    """

    name: str
    body: int
    kind: str
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Actuator(_Part):
    """An actuator (flapping drive, servo): ``kind`` and read-only ``params``.

    Attributes
    ----------
    name : str
        Actuator name.
    kind : str
        "flapping_drive" or "servo".
    params : mapping
        Its parameters from the file (read-only; units in the file's comments).
    """


@dataclass(frozen=True)
class Sensor(_Part):
    """A sensor (IMU, magnetometer, wing angle): ``kind`` and read-only ``params``.

    Attributes
    ----------
    name : str
        Sensor name.
    kind : str
        "imu", "magnetometer" or "wing_angle".
    params : mapping
        Its parameters from the file (read-only).
    """


@dataclass(frozen=True)
class Vehicle:
    """A whole vehicle: the body tree plus surfaces, actuators, sensors and the stroke.

    Parameters
    ----------
    name : str
        Vehicle name.
    bodies : tuple of Body
        Bodies in tree order (every parent before its children); bodies[0] is the
        fuselage.
    stroke : Stroke
        The default wing motion.
    surfaces, actuators, sensors : tuple
        Attached models (see aero/, actuators, sensors).
    reference : Mapping
        Reference geometry for aerodynamic coefficients (area [m^2], span [m],
        chord [m], ...).
    source : str
        Where it was loaded from ("<embedded slowhawk2>" for the default).
    schema_version : int
        Version of the file format.
    """

    name: str
    bodies: tuple[Body, ...]
    stroke: Stroke
    surfaces: tuple[Surface, ...] = ()
    actuators: tuple[Actuator, ...] = ()
    sensors: tuple[Sensor, ...] = ()
    reference: Mapping[str, Any] = field(default_factory=dict)
    source: str = ""
    schema_version: int = 1

    def __post_init__(self) -> None:
        object.__setattr__(self, "bodies", tuple(self.bodies))
        object.__setattr__(self, "surfaces", tuple(self.surfaces))
        object.__setattr__(self, "actuators", tuple(self.actuators))
        object.__setattr__(self, "sensors", tuple(self.sensors))
        object.__setattr__(self, "reference", _frozen_mapping(self.reference))

    @property
    def n_joints(self) -> int:
        """Number of joints (one per body after the fuselage)."""
        return len(self.bodies) - 1

    @property
    def total_mass(self) -> float:
        """Total mass [kg]."""
        return float(sum(b.mass for b in self.bodies))

    def body_index(self, name: str) -> int:
        """Index of the body called ``name`` (KeyError if there is none)."""
        for i, b in enumerate(self.bodies):
            if b.name == name:
                return i
        raise KeyError(name)

    def joint_index(self, role: str) -> int:
        """Index (0-based, into theta) of the joint with ``role`` (KeyError if none)."""
        for i, b in enumerate(self.bodies[1:]):
            if b.joint is not None and b.joint.role == role:
                return i
        raise KeyError(role)
