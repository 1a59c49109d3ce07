"""Aerodynamics: standard atmosphere, wind and gusts, wing strip model, tail flat plate and
identified regression models.

The numerical loads are compiled kernels with array inputs (``*_k``) so that the flight
model's compiled right-hand side can call them; the Python functions around them build the
tables from a :class:`~ornithopter.vehicle.Vehicle` and validate its parameters.
"""

from __future__ import annotations

from ornithopter.aero.atmosphere import Atmosphere, isa, isa_density_k, isa_k
from ornithopter.aero.wind import (
    DrydenParameters,
    WindField,
    constant_wind,
    discrete_gust,
    dryden_parameters,
    dryden_psd,
    dryden_turbulence,
    wind_at_k,
)

__all__ = [
    "Atmosphere",
    "DrydenParameters",
    "WindField",
    "constant_wind",
    "discrete_gust",
    "dryden_parameters",
    "dryden_psd",
    "dryden_turbulence",
    "isa",
    "isa_density_k",
    "isa_k",
    "wind_at_k",
]
