"""Vehicle descriptions: frozen data classes and the TOML loader."""

from ornithopter.vehicle.loader import load_vehicle, vehicle_from_dict
from ornithopter.vehicle.model import (
    JOINT_ROLES,
    Actuator,
    Body,
    Joint,
    Sensor,
    Stroke,
    Surface,
    Vehicle,
)

__all__ = [
    "JOINT_ROLES",
    "Actuator",
    "Body",
    "Joint",
    "Sensor",
    "Stroke",
    "Surface",
    "Vehicle",
    "load_vehicle",
    "vehicle_from_dict",
]
