"""The aero kernels called from compiled code together with the multibody kernels.

This is the call sequence of the flight model's right-hand side (aero/__init__ docstring);
it is checked against the independent Python kinematics of ``kin.py``.
"""

import numpy as np
import pytest
from numba import njit

import ornithopter as orn
from ornithopter.aero import (
    aero_wrenches_k,
    build_aero,
    constant_wind,
    isa_density_k,
    wind_at_k,
    wind_in_bodies_k,
)

from .kin import body_velocities, jacobians, poses, rot

kernels = pytest.importorskip("ornithopter.multibody.kernels")
body_poses_k = kernels.body_poses_k
body_velocities_k = kernels.body_velocities_k
generalized_force_k = kernels.generalized_force_k


@njit(cache=True)
def aero_generalized_force(tree, tab, theta, v, c_nb, t0, dt, wind_values, t, altitude, phase):
    R, _ = body_poses_k(tree, theta)
    bv = body_velocities_k(tree, theta, v)
    w_ned = wind_at_k(t0, dt, wind_values, t)
    wb = wind_in_bodies_k(R, c_nb, w_ned)
    rho = isa_density_k(altitude)
    W = aero_wrenches_k(tab, bv, wb, rho, phase, 0.0, 0.0)
    return generalized_force_k(tree, theta, W)


def test_compiled_rhs_matches_python_kinematics():
    veh = orn.load_vehicle()
    sys = orn.MultibodySystem(veh)
    aero = build_aero(veh)
    wind = constant_wind((-2.0, 1.0, 0.3))
    rng = np.random.default_rng(11)
    for _ in range(3):
        theta = rng.uniform(-0.5, 0.5, veh.n_joints)
        v = rng.normal(0, 3, 6 + veh.n_joints)
        c_nb = rot(rng.normal(size=3), rng.uniform(0, 1))
        a = aero_generalized_force(sys.tree, aero.tables, theta, v, c_nb, wind.t0, wind.dt,
                                   wind.values, 0.5, 100.0, 0.3)
        # independent path: Python kinematics, Jacobian transpose
        R, _ = poses(veh, theta)
        bv = body_velocities(veh, theta, v[6:], v[:6])
        wb = wind_in_bodies_k(R, c_nb, np.array([-2.0, 1.0, 0.3]))
        rho = orn.aero.isa(100.0).density
        W = aero.wrenches(bv, rho=float(rho), wind_b=wb, phase=0.3)
        expect = np.einsum("bij,bi->j", jacobians(veh, theta), W)
        assert a == pytest.approx(expect, rel=1e-10, abs=1e-10)
