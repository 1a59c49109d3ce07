"""A simulated wind tunnel: sweeps of a tail surface over alpha_t, beta_t and V with balance noise.

The tail is mounted on a six-component balance in a uniform stream, as in the static
wind-tunnel tests the book's tail model was identified from (Grauer & Hubbard 2013, ch. 6;
Grauer et al., AIAA 2010-7632). The "truth" is any aerodynamic surface of the vehicle
carried by the tail body: the flat-plate model (:mod:`ornithopter.aero.tail`) by default,
or a regression surface (:mod:`ornithopter.aero.regression`) for validation. The body is
held still (no rotation) in a stream whose velocity relative to the body is

    v_rel = V (cos alpha cos beta, sin beta, sin alpha cos beta)     (tail axes)

(Etkin & Reid, "Dynamics of Flight", 3rd ed., eq. 2.3,1: alpha = atan2(w, u),
beta = asin(v / V)), so alpha_t, beta_t and V are exactly those of the regression models.
Balance readings are the force (tail axes) and the moment about the balance reference
point, each component with independent Gaussian noise; coefficients follow from
C_F = F / (qbar S), C_M = M_ref / (qbar S l), qbar = rho V^2 / 2.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ornithopter.aero.model import build_aero
from ornithopter.aero.regression import OUTPUTS
from ornithopter.errors import IdentificationError
from ornithopter.vehicle import Vehicle, load_vehicle

__all__ = ["WindTunnelData", "sweep_grid", "wind_tunnel_sweep"]


@dataclass(frozen=True)
class WindTunnelData:
    """Balance readings of a wind-tunnel sweep.

    Attributes
    ----------
    alpha, beta : ndarray (N,)
        Tail angle of attack and sideslip [rad].
    speed : ndarray (N,)
        Stream speed V [m/s].
    force : ndarray (N, 3)
        Measured force, tail axes [N].
    moment : ndarray (N, 3)
        Measured moment about ``reference_point``, tail axes [N m].
    coefficients : ndarray (N, 6)
        C_X, C_Y, C_Z, C_l, C_m, C_n from the measured loads [-] (``OUTPUTS`` order).
    true_coefficients : ndarray (N, 6)
        The same from the noise-free loads of the truth model [-].
    reference_area : float
        S [m^2].
    reference_length : float
        l [m].
    reference_point : ndarray (3,)
        Balance moment centre, tail frame [m].
    rho : float
        Air density [kg/m^3].
    surface : str
        The vehicle surface used as the truth.
    force_noise, moment_noise : float
        Balance noise standard deviations [N], [N m].
    seed : int or None
        Seed of the noise.
    """

    alpha: np.ndarray
    beta: np.ndarray
    speed: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    coefficients: np.ndarray
    true_coefficients: np.ndarray
    reference_area: float
    reference_length: float
    reference_point: np.ndarray
    rho: float
    surface: str
    force_noise: float
    moment_noise: float
    seed: int | None

    @property
    def n_points(self) -> int:
        """Number of balance readings N."""
        return int(self.alpha.size)

    def coefficient(self, name: str, *, true: bool = False) -> np.ndarray:
        """One coefficient column (``"CX"`` ... ``"Cn"``) [-]; ``true`` for noise-free."""
        if name not in OUTPUTS:
            raise IdentificationError(f"unknown coefficient {name!r} (known: {OUTPUTS})")
        src = self.true_coefficients if true else self.coefficients
        return src[:, OUTPUTS.index(name)].copy()


def sweep_grid(alpha: Sequence[float], beta: Sequence[float],
               speed: Sequence[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full-factorial grid of (alpha [rad], beta [rad], V [m/s]), flattened (N,) each.

    Parameters
    ----------
    alpha : sequence of float
        Angles of attack [rad].
    beta : sequence of float
        Sideslip angles [rad].
    speed : sequence of float
        Airspeeds [m/s].
    """
    a, b, v = (np.asarray(x, dtype=float).ravel() for x in (alpha, beta, speed))
    if min(a.size, b.size, v.size) == 0:
        raise IdentificationError("alpha, beta and speed need at least one value each")
    A, B, V = np.meshgrid(a, b, v, indexing="ij")
    return A.ravel(), B.ravel(), V.ravel()


def _reference(veh: Vehicle, name: str):
    surf = next(s for s in veh.surfaces if s.name == name)
    cands = [surf] + [s for s in veh.surfaces if s.body == surf.body and s.kind == "regression"]
    for s in cands:
        if s.kind == "regression":
            p = s.params
            return (float(p["reference_area"]), float(p["reference_length"]),
                    np.asarray(p.get("reference_point", (0.0, 0.0, 0.0)), dtype=float))
    ref = veh.reference
    return (float(ref.get("tail_area", 1.0)), float(ref.get("tail_chord", 1.0)), np.zeros(3))


