"""International Standard Atmosphere (ISA) below 20 km geopotential altitude.

Sources: ISO 2533:1975 / U.S. Standard Atmosphere 1976 (NOAA-S/T 76-1562), Table I
constants: sea level T0 = 288.15 K, p0 = 101 325 Pa, lapse rate L = 0.0065 K/m up to the
tropopause at 11 km, isothermal 216.65 K from 11 km to 20 km; gas constant of air
R = 287.05287 J/(kg K), ratio of specific heats 1.4, g0 = 9.80665 m/s^2.

Equations (U.S. Standard Atmosphere 1976, eqs. 33a/33b and 42):
troposphere  T = T0 - L h,  p = p0 (T / T0) ** (g0 / (L R));
stratosphere T = T11,       p = p11 exp(-g0 (h - 11 km) / (R T11));
rho = p / (R T),  a = sqrt(gamma R T).

Altitudes are geopotential [m]; for a small ornithopter the difference from geometric
altitude is negligible (below 1e-3 relative under 20 km).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ornithopter.errors import ModelError

__all__ = [
    "G0",
    "RHO0",
    "Atmosphere",
    "isa",
    "isa_density_k",
    "isa_k",
]

G0 = 9.80665  # standard gravity [m/s^2]
R_AIR = 287.05287  # specific gas constant of dry air [J/(kg K)]
GAMMA = 1.4  # ratio of specific heats [-]
T0 = 288.15  # sea-level temperature [K]
P0 = 101325.0  # sea-level pressure [Pa]
LAPSE = 0.0065  # tropospheric lapse rate [K/m]
H_TROP = 11000.0  # tropopause [m]
H_MAX = 20000.0  # top of the modelled range [m]
H_MIN = -5000.0  # bottom of the modelled range [m] (the 1976 tables start at -5 km)
T11 = T0 - LAPSE * H_TROP  # 216.65 K
P11 = P0 * (T11 / T0) ** (G0 / (LAPSE * R_AIR))  # 22 632.06 Pa
RHO0 = P0 / (R_AIR * T0)  # 1.225 kg/m^3


@njit(cache=True)
def isa_k(h: float) -> tuple[float, float, float, float]:
    """Compiled ISA: (temperature [K], pressure [Pa], density [kg/m^3], speed of sound [m/s]).

    ``h`` [m] geopotential altitude; values outside [-5 km, 20 km] are clamped to the range
    (the flight model validates altitude at its edge).
    """
    if h < H_MIN:
        h = H_MIN
    elif h > H_MAX:
        h = H_MAX
    if h <= H_TROP:
        t = T0 - LAPSE * h
        p = P0 * (t / T0) ** (G0 / (LAPSE * R_AIR))
    else:
        t = T11
        p = P11 * math.exp(-G0 * (h - H_TROP) / (R_AIR * T11))
    rho = p / (R_AIR * t)
    a = math.sqrt(GAMMA * R_AIR * t)
    return t, p, rho, a


@njit(cache=True)
def isa_density_k(h: float) -> float:
    """Compiled ISA density [kg/m^3] at geopotential altitude ``h`` [m]."""
    return isa_k(h)[2]


@dataclass(frozen=True)
class Atmosphere:
    """Standard-atmosphere state (arrays broadcast like the altitude given).

    Attributes
    ----------
    altitude : numpy.ndarray
        Geopotential altitude [m].
    temperature : numpy.ndarray
        Static temperature [K].
    pressure : numpy.ndarray
        Static pressure [Pa].
    density : numpy.ndarray
        Air density [kg/m^3].
    speed_of_sound : numpy.ndarray
        Speed of sound [m/s].
    """

    altitude: np.ndarray
    temperature: np.ndarray
    pressure: np.ndarray
    density: np.ndarray
    speed_of_sound: np.ndarray


def isa(altitude: float | np.ndarray) -> Atmosphere:
    """International Standard Atmosphere at ``altitude`` [m] (geopotential, -5 km to 20 km).

    Parameters
    ----------
    altitude : float or array_like
        Geopotential altitude above mean sea level [m]; -z_ned plus the field elevation.

    Returns
    -------
    Atmosphere
        Temperature [K], pressure [Pa], density [kg/m^3], speed of sound [m/s].

    Raises
    ------
    ModelError
        If an altitude is not finite or lies outside [-5000, 20000] m.

    Notes
    -----
    U.S. Standard Atmosphere 1976 eqs. 33a, 33b, 42 (see the module docstring).
    """
    h = np.asarray(altitude, dtype=float)
    if not np.all(np.isfinite(h)):
        raise ModelError("altitude must be finite")
    if np.any(h < H_MIN) or np.any(h > H_MAX):
        raise ModelError(f"altitude outside the modelled range [{H_MIN}, {H_MAX}] m: "
                         f"min {h.min():.1f}, max {h.max():.1f}")
    trop = h <= H_TROP
    t = np.where(trop, T0 - LAPSE * h, T11)
    p = np.where(trop, P0 * (np.maximum(t, 1.0) / T0) ** (G0 / (LAPSE * R_AIR)),
                 P11 * np.exp(-G0 * (h - H_TROP) / (R_AIR * T11)))
    rho = p / (R_AIR * t)
    a = np.sqrt(GAMMA * R_AIR * t)
    out = []
    for arr in (h, t, p, rho, a):
        arr = np.array(arr)
        arr.setflags(write=False)
        out.append(arr)
    return Atmosphere(*out)
