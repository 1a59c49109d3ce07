"""Wind: constant wind, discrete (1 - cosine) gusts and Dryden turbulence on a time grid.

Every wind model is pre-evaluated into a :class:`WindField` -- a uniform time grid of NED
wind vectors, optionally with the air's angular velocity (rotary gusts) -- so that the
flight model's right-hand side only interpolates it (compiled :func:`wind_at_k`). Random
turbulence is therefore generated once, seeded, outside the integrator, and the integrator
keeps its order as long as the grid spacing is a multiple of the integration step and
aligned with it (the interpolant is linear between grid points).

Sources
-------
* Discrete gust: MIL-F-8785C (1980) section 3.7.3 and MIL-HDBK-1797 (1997) section 4.9.3,
  ``v = (v_m / 2) (1 - cos(pi x / d_m))`` over the gust gradient distance ``d_m``; the full
  "1 - cosine" wave (rise and fall over ``2 d_m``) is the form of 14 CFR 25.341(a).
* Dryden turbulence: MIL-F-8785C section 3.7.2.2 (forms of the spectra, Table IV) and the
  low-altitude scales of section 3.7.2.3 / MIL-HDBK-1797 section 4.9.2 (h < 1000 ft):
  ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)**1.2`` [ft],
  ``sigma_w = 0.1 W20``, ``sigma_u / sigma_w = sigma_v / sigma_w = (0.177 + 0.000823 h)**-0.4``.
  One-sided spectra in spatial-frequency-scaled angular frequency omega [rad/s]
  (``integral_0^inf Phi d omega = sigma**2``)::

      Phi_u(w) = sigma_u**2 (2 L_u / (pi V)) / (1 + (L_u w / V)**2)
      Phi_v(w) = sigma_v**2 (L_v / (pi V)) (1 + 3 (L_v w / V)**2) / (1 + (L_v w / V)**2)**2

  (Phi_w like Phi_v with L_w). Taylor's frozen-turbulence hypothesis at airspeed V.
  The rotary gusts p_g, q_g, r_g of the same table (:func:`dryden_rotary_turbulence`) are
  generated alongside, q_g and r_g from the w and v gusts' own noise; as the air's angular
  velocity (:class:`DrydenGusts`, ``WindField.rates``) the flight model applies them.
  The series is produced by the exact discrete equivalent of the shaping filters
  (Van Loan 1978, "Computing integrals involving the matrix exponential", IEEE TAC 23(3)),
  started from the stationary covariance, so the samples have exactly the continuous
  process's autocovariance at the grid times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numba import njit

from ornithopter.errors import ModelError

__all__ = [
    "DrydenGusts",
    "DrydenParameters",
    "WindField",
    "constant_wind",
    "discrete_gust",
    "dryden_parameters",
    "dryden_psd",
    "dryden_rotary_turbulence",
    "dryden_turbulence",
    "wind_at3_k",
    "wind_at_k",
]

FT = 0.3048  # [m]
KNOT = 0.514444  # [m/s]


@njit(cache=True, inline="always")
def wind_at3_k(t0: float, dt: float, values: np.ndarray, t: float) -> tuple[float, float, float]:
    """:func:`wind_at_k` returning the three NED components [m/s] as scalars (no allocation).

    ``t0`` [s] and ``dt`` [s]: first time and spacing of the table ``values`` (n, 3)
    [m/s]; ``t`` [s]: the time asked for.
    """
    n = values.shape[0]
    if n == 1:
        return values[0, 0], values[0, 1], values[0, 2]
    x = (t - t0) / dt
    if x <= 0.0:
        return values[0, 0], values[0, 1], values[0, 2]
    if x >= n - 1:
        return values[n - 1, 0], values[n - 1, 1], values[n - 1, 2]
    k = int(x)  # x > 0 here, so truncation is the floor
    f = x - k
    g = 1.0 - f
    return (g * values[k, 0] + f * values[k + 1, 0], g * values[k, 1] + f * values[k + 1, 1],
            g * values[k, 2] + f * values[k + 1, 2])


@njit(cache=True)
def wind_at_k(t0: float, dt: float, values: np.ndarray, t: float) -> np.ndarray:
    """Compiled linear interpolation of a wind table at time ``t`` [s].

    ``values`` (n, 3) NED wind [m/s] at ``t0 + k dt``; held constant outside the grid,
    and a single row means a constant wind.
    """
    out = np.empty(3)
    out[0], out[1], out[2] = wind_at3_k(t0, dt, values, t)
    return out


@dataclass(frozen=True)
class WindField:
    """Wind on a uniform time grid, NED components [m/s], with an optional air rotation.

    The air moves as a rigid body about the vehicle's root-body (fuselage) origin: at a
    point ``r`` relative to that origin (NED) the air velocity is
    ``values(t) + rates(t) x r`` (:meth:`air_velocity`). ``rates`` is the air's angular
    velocity -- the rotary gusts of :func:`dryden_rotary_turbulence`, mapped from the
    MIL-F-8785C definitions as :class:`DrydenGusts` documents -- and the flight model's RHS
    applies it to every aerodynamic surface (:mod:`ornithopter.sim.flight`).

    Attributes
    ----------
    t0 : float
        Time of the first sample [s].
    dt : float
        Grid spacing [s] (ignored for a single-row, constant field).
    values : numpy.ndarray
        (n, 3) wind velocity of the air relative to the ground, NED [m/s] (read-only).
    rates : numpy.ndarray or None
        (n, 3) angular velocity of the air, NED [rad/s], on the same grid (read-only);
        None (default): the air does not rotate.
    """

    t0: float
    dt: float
    values: np.ndarray
    rates: np.ndarray | None = None

    def __post_init__(self) -> None:
        vals = np.array(self.values, dtype=float)
        if vals.ndim != 2 or vals.shape[1] != 3 or vals.shape[0] < 1:
            raise ModelError(f"wind values must have shape (n, 3), got {vals.shape}")
        if not np.all(np.isfinite(vals)):
            raise ModelError("wind values must be finite")
        if vals.shape[0] > 1 and not (np.isfinite(self.dt) and self.dt > 0):
            raise ModelError(f"wind grid spacing dt must be positive, got {self.dt}")
        vals.setflags(write=False)
        object.__setattr__(self, "values", vals)
        object.__setattr__(self, "t0", float(self.t0))
        object.__setattr__(self, "dt", float(self.dt))
        if self.rates is not None:
            rates = np.array(self.rates, dtype=float)
            if rates.shape != vals.shape:
                raise ModelError(f"wind rates must have the shape of the values {vals.shape}, "
                                 f"got {rates.shape}")
            if not np.all(np.isfinite(rates)):
                raise ModelError("wind rates must be finite")
            rates.setflags(write=False)
            object.__setattr__(self, "rates", rates)

    @property
    def times(self) -> np.ndarray:
        """Grid times [s]."""
        return self.t0 + self.dt * np.arange(self.values.shape[0])

    def _interp(self, table: np.ndarray, t: float | np.ndarray) -> np.ndarray:
        tt = np.asarray(t, dtype=float)
        if table.shape[0] == 1:
            return np.broadcast_to(table[0], (*tt.shape, 3)).copy()
        grid = self.times
        return np.stack([np.interp(tt, grid, table[:, i]) for i in range(3)], axis=-1)

    def at(self, t: float | np.ndarray) -> np.ndarray:
        """Wind [m/s] NED at time(s) ``t`` [s], linear between grid points; shape (..., 3)."""
        return self._interp(self.values, t)

    def rates_at(self, t: float | np.ndarray) -> np.ndarray:
        """Air angular velocity [rad/s] NED at time(s) ``t`` [s] (zeros without ``rates``),
        linear between grid points as in the RHS; shape (..., 3)."""
        if self.rates is None:
            return np.zeros((*np.shape(t), 3))
        return self._interp(self.rates, t)

    def air_velocity(self, t: float | np.ndarray, r) -> np.ndarray:
        """Air velocity [m/s] NED at time(s) ``t`` [s] and NED offset(s) ``r`` [m] from the
        vehicle's root-body origin: ``at(t) + rates_at(t) x r`` (shapes broadcast)."""
        return self.at(t) + np.cross(self.rates_at(t), np.asarray(r, dtype=float))

    def __add__(self, other: WindField) -> WindField:
        """Superpose two fields on the same grid (a constant field adds to any grid); the
        air angular velocities add too."""
        if not isinstance(other, WindField):
            return NotImplemented
        a, b = self, other
        if a.values.shape[0] == 1:
            a, b = b, a
        if b.values.shape[0] > 1 and (a.values.shape != b.values.shape or a.t0 != b.t0
                                      or not np.isclose(a.dt, b.dt)):
            raise ModelError("wind fields must share the time grid (t0, dt, length) to be added")
        const = b.values.shape[0] == 1
        rates = None
        if a.rates is not None or b.rates is not None:
            ra = np.zeros_like(a.values) if a.rates is None else a.rates
            rb = np.zeros_like(b.values) if b.rates is None else b.rates
            rates = ra + (rb[0] if const else rb)
        return WindField(a.t0, a.dt, a.values + (b.values[0] if const else b.values), rates)