def wind_tunnel_sweep(
    vehicle: Vehicle | None = None,
    *,
    surface: str = "tail",
    alpha: Sequence[float] | None = None,
    beta: Sequence[float] | None = None,
    speed: Sequence[float] | None = None,
    grid: bool = True,
    rho: float = 1.225,
    force_noise: float = 0.002,
    moment_noise: float = 2.0e-4,
    reference_area: float | None = None,
    reference_length: float | None = None,
    reference_point: Sequence[float] | None = None,
    repeats: int = 1,
    seed: int | np.random.Generator | None = 0,
) -> WindTunnelData:
    """Simulate a balance sweep of one tail surface.

    Parameters
    ----------
    vehicle : Vehicle, optional
        Default: the embedded vehicle.
    surface : str, default "tail"
        Name of the surface used as the truth (any kind; its carrying body is the model).
    alpha, beta : sequence of float, optional
        Angles [rad] (default alpha -0.6..0.6 in 13 steps, beta -0.3..0.3 in 7 steps).
    speed : sequence of float, optional
        Stream speeds [m/s] (default 3, 5, 7, 9).
    grid : bool, default True
        Full-factorial grid of the three; otherwise the three are paired point by point
        (equal lengths).
    rho : float, default 1.225
        Air density [kg/m^3].
    force_noise, moment_noise : float
        Balance noise standard deviations per component [N], [N m].
    reference_area, reference_length, reference_point : optional
        S [m^2], l [m], moment centre [m] in the tail frame; default: those of a
        regression surface on the same body (``tail_poly`` in the default vehicle), else
        the vehicle's ``tail_area`` / ``tail_chord`` and the body origin.
    repeats : int, default 1
        Readings per grid point (independent noise).
    seed : int, Generator or None
        Noise seed.

    Returns
    -------
    WindTunnelData
    """
    veh = load_vehicle() if vehicle is None else vehicle
    if not isinstance(veh, Vehicle):
        raise IdentificationError(f"vehicle must be a Vehicle, got {type(veh).__name__}")
    names = [s.name for s in veh.surfaces]
    if surface not in names:
        raise IdentificationError(f"no surface {surface!r} (have: {', '.join(names)})")
    if not (math.isfinite(rho) and rho > 0):
        raise IdentificationError(f"rho must be positive, got {rho!r}")
    if not (force_noise >= 0 and moment_noise >= 0):
        raise IdentificationError("force_noise and moment_noise must be >= 0")
    if int(repeats) != repeats or repeats < 1:
        raise IdentificationError(f"repeats must be a positive integer, got {repeats!r}")
    a = np.linspace(-0.6, 0.6, 13) if alpha is None else np.asarray(alpha, dtype=float)
    b = np.linspace(-0.3, 0.3, 7) if beta is None else np.asarray(beta, dtype=float)
    v = np.array([3.0, 5.0, 7.0, 9.0]) if speed is None else np.asarray(speed, dtype=float)
    if grid:
        A, B, V = sweep_grid(a, b, v)
    else:
        A, B, V = (np.asarray(x, dtype=float).ravel() for x in (a, b, v))
        if not (A.size == B.size == V.size and A.size > 0):
            raise IdentificationError("with grid=False alpha, beta and speed need equal lengths")
    A, B, V = (np.tile(x, int(repeats)) for x in (A, B, V))
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(V > 0)):
        raise IdentificationError("angles must be finite and speeds positive")
    if np.any(np.abs(B) >= math.pi / 2):
        raise IdentificationError("|beta| must be below pi/2")
    s_ref, l_ref, r_ref = _reference(veh, surface)
    s_ref = s_ref if reference_area is None else float(reference_area)
    l_ref = l_ref if reference_length is None else float(reference_length)
    if reference_point is not None:
        r_ref = np.asarray(reference_point, dtype=float).reshape(3)
    if not (s_ref > 0 and l_ref > 0):
        raise IdentificationError("reference_area and reference_length must be positive")
    aero = build_aero(veh, surfaces=[surface])
    body = aero.bodies[0]
    n = A.size
    F = np.empty((n, 3))
    Mo = np.empty((n, 3))
    bv = np.zeros((aero.n_bodies, 6))
    for i in range(n):
        ca, sa, cb, sb = math.cos(A[i]), math.sin(A[i]), math.cos(B[i]), math.sin(B[i])
        bv[body, :3] = V[i] * np.array([ca * cb, sb, sa * cb])
        w = aero.wrenches(bv, rho=rho)[body]
        F[i], Mo[i] = w[:3], w[3:]
    M_true = Mo - np.cross(r_ref, F)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    F_meas = F + force_noise * rng.standard_normal(F.shape)
    M_meas = M_true + moment_noise * rng.standard_normal(F.shape)
    qs = 0.5 * rho * V**2 * s_ref

    def coef(f, m):
        return np.column_stack([f / qs[:, None], m / (qs * l_ref)[:, None]])

    ro = []
    for arr in (A, B, V, F_meas, M_meas, coef(F_meas, M_meas), coef(F, M_true), r_ref):
        arr = np.ascontiguousarray(arr)
        arr.setflags(write=False)
        ro.append(arr)
    return WindTunnelData(
        alpha=ro[0], beta=ro[1], speed=ro[2], force=ro[3], moment=ro[4], coefficients=ro[5],
        true_coefficients=ro[6], reference_area=s_ref, reference_length=l_ref,
        reference_point=ro[7], rho=float(rho), surface=surface,
        force_noise=float(force_noise), moment_noise=float(moment_noise),
        seed=seed if isinstance(seed, int) else None,
    )
