"""Assemble a vehicle's aerodynamic surfaces into packed tables and compiled load kernels.

:func:`build_aero` validates every surface of a vehicle (raising
:class:`~ornithopter.errors.VehicleError` with the file and a field such as
``surfaces[1].chord_root``) and packs the active ones into :class:`AeroTables`, a
NamedTuple of arrays that compiled code passes to :func:`aero_wrenches_k`. The output is
one wrench per body, ``(n_b, 6) = [F; M]`` in that body's own axes with M about the body
frame origin, which the multibody kernels turn into generalized forces
``a = sum_b J_b^T [F; M]`` (``ornithopter.multibody.kernels.generalized_force_k``).

Surface kinds and their parameters (all SI, angles in radians):

``strip_wing`` (:mod:`ornithopter.aero.strip`)
    ``root``, ``tip`` (3,) leading-edge points in the wing body frame [m]; ``chord_root``,
    ``chord_tip`` [m]; ``n_strips`` (>= 8, default 8); ``chord_direction`` (3,) leading to
    trailing edge (default (-1, 0, 0)); section: ``lift_slope`` [1/rad] (default Helmbold's
    slope for ``aspect_ratio``), ``aspect_ratio`` (default ``2 b^2 / S`` of the mirrored
    pair, b the root-to-tip span and S the planform area of this surface), ``alpha_zero``,
    ``cd0`` (0.02), ``cd90`` (1.98), ``alpha_stall`` (0.26), ``stall_width`` (0.08),
    ``cm0`` (0), ``k_drag`` (default ``1 / (pi e AR)``, e = 0.9); twist ``twist_mean``,
    ``twist_amplitude``, ``twist_phase`` (0); ``added_mass`` (false); ``active`` (true).
``flat_plate`` (:mod:`ornithopter.aero.tail`)
    ``leading_edge`` (3,) midpoint [m]; ``chord``, ``span`` [m]; ``chord_direction``
    (default (-1, 0, 0)); ``normal`` (default (0, 0, -1), made orthogonal to the chord);
    ``cn_alpha`` (default ``pi AR / 2``), ``cd90`` (1.17), ``cd0`` (0.02); ``active``.
``regression`` (:mod:`ornithopter.aero.regression`)
    ``reference_area`` [m^2], ``reference_length`` [m], ``reference_point`` (3,) [m]
    (default origin), ``rate_scaling`` ("dimensional" or "normalized"), ``coefficients``
    (a table of output -> table of term -> value), ``note`` (free text); ``active``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from ornithopter.aero._params import ParamReader
from ornithopter.aero.regression import OUTPUTS, REGRESSORS, parse_terms, regression_loads_k
from ornithopter.aero.sections import N_SECTION, helmbold_slope
from ornithopter.aero.strip import (
    N_STRIP,
    strip_added_mass_k,
    strip_loads_k,
    strip_wrenches_add_k,
)
from ornithopter.aero.tail import N_PLATE, plate_loads_k, plate_wrenches_add_k
from ornithopter.errors import ModelError, VehicleError
from ornithopter.vehicle.model import Surface, Vehicle

__all__ = [
    "SURFACE_KINDS",
    "AeroLoads",
    "AeroModel",
    "AeroTables",
    "aero_wrenches_add_k",
    "aero_wrenches_k",
    "build_aero",
    "validate_surfaces",
    "wind_in_bodies_k",
]

SURFACE_KINDS = ("strip_wing", "flat_plate", "regression")


class AeroTables(NamedTuple):
    """Packed surface tables for the compiled kernels (see the kernel modules for columns)."""

    s_body: np.ndarray  # (n_s,) int64
    s_tab: np.ndarray  # (n_s, N_STRIP)
    p_body: np.ndarray  # (n_p,) int64
    p_tab: np.ndarray  # (n_p, N_PLATE)
    r_body: np.ndarray  # (n_r,) int64
    r_geo: np.ndarray  # (n_r, 6)
    r_exp: np.ndarray  # (n_r, n_terms_max, len(REGRESSORS)) int64
    r_coef: np.ndarray  # (n_r, n_terms_max, 6)
    r_nterm: np.ndarray  # (n_r,) int64


# Hot kernels of the flight RHS: no Python division checks (divisors are validated or
# guarded), FMA contraction and reciprocal multiplication allowed, NaN/inf semantics kept.
_OPTS = {"cache": True, "error_model": "numpy", "fastmath": {"contract", "arcp", "nsz"}}

@njit(cache=True)
def wind_in_bodies_k(R_fb: np.ndarray, C_nb: np.ndarray, wind_ned: np.ndarray) -> np.ndarray:
    """Wind ``wind_ned`` (3,) [m/s] -> each body's axes (n_b, 3): ``R_fb[b]^T C_nb^T w``.

    ``R_fb`` (n_b, 3, 3): body orientations in the fuselage frame (``body_poses_k``);
    ``C_nb`` (3, 3): fuselage to NED (DESIGN.md).
    """
    wf = np.zeros(3)
    for i in range(3):
        for j in range(3):
            wf[i] += C_nb[j, i] * wind_ned[j]
    n = R_fb.shape[0]
    out = np.zeros((n, 3))
    for b in range(n):
        for i in range(3):
            s = 0.0
            for j in range(3):
                s += R_fb[b, j, i] * wf[j]
            out[b, i] = s
    return out


@njit(**_OPTS)
def aero_wrenches_k(tab: AeroTables, body_vel: np.ndarray, wind_b: np.ndarray, rho: float,
                    phase: float, wing_angle: float, wing_rate: float) -> np.ndarray:
    """Compiled aerodynamic wrenches of all active surfaces, per body (n_b, 6).

    Parameters
    ----------
    tab : AeroTables
    body_vel : (n_b, 6)
        Body-frame-origin velocity [m/s] and angular velocity [rad/s], body axes
        (``ornithopter.multibody.kernels.body_velocities_k``).
    wind_b : (n_b, 3)
        Wind in body axes [m/s] (:func:`wind_in_bodies_k`).
    rho : float
        Air density [kg/m^3].
    phase : float
        Stroke phase [-] (wing twist).
    wing_angle, wing_rate : float
        Mean wing angle [rad] and rate [rad/s] (regression models only).

    Returns
    -------
    (n_b, 6)
        ``[F; M]`` per body in its own axes [N, N m], M about the body frame origin.
    """
    n_b = body_vel.shape[0]
    out = np.zeros((n_b, 6))
    aero_wrenches_add_k(tab, body_vel, wind_b, rho, phase, wing_angle, wing_rate, out)
    return out


@njit(inline="always", **_OPTS)
def aero_wrenches_add_k(tab: AeroTables, body_vel: np.ndarray, wind_b: np.ndarray,
                        rho: float, phase: float, wing_angle: float, wing_rate: float,
                        out: np.ndarray) -> None:
    """:func:`aero_wrenches_k` added into the caller's ``out`` (n_b, 6) [N, N m].

    ``tab``, ``body_vel`` (n_b, 6) [m/s, rad/s], ``wind_b`` (n_b, 3) [m/s], ``rho``
    [kg/m^3], ``phase`` [-], ``wing_angle`` [rad] and ``wing_rate`` [rad/s] as in
    :func:`aero_wrenches_k`. Allocation-free unless a regression surface is active (its
    loads are a small table).
    """
    strip_wrenches_add_k(tab.s_body, tab.s_tab, body_vel, wind_b, rho, phase, out)
    plate_wrenches_add_k(tab.p_body, tab.p_tab, body_vel, wind_b, rho, out)
    if tab.r_geo.shape[0] == 0:
        return
    r = regression_loads_k(tab.r_body, tab.r_geo, tab.r_exp, tab.r_coef, tab.r_nterm,
                           body_vel, wind_b, rho, wing_angle, wing_rate)
    for k in range(r.shape[0]):
        for i in range(6):
            out[tab.r_body[k], i] += r[k, i]


@dataclass(frozen=True)
class AeroLoads:
    """Aerodynamic loads at one instant.

    Attributes
    ----------
    wrenches : (n_b, 6)
        Per body ``[F; M]`` in its axes [N, N m], M about the body frame origin.
    surface_wrenches : (n_surfaces, 6)
        The same per active surface (in its body's axes, about that body's origin).
    strip_force, strip_moment : (n_s, 3)
        Per strip force [N] and pure section moment about the quarter chord [N m].
    strip_alpha, strip_speed : (n_s,)
        Angle of attack incl. twist [rad]; chordwise-plane airspeed [m/s].
    plate_alpha, plate_beta, plate_speed : (n_p,)
        alpha_t, beta_t [rad] and local airspeed [m/s] of each flat plate.
    """

    wrenches: np.ndarray
    surface_wrenches: np.ndarray
    strip_force: np.ndarray
    strip_moment: np.ndarray
    strip_alpha: np.ndarray
    strip_speed: np.ndarray
    plate_alpha: np.ndarray
    plate_beta: np.ndarray
    plate_speed: np.ndarray


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class AeroModel:
    """The active aerodynamic surfaces of a vehicle, packed for the compiled kernels.

    Attributes
    ----------
    tables : AeroTables
        Arrays for :func:`aero_wrenches_k` (read-only).
    n_bodies : int
        Number of bodies of the vehicle.
    surfaces : tuple of str
        Names of the active surfaces, in file order.
    kinds : tuple of str
        Their kinds.
    bodies : tuple of int
        Their body indices.
    strip_surface, plate_surface, regression_surface : numpy.ndarray
        Index into ``surfaces`` of each strip, plate and regression row.
    """

    tables: AeroTables
    n_bodies: int
    surfaces: tuple[str, ...]
    kinds: tuple[str, ...]
    bodies: tuple[int, ...]
    strip_surface: np.ndarray
    plate_surface: np.ndarray
    regression_surface: np.ndarray

    def _check(self, body_vel, wind_b) -> tuple[np.ndarray, np.ndarray]:
        bv = np.ascontiguousarray(body_vel, dtype=float)
        if bv.shape != (self.n_bodies, 6) or not np.all(np.isfinite(bv)):
            raise ModelError(f"body_vel must be finite with shape ({self.n_bodies}, 6), "
                             f"got {bv.shape}")
        if wind_b is None:
            wb = np.zeros((self.n_bodies, 3))
        else:
            wb = np.ascontiguousarray(wind_b, dtype=float)
            if wb.shape != (self.n_bodies, 3) or not np.all(np.isfinite(wb)):
                raise ModelError(f"wind_b must be finite with shape ({self.n_bodies}, 3)")
        return bv, wb

    def wrenches(self, body_vel: np.ndarray, *, rho: float, wind_b: np.ndarray | None = None,
                 phase: float = 0.0, wing_angle: float = 0.0,
                 wing_rate: float = 0.0) -> np.ndarray:
        """Per-body wrenches (n_b, 6) [N, N m] (validated wrapper of :func:`aero_wrenches_k`).

        Parameters
        ----------
        body_vel : (n_b, 6)
            Body-frame-origin velocity [m/s] and angular velocity [rad/s], body axes.
        rho : float
            Air density [kg/m^3].
        wind_b : (n_b, 3), optional
            Wind in body axes [m/s] (default still air).
        phase : float
            Stroke phase [-] (wing twist).
        wing_angle, wing_rate : float
            Mean wing angle [rad] and rate [rad/s] (regression models).
        """
        bv, wb = self._check(body_vel, wind_b)
        if not (np.isfinite(rho) and rho >= 0):
            raise ModelError(f"rho must be non-negative, got {rho}")
        return aero_wrenches_k(self.tables, bv, wb, float(rho), float(phase),
                               float(wing_angle), float(wing_rate))

    def loads(self, body_vel: np.ndarray, *, rho: float, wind_b: np.ndarray | None = None,
              phase: float = 0.0, wing_angle: float = 0.0,
              wing_rate: float = 0.0) -> AeroLoads:
        """Loads with the per-surface and per-strip detail (for logs and tests).

        Parameters as :meth:`wrenches`: ``body_vel`` (n_b, 6) [m/s, rad/s] body axes,
        ``rho`` [kg/m^3], ``wind_b`` (n_b, 3) [m/s], ``phase`` [-], ``wing_angle`` [rad],
        ``wing_rate`` [rad/s].
        """
        bv, wb = self._check(body_vel, wind_b)
        if not (np.isfinite(rho) and rho >= 0):
            raise ModelError(f"rho must be non-negative, got {rho}")
        t = self.tables
        s = strip_loads_k(t.s_body, t.s_tab, bv, wb, float(rho), float(phase))
        p = plate_loads_k(t.p_body, t.p_tab, bv, wb, float(rho))
        r = regression_loads_k(t.r_body, t.r_geo, t.r_exp, t.r_coef, t.r_nterm, bv, wb,
                               float(rho), float(wing_angle), float(wing_rate))
        surf = np.zeros((len(self.surfaces), 6))
        rq = t.s_tab[:, 0:3]
        strip_w = np.concatenate([s[:, :3], s[:, 3:6] + np.cross(rq, s[:, :3])], axis=1)
        np.add.at(surf, self.strip_surface, strip_w)
        np.add.at(surf, self.plate_surface, p[:, :6])
        np.add.at(surf, self.regression_surface, r)
        wr = np.zeros((self.n_bodies, 6))
        np.add.at(wr, np.asarray(self.bodies, dtype=np.int64), surf)
        return AeroLoads(wr, surf, s[:, :3], s[:, 3:6], s[:, 6], s[:, 7], p[:, 6], p[:, 7],
                         p[:, 8])

    def added_mass(self, *, rho: float) -> np.ndarray:
        """Added-mass matrices (n_b, 6, 6) of the strip wings [kg, kg m, kg m^2] at air
        density ``rho`` [kg/m^3].

        See :func:`ornithopter.aero.strip.strip_added_mass_k` and the strip module notes
        on how the flight model includes them (mass matrix and bias, no implicit loop).
        """
        if not (np.isfinite(rho) and rho >= 0):
            raise ModelError(f"rho must be non-negative, got {rho}")
        return strip_added_mass_k(self.tables.s_body, self.tables.s_tab, float(rho),
                                  self.n_bodies)


# ---------------------------------------------------------------- validation and packing

def _strip_rows(rd: ParamReader) -> np.ndarray:
    root = rd.array("root", (3,))
    tip = rd.array("tip", (3,))
    c_r = rd.float("chord_root", lo=0.0, lo_open=True)
    c_t = rd.float("chord_tip", lo=0.0, lo_open=True)
    n = rd.int("n_strips", 8, lo=8)
    e_c = rd.unit("chord_direction", (-1.0, 0.0, 0.0))
    d = tip - root
    d_perp = d - (d @ e_c) * e_c
    span = float(np.linalg.norm(d_perp))
    if span < 1e-9:
        raise rd.fail("tip", "root and tip leading edges must be apart across the chord")
    e_s = d_perp / span
    e_n = np.cross(e_c, e_s)
    if e_n[2] > 0:  # choose the normal pointing up (-z) in the wing frame
        e_n = -e_n
    e_p = np.cross(e_n, e_c)
    area = 0.5 * (c_r + c_t) * span
    ar_default = 2.0 * span**2 / area
    ar = rd.float("aspect_ratio", ar_default, lo=0.0, lo_open=True)
    slope = rd.float("lift_slope", helmbold_slope(ar), lo=0.0, lo_open=True)
    a_stall = rd.float("alpha_stall", 0.26, lo=0.0, lo_open=True, hi=1.2)
    width = rd.float("stall_width", 0.08, lo=0.0, lo_open=True)
    if width >= a_stall or a_stall + width >= math.pi / 2:
        raise rd.fail("stall_width", f"need 0 < stall_width < alpha_stall and alpha_stall + "
                                     f"stall_width < pi/2; got {width} with {a_stall}")
    section = [
        slope,
        rd.float("alpha_zero", 0.0, lo=-0.5, hi=0.5),
        rd.float("cd0", 0.02, lo=0.0),
        rd.float("cd90", 1.98, lo=0.0),
        a_stall,
        width,
        rd.float("cm0", 0.0, lo=-1.0, hi=1.0),
        rd.float("k_drag", 1.0 / (math.pi * 0.9 * ar), lo=0.0),
    ]
    tw_mean = rd.float("twist_mean", 0.0, lo=-1.5, hi=1.5)
    tw_amp = rd.float("twist_amplitude", 0.0, lo=-1.5, hi=1.5)
    tw_phase = rd.float("twist_phase", 0.0)
    added = rd.bool("added_mass", False)
    rows = np.zeros((n, N_STRIP))
    for k in range(n):
        eta = (k + 0.5) / n
        le = root + eta * d
        c = c_r + eta * (c_t - c_r)
        row = rows[k]
        row[0:3] = le + 0.25 * c * e_c
        row[3:6], row[6:9], row[9:12], row[12:15] = e_c, e_n, e_s, e_p
        row[15:18] = le + 0.5 * c * e_c
        row[18], row[19], row[20] = c, span / n, eta
        row[21], row[22], row[23], row[24] = tw_mean, tw_amp, tw_phase, float(added)
        row[25:25 + N_SECTION] = section
        row[33], row[34] = math.cos(section[1]), math.sin(section[1])
        row[35], row[36] = math.sin(a_stall - width), math.sin(a_stall + width)
        row[37], row[38] = tw_amp * math.cos(tw_phase), tw_amp * math.sin(tw_phase)
        row[39], row[40] = (0.0 if k == 0 else 1.0), 1.0 / n
    return rows


def _plate_row(rd: ParamReader) -> np.ndarray:
    le = rd.array("leading_edge", (3,))
    chord = rd.float("chord", lo=0.0, lo_open=True)
    span = rd.float("span", lo=0.0, lo_open=True)
    e_c = rd.unit("chord_direction", (-1.0, 0.0, 0.0))
    n0 = rd.unit("normal", (0.0, 0.0, -1.0))
    n_perp = n0 - (n0 @ e_c) * e_c
    if np.linalg.norm(n_perp) < 1e-6:
        raise rd.fail("normal", "must not be parallel to chord_direction")
    e_n = n_perp / np.linalg.norm(n_perp)
    ar = span / chord
    row = np.zeros(N_PLATE)
    row[0:3], row[3:6], row[6:9] = le, e_c, e_n
    row[9:12] = le + 0.5 * chord * e_c
    row[12], row[13] = chord, chord * span
    row[14] = rd.float("cn_alpha", math.pi * ar / 2.0, lo=0.0)
    row[15] = rd.float("cd90", 1.17, lo=0.0)
    row[16] = rd.float("cd0", 0.02, lo=0.0)
    return row


def _regression_rows(rd: ParamReader) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    geo = np.zeros(6)
    geo[0:3] = rd.array("reference_point", (3,), (0.0, 0.0, 0.0))
    geo[3] = rd.float("reference_area", lo=0.0, lo_open=True)
    geo[4] = rd.float("reference_length", lo=0.0, lo_open=True)
    geo[5] = float(rd.str("rate_scaling", choices=("dimensional", "normalized"))
                   == "normalized")
    rd.str("note", "")
    coefs = rd.table("coefficients")
    terms: dict[tuple[int, ...], np.ndarray] = {}
    for out_name, table in coefs.items():
        if out_name not in OUTPUTS:
            raise rd.fail(f"coefficients.{out_name}",
                          f"unknown output {out_name!r} (known: {', '.join(OUTPUTS)})")
        if not hasattr(table, "items"):
            raise rd.fail(f"coefficients.{out_name}", "must be a table of term = value")
        for key, value in table.items():
            f = f"coefficients.{out_name}.{key}"
            try:
                exps = tuple(int(e) for e in parse_terms(str(key)))
            except ModelError as exc:
                raise rd.fail(f, str(exc)) from None
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise rd.fail(f, f"must be a finite number, got {value!r}")
            terms.setdefault(exps, np.zeros(6))[OUTPUTS.index(out_name)] += float(value)
    exp = np.array(list(terms.keys()), dtype=np.int64).reshape(-1, len(REGRESSORS))
    coef = np.array(list(terms.values()), dtype=float).reshape(-1, 6)
    return geo, exp, coef


def _surface_rows(surface: Surface, index: int, source: str):
    rd = ParamReader(surface.params, file=source, prefix=f"surfaces[{index}]")
    if surface.kind not in SURFACE_KINDS:
        raise VehicleError(f"unknown surface kind {surface.kind!r} "
                           f"(known: {', '.join(SURFACE_KINDS)})", file=source or None,
                           field=f"surfaces[{index}].kind")
    active = rd.bool("active", True)
    if surface.kind == "strip_wing":
        rows = _strip_rows(rd)
    elif surface.kind == "flat_plate":
        rows = _plate_row(rd)
    else:
        rows = _regression_rows(rd)
    rd.finish()
    return active, rows


def validate_surfaces(vehicle: Vehicle) -> None:
    """Check every surface's kind and parameters (active or not).

    Raises
    ------
    VehicleError
        Naming ``vehicle.source`` and the field, e.g. ``surfaces[1].chord_root``.

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle whose ``surfaces`` are checked.
    """
    for i, s in enumerate(vehicle.surfaces):
        _surface_rows(s, i, vehicle.source)


def build_aero(vehicle: Vehicle, *, surfaces: Sequence[str] | None = None) -> AeroModel:
    """Validate a vehicle's surfaces and pack the chosen ones for the compiled kernels.

    Parameters
    ----------
    vehicle : Vehicle
    surfaces : sequence of str, optional
        Names of the surfaces to use; default: every surface with ``active = true``
        (the default). All surfaces are validated either way.

    Returns
    -------
    AeroModel

    Raises
    ------
    VehicleError
        On an invalid surface, or an unknown name in ``surfaces``.
    """
    names = [s.name for s in vehicle.surfaces]
    if surfaces is not None:
        surfaces = tuple(surfaces)
        for nm in surfaces:
            if nm not in names:
                raise VehicleError(f"no surface named {nm!r} (have: {', '.join(names)})",
                                   file=vehicle.source or None, field="surfaces")
    chosen, kinds, bodies = [], [], []
    s_rows, s_body, s_surf = [], [], []
    p_rows, p_body, p_surf = [], [], []
    r_geo, r_exp, r_coef, r_body, r_surf = [], [], [], [], []
    for i, s in enumerate(vehicle.surfaces):
        active, rows = _surface_rows(s, i, vehicle.source)
        use = (s.name in surfaces) if surfaces is not None else active
        if not use:
            continue
        j = len(chosen)
        chosen.append(s.name)
        kinds.append(s.kind)
        bodies.append(s.body)
        if s.kind == "strip_wing":
            s_rows.append(rows)
            s_body += [s.body] * rows.shape[0]
            s_surf += [j] * rows.shape[0]
        elif s.kind == "flat_plate":
            p_rows.append(rows[None, :])
            p_body.append(s.body)
            p_surf.append(j)
        else:
            geo, exp, coef = rows
            r_geo.append(geo)
            r_exp.append(exp)
            r_coef.append(coef)
            r_body.append(s.body)
            r_surf.append(j)
    n_t = max([e.shape[0] for e in r_exp], default=0)
    n_r = len(r_geo)
    exp_arr = np.zeros((n_r, max(n_t, 1), len(REGRESSORS)), dtype=np.int64)
    coef_arr = np.zeros((n_r, max(n_t, 1), 6))
    for i, (e, c) in enumerate(zip(r_exp, r_coef, strict=True)):
        exp_arr[i, :e.shape[0]] = e
        coef_arr[i, :c.shape[0]] = c
    tables = AeroTables(
        s_body=_ro(np.array(s_body, dtype=np.int64)),
        s_tab=_ro(np.concatenate(s_rows) if s_rows else np.zeros((0, N_STRIP))),
        p_body=_ro(np.array(p_body, dtype=np.int64)),
        p_tab=_ro(np.concatenate(p_rows) if p_rows else np.zeros((0, N_PLATE))),
        r_body=_ro(np.array(r_body, dtype=np.int64)),
        r_geo=_ro(np.array(r_geo).reshape(n_r, 6)),
        r_exp=_ro(exp_arr),
        r_coef=_ro(coef_arr),
        r_nterm=_ro(np.array([e.shape[0] for e in r_exp], dtype=np.int64)),
    )
    return AeroModel(tables, len(vehicle.bodies), tuple(chosen), tuple(kinds), tuple(bodies),
                     _ro(np.array(s_surf, dtype=np.int64)), _ro(np.array(p_surf, dtype=np.int64)),
                     _ro(np.array(r_surf, dtype=np.int64)))
