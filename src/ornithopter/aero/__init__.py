"""Aerodynamics: standard atmosphere, wind and gusts, wing strip model, tail flat plate and
identified regression models.

The numerical loads are compiled kernels with array inputs (``*_k``) so that the flight
model's compiled right-hand side can call them; the Python functions around them build the
tables from a :class:`~ornithopter.vehicle.Vehicle` and validate its parameters.

How a compiled right-hand side uses this package (one evaluation at time t)::

    aero = build_aero(veh)                      # once: validated, packed, immutable
    wind = dryden_turbulence(...) + constant_wind(...)   # once, seeded, on a time grid
    # inside the RHS (all njit):
    R, o = body_poses_k(tree, theta)            # multibody: body orientations in fuselage
    bv = body_velocities_k(tree, theta, v)      # multibody: (n_b, 6) twists, body axes
    w_ned = wind_at_k(wind.t0, wind.dt, wind.values, t)
    wb = wind_in_bodies_k(R, C_nb, w_ned)       # wind in each body's axes
    rho = isa_density_k(h0 - z_ned)
    W = aero_wrenches_k(aero.tables, bv, wb, rho, phase, wing_angle, wing_rate)
    a = generalized_force_k(tree, theta, W)     # multibody: sum_b J_b^T [F; M]

With ``added_mass = true`` on a strip wing, also (once per density) ``Ma =
aero.added_mass(rho=...)`` and per evaluation ``added_mass_terms_k(Ma, J, dJ, v)`` with
the multibody ``body_jacobians_k`` / ``jacobian_derivatives_k``: add ``M_add`` to the mass
matrix and ``b_add`` to the bias (see :mod:`ornithopter.aero.strip`); the flight model does
this itself when the vehicle file asks for it.
"""

from __future__ import annotations

import numpy as _np

from ornithopter.aero.atmosphere import Atmosphere, isa, isa_density_k, isa_k
from ornithopter.aero.model import (
    SURFACE_KINDS,
    AeroLoads,
    AeroModel,
    AeroTables,
    aero_wrenches_k,
    build_aero,
    validate_surfaces,
    wind_in_bodies_k,
)
from ornithopter.aero.sections import SectionCoefficients, helmbold_slope, section_coefficients
from ornithopter.aero.strip import added_mass_terms_k
from ornithopter.aero.wind import (
    DrydenGusts,
    DrydenParameters,
    WindField,
    constant_wind,
    discrete_gust,
    dryden_parameters,
    dryden_psd,
    dryden_rotary_turbulence,
    dryden_turbulence,
    wind_at_k,
)

__all__ = [
    "SURFACE_KINDS",
    "AeroLoads",
    "AeroModel",
    "AeroTables",
    "Atmosphere",
    "DrydenGusts",
    "DrydenParameters",
    "SectionCoefficients",
    "WindField",
    "added_mass_terms_k",
    "aero_wrenches_k",
    "build_aero",
    "constant_wind",
    "discrete_gust",
    "dryden_parameters",
    "dryden_psd",
    "dryden_rotary_turbulence",
    "dryden_turbulence",
    "helmbold_slope",
    "isa",
    "isa_density_k",
    "isa_k",
    "section_coefficients",
    "validate_surfaces",
    "warm",
    "wind_at_k",
    "wind_in_bodies_k",
]


def warm() -> None:
    """Compile (and cache) the aero kernels with the argument types the flight model uses."""
    from ornithopter.vehicle import load_vehicle

    veh = load_vehicle()
    n_b = len(veh.bodies)
    for names in (None, [s.name for s in veh.surfaces]):
        model = build_aero(veh, surfaces=names)
        bv = _np.ones((n_b, 6))
        wb = wind_in_bodies_k(_np.tile(_np.eye(3), (n_b, 1, 1)), _np.eye(3), _np.zeros(3))
        aero_wrenches_k(model.tables, bv, wb, 1.2, 0.1, 0.2, 0.3)
        model.loads(bv, rho=1.2, wind_b=wb)
        ma = model.added_mass(rho=1.2)
        nv = n_b + 5
        added_mass_terms_k(ma, _np.zeros((n_b, 6, nv)), _np.zeros((n_b, n_b - 1, 6, nv)),
                           _np.zeros(nv))
    isa_k(0.0)
    wind_at_k(0.0, 0.1, _np.zeros((3, 3)), 0.05)
