"""Section (2-D strip) lift, drag and moment coefficients valid over the full +-180 deg.

The model blends an attached-flow branch into a flat-plate (post-stall) branch with a
smooth weight that depends on ``sin(alpha)**2``; every term is pi-periodic in alpha (or
2 pi-periodic with the centre-of-pressure factor), so the curves are continuous through
+-90 deg and +-180 deg, and reversed flow (|alpha| near 180 deg, upstroke and inboard
strips) behaves like attached flow with the trailing edge leading.

Equations (alpha [rad] of the relative wind to the chord, positive nose-up)::

    attached   C_L,a = (a / 2) sin 2(alpha - alpha_0)             (slope a at alpha_0)
               C_D,a = C_D0 + k C_L,a**2                          (lift-dependent drag)
    flat plate C_L,f = (C_D90 / 2) sin 2 alpha,  C_D,f = C_D0 + C_D90 sin**2 alpha
               (normal-force plate: C_N = C_D90 sin alpha; Hoerner, "Fluid-Dynamic Drag",
               1965, ch. 3; Dickinson, Lehmann & Sane, Science 284, 1999, fig. 3 fits of the
               same sin 2 alpha / sin**2 alpha shape; Wang, Birch & Dickinson, JEB 207, 2004)
    weight     sigma = S((|sin alpha| - sin(alpha_s - d)) / (sin(alpha_s + d) - sin(alpha_s - d)))
               with the C-infinity step S(x) = e^(-1/x) / (e^(-1/x) + e^(-1/(1-x))), 0 for x <= 0
               and 1 for x >= 1: exactly attached
               for |alpha| < alpha_s - d (and within that of 180 deg), exactly flat plate
               between alpha_s + d and 180 deg - alpha_s - d (a blend in the manner of
               Beard & McLain, "Small Unmanned Aircraft", 2012, eq. 4.10, but written in
               |sin alpha| so that it is pi-periodic and smooth everywhere)
    C_L = (1 - sigma) C_L,a + sigma C_L,f,   C_D = (1 - sigma) C_D,a + sigma C_D,f
    C_m,c/4 = (1 - sigma) C_m0 - C_N (x_cp - 1/4),  C_N = C_L cos alpha + C_D sin alpha,
    x_cp / c = 1/2 - cos(alpha) / 4  (quarter chord in attached flow, mid-chord at 90 deg,
    three-quarter chord in reversed flow; cf. the plate centre of pressure in Hoerner ch. 3
    and Dickinson et al. 1999).

The finite-span lift slope of a strip wing uses Helmbold's low-aspect-ratio formula
(Helmbold 1942; Anderson, "Fundamentals of Aerodynamics", 6th ed., eq. 5.81)
``a = a0 / (sqrt(1 + (a0 / (pi AR))**2) + a0 / (pi AR))``, which tends to the thin-airfoil
value ``a0 = 2 pi`` (Anderson eq. 4.60) as AR -> infinity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ornithopter.errors import ModelError

__all__ = [
    "N_SECTION",
    "SectionCoefficients",
    "helmbold_slope",
    "section_coefficients",
    "section_coefficients_k",
    "section_sincos_k",
]

#: number of section parameters packed per strip: (a, alpha_0, C_D0, C_D90, alpha_s,
#: d_alpha, C_m0, k)
N_SECTION = 8


@njit(cache=True, inline="always")
def _smooth_step(x: float) -> float:
    """C-infinity step on (0, 1): exp(-1/x) / (exp(-1/x) + exp(-1/(1-x))), S(1/2) = 1/2.

    Every derivative vanishes at both ends, so the blended section curves are smooth and a
    fixed-step integrator keeps its order through stall (the C1 smoothstep 3x^2 - 2x^3
    halved RK4's convergence order on the flapping wing, which crosses stall twice a stroke).
    """
    # = 1 / (1 + e^(1/x - 1/(1-x))): one exponential (inf near x = 0 gives 0, as it should)
    return 1.0 / (1.0 + math.exp(1.0 / x - 1.0 / (1.0 - x)))


@njit(cache=True, inline="always")
def section_sincos_k(sa: float, ca: float, a: float, cos_a0: float, sin_a0: float,
                     cd0: float, cd90: float, s_lo: float, s_hi: float, cm0: float,
                     k: float) -> tuple[float, float, float]:
    """Compiled section coefficients from ``sin(alpha)``, ``cos(alpha)`` (no trig calls).

    ``sa``, ``ca`` = sin, cos of alpha; ``a`` lift slope [1/rad]; ``cos_a0``/``sin_a0`` of
    the zero-lift angle; ``cd0``, ``cd90`` drag coefficients; ``s_lo = sin(alpha_s - d)``,
    ``s_hi = sin(alpha_s + d)``; ``cm0`` attached moment; ``k`` lift-dependent drag factor.
    Returns (C_L, C_D, C_m about the quarter chord).
    """
    x = (abs(sa) - s_lo) / (s_hi - s_lo)
    if x <= 0.0:
        sigma = 0.0
    elif x >= 1.0:
        sigma = 1.0
    else:
        sigma = _smooth_step(x)
    s1 = sa * cos_a0 - ca * sin_a0  # sin(alpha - alpha_0)
    c1 = ca * cos_a0 + sa * sin_a0
    cla = a * s1 * c1  # (a / 2) sin 2(alpha - alpha_0)
    cda = cd0 + k * cla * cla
    clf = cd90 * sa * ca  # (C_D90 / 2) sin 2 alpha
    cdf = cd0 + cd90 * sa * sa
    cl = (1.0 - sigma) * cla + sigma * clf
    cd = (1.0 - sigma) * cda + sigma * cdf
    cn = cl * ca + cd * sa
    cm = (1.0 - sigma) * cm0 - cn * 0.25 * (1.0 - ca)
    return cl, cd, cm


@njit(cache=True)
def section_coefficients_k(alpha: float, par: np.ndarray) -> tuple[float, float, float]:
    """Compiled section coefficients (C_L, C_D, C_m about the quarter chord) at ``alpha``.

    ``par`` = (a [1/rad], alpha_0 [rad], C_D0, C_D90, alpha_s [rad], d [rad], C_m0, k), with
    0 < d < alpha_s and alpha_s + d < pi / 2.
    """
    return section_sincos_k(math.sin(alpha), math.cos(alpha), par[0], math.cos(par[1]),
                            math.sin(par[1]), par[2], par[3], math.sin(par[4] - par[5]),
                            math.sin(par[4] + par[5]), par[6], par[7])


@dataclass(frozen=True)
class SectionCoefficients:
    """Section coefficients at the angles asked for (arrays like ``alpha``).

    Attributes
    ----------
    alpha : numpy.ndarray
        Angle of attack [rad].
    lift, drag, moment : numpy.ndarray
        Section lift, drag and quarter-chord moment coefficients [-].
    """

    alpha: np.ndarray
    lift: np.ndarray
    drag: np.ndarray
    moment: np.ndarray


def helmbold_slope(aspect_ratio: float, *, a0: float = 2.0 * np.pi) -> float:
    """Finite-wing lift slope [1/rad] at ``aspect_ratio`` from the section slope ``a0``.

    Helmbold's formula (Anderson eq. 5.81), see the module docstring.

    Parameters
    ----------
    aspect_ratio : float
        Aspect ratio of the wing [-].
    a0 : float
        Section lift slope [1/rad].
    """
    if not (np.isfinite(aspect_ratio) and aspect_ratio > 0):
        raise ModelError(f"aspect_ratio must be positive, got {aspect_ratio}")
    x = a0 / (np.pi * aspect_ratio)
    return float(a0 / (np.sqrt(1.0 + x * x) + x))


def section_coefficients(
    alpha: float | np.ndarray,
    *,
    lift_slope: float = 2.0 * np.pi,
    alpha_zero: float = 0.0,
    cd0: float = 0.02,
    cd90: float = 1.98,
    alpha_stall: float = 0.26,
    stall_width: float = 0.08,
    cm0: float = 0.0,
    k_drag: float = 0.0,
) -> SectionCoefficients:
    """Section lift, drag and quarter-chord moment coefficients over +-180 deg.

    Parameters
    ----------
    alpha : float or array_like
        Angle of attack [rad] (any value; the curves are periodic).
    lift_slope : float
        Attached-flow lift slope ``a`` [1/rad].
    alpha_zero : float
        Zero-lift angle [rad] (camber).
    cd0 : float
        Zero-lift (friction) drag coefficient [-].
    cd90 : float
        Flat-plate drag coefficient at 90 deg [-] (Hoerner: 1.98 for a 2-D plate).
    alpha_stall : float
        Angle [rad] at which the blend weight is 1/2.
    stall_width : float
        Half-width [rad] of the blend around ``alpha_stall`` (0 < width < alpha_stall).
    cm0 : float
        Attached-flow quarter-chord moment coefficient [-], positive nose-up.
    k_drag : float
        Lift-dependent drag factor ``k`` in ``C_D0 + k C_L**2`` [-].

    Returns
    -------
    SectionCoefficients
        ``lift``, ``drag`` and ``moment`` (about the quarter chord, nose-up positive).

    Notes
    -----
    Equations and sources in the module docstring.
    """
    if not (0.0 < stall_width < alpha_stall and alpha_stall + stall_width < np.pi / 2):
        raise ModelError("need 0 < stall_width < alpha_stall and alpha_stall + stall_width "
                         "< pi/2")
    al = np.asarray(alpha, dtype=float)
    par = np.array([lift_slope, alpha_zero, cd0, cd90, alpha_stall, stall_width, cm0, k_drag])
    flat = al.ravel()
    out = np.array([section_coefficients_k(float(x), par) for x in flat]).reshape(-1, 3)
    shape = al.shape
    return SectionCoefficients(al, out[:, 0].reshape(shape), out[:, 1].reshape(shape),
                               out[:, 2].reshape(shape))