def _grid(duration: float, dt: float, t0: float) -> np.ndarray:
    if not (np.isfinite(duration) and duration > 0):
        raise ModelError(f"duration must be positive, got {duration}")
    if not (np.isfinite(dt) and dt > 0):
        raise ModelError(f"dt must be positive, got {dt}")
    n = round(float(duration) / float(dt)) + 1
    return t0 + dt * np.arange(n)


def _vector3(value, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ModelError(f"{name} must be a finite 3-vector, got {value!r}")
    return v


def constant_wind(wind_ned) -> WindField:
    """A constant wind ``wind_ned``, NED components [m/s] (``(-3, 0, 0)``: from the north).

    Parameters
    ----------
    wind_ned : array_like, shape (3,)
        Wind velocity, NED components [m/s].
    """
    return WindField(0.0, 1.0, _vector3(wind_ned, "wind_ned")[None, :])


def discrete_gust(
    *,
    amplitude: float,
    gradient_distance: float,
    airspeed: float,
    direction=(0.0, 0.0, -1.0),
    start: float = 0.0,
    duration: float,
    dt: float,
    hold: bool = False,
    t0: float = 0.0,
) -> WindField:
    """Discrete "1 - cosine" gust met at ``airspeed`` (frozen in space, Taylor).

    Parameters
    ----------
    amplitude : float
        Gust peak ``v_m`` [m/s] (may be negative).
    gradient_distance : float
        ``d_m`` [m]: distance over which the gust builds up to its peak.
    airspeed : float
        Speed at which the vehicle traverses the gust [m/s]; ``x = V (t - start)``.
    direction : array_like, shape (3,)
        NED direction of the gust velocity (normalised); default (0, 0, -1) = updraft.
    start : float
        Time at which the vehicle enters the gust [s].
    duration, dt : float
        Length and spacing of the time grid [s].
    hold : bool
        False (default): full wave ``(v_m/2)(1 - cos(pi x/d_m))`` for 0 <= x <= 2 d_m, zero
        after (14 CFR 25.341). True: MIL-F-8785C 3.7.3 rise over d_m then hold v_m.
    t0 : float
        Time of the first grid sample [s].

    Returns
    -------
    WindField
    """
    if not (np.isfinite(gradient_distance) and gradient_distance > 0):
        raise ModelError(f"gradient_distance must be positive, got {gradient_distance}")
    if not (np.isfinite(airspeed) and airspeed > 0):
        raise ModelError(f"airspeed must be positive, got {airspeed}")
    if not np.isfinite(amplitude):
        raise ModelError("amplitude must be finite")
    d = _vector3(direction, "direction")
    nd = np.linalg.norm(d)
    if nd == 0:
        raise ModelError("direction must be non-zero")
    t = _grid(duration, dt, t0)
    x = airspeed * (t - start)
    shape = 0.5 * amplitude * (1.0 - np.cos(np.pi * x / gradient_distance))
    end = gradient_distance if hold else 2.0 * gradient_distance
    shape = np.where(x < 0, 0.0, np.where(x <= end, shape, amplitude if hold else 0.0))
    return WindField(t0, dt, shape[:, None] * (d / nd)[None, :])


@dataclass(frozen=True)
class DrydenParameters:
    """Dryden turbulence intensities [m/s] and scale lengths [m] (u, v, w).

    Attributes
    ----------
    sigma : numpy.ndarray, shape (3,)
        Intensities (u, v, w) [m/s].
    length : numpy.ndarray, shape (3,)
        Scale lengths (u, v, w) [m].
    """

    sigma: tuple[float, float, float]
    length: tuple[float, float, float]


def dryden_parameters(*, altitude: float, wind_20ft: float) -> DrydenParameters:
    """Low-altitude Dryden intensities and scales (MIL-F-8785C 3.7.2.3, h < 1000 ft).

    Parameters
    ----------
    altitude : float
        Height above ground [m]; clamped below at 10 ft (MIL-HDBK-1797 lower limit).
    wind_20ft : float
        Mean wind speed 20 ft above ground, ``W20`` [m/s] (light 15 kt, moderate 30 kt,
        severe 45 kt).

    Returns
    -------
    DrydenParameters
        ``sigma_w = 0.1 W20``, ``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)**0.4``,
        ``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)**1.2`` (h in ft in the formulas).
    """
    if not (np.isfinite(altitude) and altitude >= 0):
        raise ModelError(f"altitude must be non-negative, got {altitude}")
    if not (np.isfinite(wind_20ft) and wind_20ft >= 0):
        raise ModelError(f"wind_20ft must be non-negative, got {wind_20ft}")
    h_ft = min(max(altitude / FT, 10.0), 1000.0)
    k = 0.177 + 0.000823 * h_ft
    sw = 0.1 * wind_20ft
    su = sw / k**0.4
    lw = h_ft * FT
    lu = h_ft / k**1.2 * FT
    return DrydenParameters((su, su, sw), (lu, lu, lw))


def dryden_psd(omega: np.ndarray, *, sigma: float, length: float, airspeed: float,
               component: str, span: float | None = None) -> np.ndarray:
    """One-sided Dryden spectrum Phi(omega) [(m/s)^2 / (rad/s)] (MIL-F-8785C Table IV).

    ``omega`` [rad/s]; ``sigma`` [m/s] intensity, ``length`` [m] scale, ``airspeed`` [m/s];
    ``component`` is "u" (longitudinal form) or "v"/"w" (lateral/vertical form);
    ``integral_0^inf Phi d omega = sigma**2``.

    Parameters
    ----------
    omega : array_like
        Circular frequency [rad/s].
    sigma : float
        Intensity [m/s].
    length : float
        Scale length [m].
    airspeed : float
        Airspeed [m/s].
    component : {"u", "v", "w", "p", "q", "r"}
        Longitudinal, lateral or vertical form, or a rotary gust [(rad/s)^2 / (rad/s)]
        (:func:`dryden_rotary_turbulence`; give sigma_w, L_w for "p" and "q", sigma_v, L_v
        for "r").
    span : float, optional
        Wing span b [m] (rotary components only).
    """
    w = np.asarray(omega, dtype=float)
    x = length * w / airspeed
    if component in ("p", "q", "r"):
        if span is None or not (np.isfinite(span) and span > 0):
            raise ModelError(f"the rotary components need a positive span, got {span!r}")
        v = airspeed
        if component == "p":
            return (sigma**2 * 0.8 * (np.pi * length / (4.0 * span)) ** (1 / 3) / (length * v)
                    / (1.0 + (4.0 * span * w / (np.pi * v)) ** 2))
        tc = 4.0 if component == "q" else 3.0
        base = dryden_psd(w, sigma=sigma, length=length, airspeed=v,
                          component="w" if component == "q" else "v")
        return (w / v) ** 2 / (1.0 + (tc * span * w / (np.pi * v)) ** 2) * base
    if component == "u":
        return sigma**2 * 2.0 * length / (np.pi * airspeed) / (1.0 + x**2)
    if component in ("v", "w"):
        return sigma**2 * length / (np.pi * airspeed) * (1.0 + 3.0 * x**2) / (1.0 + x**2) ** 2
    raise ModelError(f"component must be one of u, v, w, p, q, r; got {component!r}")


def _shaping_filter(sigma: float, length: float, airspeed: float, component: str):
    """State-space (A, B, C) of sqrt(pi) H(s), driven by unit-intensity white noise."""
    tau = length / airspeed
    if component == "u":
        k = sigma * math.sqrt(2.0 * tau)
        return np.array([[-1.0 / tau]]), np.array([[1.0]]), np.array([[k / tau]])
    k = sigma * math.sqrt(tau)
    a = np.array([[0.0, 1.0], [-1.0 / tau**2, -2.0 / tau]])
    b = np.array([[0.0], [1.0]])
    c = (k / tau**2) * np.array([[1.0, math.sqrt(3.0) * tau]])
    return a, b, c


@njit(cache=True)
def _propagate(phi: np.ndarray, chol: np.ndarray, x0: np.ndarray, z: np.ndarray,
               c: np.ndarray) -> np.ndarray:
    n = z.shape[0]
    m = x0.shape[0]
    y = np.empty(n)
    x = x0.copy()
    for k in range(n):
        s = 0.0
        for i in range(m):
            s += c[i] * x[i]
        y[k] = s
        xn = np.zeros(m)
        for i in range(m):
            for j in range(m):
                xn[i] += phi[i, j] * x[j] + chol[i, j] * z[k, j]
        x = xn
    return y


def _dryden_sigma_length(airspeed, sigma, length, altitude, wind_20ft):
    """Validated (sigma, length) (3,) each, given directly or from the low-altitude model."""
    if not (np.isfinite(airspeed) and airspeed > 0):
        raise ModelError(f"airspeed must be positive, got {airspeed}")
    if sigma is None and length is None:
        if altitude is None or wind_20ft is None:
            raise ModelError("give sigma and length, or altitude and wind_20ft")
        par = dryden_parameters(altitude=altitude, wind_20ft=wind_20ft)
        sigma, length = par.sigma, par.length
    elif sigma is None or length is None:
        raise ModelError("sigma and length must be given together")
    sig = _vector3(sigma, "sigma")
    lng = _vector3(length, "length")
    if np.any(sig < 0) or np.any(lng <= 0):
        raise ModelError("sigma must be >= 0 and length > 0")
    return sig, lng


def _discretize(a: np.ndarray, b: np.ndarray, dt: float):
    """Exact discrete equivalent of x' = A x + B n (unit white noise) at step dt.

    Van Loan: expm([[-A, B B^T], [0, A^T]] dt) -> Phi = F22^T, Qd = Phi F12; returns Phi and
    the Cholesky factors of Qd and of the stationary covariance (A P + P A^T + B B^T = 0).
    """
    m = a.shape[0]
    big = np.zeros((2 * m, 2 * m))
    big[:m, :m] = -a
    big[:m, m:] = b @ b.T
    big[m:, m:] = a.T
    f = scipy.linalg.expm(big * dt)
    phi = f[m:, m:].T
    qd = phi @ f[:m, m:]
    qd = 0.5 * (qd + qd.T)
    p_stat = scipy.linalg.solve_continuous_lyapunov(a, -b @ b.T)
    return np.ascontiguousarray(phi), np.linalg.cholesky(qd), np.linalg.cholesky(p_stat)


def _dryden_series(sig, lng, airspeed, dt, n, rng):
    """Translational gust series (n, 3) in turbulence axes and the unit normals drawn for
    each component ((x0 draws, (n, m) increments) or None), in the generator's order."""
    turb = np.zeros((n, 3))
    draws: list = [None, None, None]
    for i, comp in enumerate("uvw"):
        if sig[i] == 0.0:
            continue
        a, b, c = _shaping_filter(sig[i], lng[i], airspeed, comp)
        m = a.shape[0]
        phi, chol, c_stat = _discretize(a, b, dt)
        n0 = rng.standard_normal(m)
        z = rng.standard_normal((n, m))
        turb[:, i] = _propagate(phi, chol, c_stat @ n0, z, c[0].copy())
        draws[i] = (n0, z)
    return turb, draws


def _rotary_filter(comp: str, sigma: float, length: float, airspeed: float, span: float):
    """State-space (A, B, C) of sqrt(pi) H(s) of a rotary gust, unit white noise input.

    ``p``: first order, ``H_p = sigma_w sqrt(0.8 / V) (pi / (4 b))^(1/6) / (L_w^(1/3)
    (1 + T_p s))``, ``T_p = 4 b / (pi V)``. ``q`` and ``r``: the w (v) shaping filter
    followed by ``+(s / V) / (1 + T s)`` (q, ``T = 4 b / (pi V)``) or ``-(s / V) / (1 + T s)``
    (r, ``T = 3 b / (pi V)``), one extra state z with ``T z' = y - z`` and output
    ``(y - z) / (V T)``; the first states are exactly those of the translational filter,
    driven by the same noise.
    """
    v = airspeed
    if comp == "p":
        tp = 4.0 * span / (math.pi * v)
        k = (math.sqrt(math.pi) * sigma * math.sqrt(0.8 / v) * (math.pi / (4.0 * span)) ** (1 / 6)
             / length ** (1 / 3))
        return np.array([[-1.0 / tp]]), np.array([[1.0]]), np.array([[k / tp]])
    base, tc, sign = ("w", 4.0, 1.0) if comp == "q" else ("v", 3.0, -1.0)
    tt = tc * span / (math.pi * v)
    a0, b0, c0 = _shaping_filter(sigma, length, v, base)
    m = a0.shape[0]
    a = np.zeros((m + 1, m + 1))
    a[:m, :m] = a0
    a[m, :m] = c0[0] / tt
    a[m, m] = -1.0 / tt
    b = np.zeros((m + 1, 1))
    b[:m] = b0
    c = np.zeros((1, m + 1))
    c[0, :m] = c0[0]
    c[0, m] = -1.0
    return a, b, sign * c / (v * tt)


@dataclass(frozen=True)
class DrydenGusts:
    """Dryden turbulence with its rotary components (:func:`dryden_rotary_turbulence`).

    The MIL-F-8785C rotary gusts are gradients of the gust velocity in turbulence axes
    (x along the flight direction, y to the right, z down): ``p_g = dw_g/dy``,
    ``q_g = dw_g/dx``, ``r_g = -dv_g/dx``. Read as a rigid rotation of the air,
    ``w_g(y) = w_0 + p_g y``, ``w_g(x) = w_0 + q_g x`` and ``v_g(x) = v_0 - r_g x`` are the
    z and y components of ``Omega x r`` (``(Omega x r)_z = Omega_x y - Omega_y x``,
    ``(Omega x r)_y = Omega_z x - Omega_x z``), so the air's angular velocity is
    ``Omega = (p_g, -q_g, -r_g)`` in turbulence axes, and the rate of a body whose axes
    are the turbulence axes relative to the air is ``(p - p_g, q + q_g, r + r_g)``. The
    rigid rotation also implies gradients the standard leaves unspecified (e.g.
    ``dv_g/dz = -p_g``): the modelling assumption of applying it. ``rates``
    holds this ``Omega`` rotated to NED by the heading (as a vector, like the wind).

    Attributes
    ----------
    wind : WindField
        Translational gusts u, v, w as NED wind [m/s] (the same series as
        :func:`dryden_turbulence` with the same arguments and seed), without rotation.
    rates : numpy.ndarray
        (n, 3) angular velocity of the air, NED [rad/s], on the same grid (read-only):
        ``C_nt (p_g, -q_g, -r_g)``, ``C_nt`` the heading rotation. This is what the flight
        model applies when flown through :attr:`field`.
    mil : numpy.ndarray
        (n, 3) the rotary gusts ``(p_g, q_g, r_g)`` [rad/s] as MIL-F-8785C defines them,
        in turbulence axes (read-only).
    """

    wind: WindField
    rates: np.ndarray
    mil: np.ndarray

    @property
    def field(self) -> WindField:
        """The wind with the air's rotation, to fly through:
        ``orn.simulate(model, T, wind=gusts.field)``."""
        return WindField(self.wind.t0, self.wind.dt, self.wind.values, self.rates)


def _heading_rotation(heading: float) -> np.ndarray:
    """Rotation from turbulence axes (u along the flight direction, v right, w down) to NED
    for a flight direction ``heading`` [rad] from north."""
    ch, sh = math.cos(heading), math.sin(heading)
    return np.array([[ch, -sh, 0.0], [sh, ch, 0.0], [0.0, 0.0, 1.0]])


def dryden_rotary_turbulence(
    *,
    airspeed: float,
    span: float,
    duration: float,
    dt: float,
    seed: int | np.random.Generator,
    sigma=None,
    length=None,
    altitude: float | None = None,
    wind_20ft: float | None = None,
    heading: float = 0.0,
    t0: float = 0.0,
) -> DrydenGusts:
    """Seeded Dryden turbulence with the rotary gusts p_g, q_g, r_g (MIL-F-8785C Table IV).

    The rotary spectra (one-sided in omega, :func:`dryden_psd` components "p", "q", "r")::

        Phi_p = sigma_w**2 0.8 (pi L_w / (4 b))**(1/3) / (L_w V) / (1 + (4 b w / (pi V))**2)
        Phi_q = (w / V)**2 / (1 + (4 b w / (pi V))**2) Phi_w
        Phi_r = (w / V)**2 / (1 + (3 b w / (pi V))**2) Phi_v

    with ``b`` the wing span. ``q_g = dw_g/dx`` and ``r_g = -dv_g/dx`` (Etkin's convention;
    Taylor's hypothesis turns d/dx into d/(V dt)) are produced from the *same* noise as the
    w and v gusts, so they are correlated with them as the standard prescribes; ``p_g`` has
    its own noise. Every series is the exact discrete equivalent of its shaping filter,
    started stationary. Parameters as :func:`dryden_turbulence`, plus ``span`` [m].

    The result keeps the MIL rates (``DrydenGusts.mil``) and the air's angular velocity in
    NED they define (``DrydenGusts.rates``, sign mapping in :class:`DrydenGusts`); fly
    through ``DrydenGusts.field`` (a :class:`WindField` with ``rates``) and the flight
    model's RHS applies the rotation to every aerodynamic surface, as a rigid rotation of
    the air about the root body's origin (:mod:`ornithopter.sim.flight`).

    Parameters
    ----------
    airspeed : float
        Mean airspeed V [m/s].
    span : float
        Wing span b [m].
    duration, dt : float
        Length and spacing of the grid [s].
    seed : int or numpy.random.Generator
        Randomness source.
    sigma, length : array_like of 3 floats, optional
        Intensities [m/s] and scale lengths [m] of u, v, w.
    altitude, wind_20ft : float, optional
        Height [m] and W20 [m/s] for the low-altitude model (:func:`dryden_parameters`).
    heading : float
        Direction of flight [rad] from north.
    t0 : float
        First grid time [s].

    Returns
    -------
    DrydenGusts
    """
    if not (np.isfinite(span) and span > 0):
        raise ModelError(f"span must be positive, got {span}")
    sig, lng = _dryden_sigma_length(airspeed, sigma, length, altitude, wind_20ft)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = _grid(duration, dt, t0).size
    # the translational series first, consuming the generator as dryden_turbulence does
    turb, draws = _dryden_series(sig, lng, airspeed, dt, n, rng)
    rates = np.zeros((n, 3))
    for i, comp in enumerate("pqr"):
        src = 1 if comp == "r" else 2  # the v (r) or w (p, q) intensity and scale
        if sig[src] == 0.0:
            continue
        a, b, c = _rotary_filter(comp, sig[src], lng[src], airspeed, span)
        phi, chol, c_stat = _discretize(a, b, dt)
        n0 = rng.standard_normal(1)
        z = rng.standard_normal((n, 1))
        if comp != "p":  # the translational filter's own noise drives its states
            n0w, zw = draws[src]
            n0 = np.concatenate([n0w, n0])
            z = np.concatenate([zw, z], axis=1)
        rates[:, i] = _propagate(phi, chol, c_stat @ n0, z, c[0].copy())
    rot = _heading_rotation(heading)
    # the air's angular velocity in turbulence axes (DrydenGusts notes), then to NED
    omega = rates * np.array([1.0, -1.0, -1.0])
    out = omega @ rot.T
    out.setflags(write=False)
    rates.setflags(write=False)
    return DrydenGusts(WindField(t0, dt, turb @ rot.T), out, rates)


def dryden_turbulence(
    *,
    airspeed: float,
    duration: float,
    dt: float,
    seed: int | np.random.Generator,
    sigma=None,
    length=None,
    altitude: float | None = None,
    wind_20ft: float | None = None,
    heading: float = 0.0,
    t0: float = 0.0,
) -> WindField:
    """Seeded Dryden turbulence (u, v, w) as a NED wind time series.

    Give either ``sigma`` and ``length`` (each (u, v, w) [m/s], [m]) or ``altitude`` and
    ``wind_20ft`` (:func:`dryden_parameters`).

    Parameters
    ----------
    airspeed : float
        Mean airspeed V [m/s] (Taylor's hypothesis: the time scale of component i is L_i/V).
    duration, dt : float
        Length and spacing of the grid [s].
    seed : int or numpy.random.Generator
        Randomness source (required: no hidden global state).
    sigma, length : array_like of 3 floats, optional
        Intensities [m/s] and scale lengths [m].
    altitude, wind_20ft : float, optional
        Height above ground [m] and W20 [m/s] for the MIL-F-8785C low-altitude model.
    heading : float
        Direction of flight [rad] from north: the turbulence u axis is horizontal along
        it, v to the right, w down.
    t0 : float
        First grid time [s].

    Returns
    -------
    WindField
        Zero-mean stationary turbulence, exact discrete equivalent of the Dryden filters.
    """
    sig, lng = _dryden_sigma_length(airspeed, sigma, length, altitude, wind_20ft)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = _grid(duration, dt, t0).size
    turb, _draws = _dryden_series(sig, lng, airspeed, dt, n, rng)
    rot = _heading_rotation(heading)
    return WindField(t0, dt, turb @ rot.T)
