"""Identified regression (polynomial) aerodynamic models, coefficients as vehicle data.

A ``kind = "regression"`` surface gives force and moment coefficients as polynomials in a
fixed set of regressors, the structure of the models identified for the book's vehicle
(Grauer & Hubbard 2013, ch. 6-7; Grauer et al., AIAA 2010-7632): the lumped wing model in
wing angle, wing rate and pitch rate, and the tail model in alpha_t, beta_t and V.
Loads (Etkin & Reid, "Dynamics of Flight", 3rd ed., sec. 1.4 for the coefficient
definitions), in the carrying body's axes::

    [X, Y, Z] = qbar S [C_X, C_Y, C_Z],  [L, M, N]_ref = qbar S l [C_l, C_m, C_n]
    qbar = rho V^2 / 2,   moments about the origin = M_ref + r_ref x F

with V, alpha = atan2(w, u), beta = asin(v / V) of the air-relative velocity of the
reference point ``r_ref`` on that body (the fuselage airspeed for a model on the
fuselage at its origin; the local tail airspeed for a model on the tail body).
Regressors: ``alpha``, ``beta`` [rad], ``V`` [m/s], ``p``, ``q``, ``r`` (the body's
angular velocity), ``wing_angle`` [rad] (mean of the two wings) and ``wing_rate``.
With ``rate_scaling = "dimensional"`` the rates are in rad/s; with ``"normalized"`` they
are multiplied by ``l / (2 V)`` (p, q, r and the wing rate alike).

Coefficients are written per output as a table of terms, e.g.
``CZ = { "1" = -0.92, "q" = -1.88, "alpha^2" = 0.4, "alpha*V" = 0.01 }``.
"""

from __future__ import annotations

import math
import re

import numpy as np
from numba import njit

from ornithopter.errors import ModelError

__all__ = [
    "OUTPUTS",
    "REGRESSORS",
    "parse_terms",
    "regression_loads_k",
]

REGRESSORS = ("alpha", "beta", "V", "p", "q", "r", "wing_angle", "wing_rate")
OUTPUTS = ("CX", "CY", "CZ", "Cl", "Cm", "Cn")
_FACTOR = re.compile(r"^([A-Za-z_]+)(?:\^([0-9]+))?$")


def parse_terms(key: str) -> np.ndarray:
    """Exponents (len(REGRESSORS),) of the term ``key``, written like ``"1"``, ``"alpha^2*V"``.

    Raises ModelError with the reason on a malformed term or an unknown regressor.
    """
    exps = np.zeros(len(REGRESSORS), dtype=np.int64)
    text = key.replace(" ", "")
    if text == "1":
        return exps
    for factor in text.split("*"):
        m = _FACTOR.match(factor)
        if not m:
            raise ModelError(f"malformed term {key!r}")
        name, power = m.group(1), int(m.group(2) or 1)
        if name not in REGRESSORS:
            raise ModelError(f"unknown regressor {name!r} in {key!r} "
                             f"(known: {', '.join(REGRESSORS)})")
        if power < 1:
            raise ModelError(f"power must be >= 1 in {key!r}")
        exps[REGRESSORS.index(name)] += power
    return exps


@njit(cache=True)
def regression_loads_k(r_body: np.ndarray, r_geo: np.ndarray, r_exp: np.ndarray,
                       r_coef: np.ndarray, r_nterm: np.ndarray, body_vel: np.ndarray,
                       wind_b: np.ndarray, rho: float, wing_angle: float,
                       wing_rate: float) -> np.ndarray:
    """Compiled regression-model loads.

    ``r_body`` (n_r,) body of each model; ``r_geo[i]`` = (r_ref (3) [m], S [m^2], l [m],
    normalized-rates flag); ``r_exp[i, t]`` exponents of term t; ``r_coef[i, t]`` its 6
    coefficients; ``r_nterm[i]`` number of terms; ``body_vel`` (n_b, 6) [m/s, rad/s] and
    ``wind_b`` (n_b, 3) [m/s] in body axes; ``rho`` [kg/m^3]; ``wing_angle`` [rad] and
    ``wing_rate`` [rad/s] (mean of the wings).

    Returns
    -------
    (n_r, 6) float
        Force [N] and moment about the body frame origin [N m], body axes.
    """
    n = r_geo.shape[0]
    out = np.zeros((n, 6))
    x = np.zeros(8)
    c = np.zeros(6)
    for i in range(n):
        b = r_body[i]
        rx, ry, rz = r_geo[i, 0], r_geo[i, 1], r_geo[i, 2]
        wx, wy, wz = body_vel[b, 3], body_vel[b, 4], body_vel[b, 5]
        u = body_vel[b, 0] + wy * rz - wz * ry - wind_b[b, 0]
        v = body_vel[b, 1] + wz * rx - wx * rz - wind_b[b, 1]
        w = body_vel[b, 2] + wx * ry - wy * rx - wind_b[b, 2]
        v2 = u * u + v * v + w * w
        if v2 < 1e-24:
            continue
        speed = math.sqrt(v2)
        scale = r_geo[i, 4] / (2.0 * speed) if r_geo[i, 5] != 0.0 else 1.0
        x[0] = math.atan2(w, u)
        x[1] = math.asin(max(-1.0, min(1.0, v / speed)))
        x[2] = speed
        x[3] = wx * scale
        x[4] = wy * scale
        x[5] = wz * scale
        x[6] = wing_angle
        x[7] = wing_rate * scale
        c[:] = 0.0
        for t in range(r_nterm[i]):
            term = 1.0
            for j in range(8):
                e = r_exp[i, t, j]
                if e != 0:
                    term *= x[j] ** e
            for m in range(6):
                c[m] += r_coef[i, t, m] * term
        qs = 0.5 * rho * v2 * r_geo[i, 3]
        fx, fy, fz = qs * c[0], qs * c[1], qs * c[2]
        ql = qs * r_geo[i, 4]
        out[i, 0] = fx
        out[i, 1] = fy
        out[i, 2] = fz
        out[i, 3] = ql * c[3] + ry * fz - rz * fy
        out[i, 4] = ql * c[4] + rz * fx - rx * fz
        out[i, 5] = ql * c[5] + rx * fy - ry * fx
    return out
