"""Periodic trim of the flight model: the stroke-synchronous orbit of steady mean flight.

A flapping vehicle has no equilibrium in steady flight: its trim is a periodic orbit
(SPEC §7; Grauer & Hubbard 2013, ch. 7; Dietl & Garcia 2008, "Stability in ornithopter
longitudinal flight dynamics", J. Guid. Control Dyn. 31(4)). With the crank phase as a
state the flight model is autonomous, so the stroke period T is an unknown, fixed by the
throttle through the drive's steady state (f = f_cmd(throttle), T = 1 / f).

Unknowns
    The non-position states at crank phase 0 (attitude as roll and pitch with the heading
    fixed at 0; u v w p q r; the flapping frequency; the servo states), the controls and
    the period T. With ``segments = K > 1`` (multiple shooting) also the full state at the
    start of each further segment (attitude as a 3-parameter body-axis rotation vector
    about a reference quaternion, re-based after each accepted step).
Residuals
    Continuity between segments; periodicity over one stroke of every non-position state:
    the attitude error log((q_z(ψ̇ T) ⊗ q_0)^-1 ⊗ q(T)) (the heading advances by ψ̇ T in a
    turn), u v w p q r, flapping frequency, crank phase (φ(T) = φ(0) + 1) and the servo
    states; plus the mean airspeed and the mean flight-path angle over the stroke.
Solver
    Levenberg–Marquardt (Marquardt 1963, with Marquardt's diagonal scaling; a damped Newton
    iteration as λ → 0) on a forward-difference Jacobian of the shooting map, which is the
    monodromy of the variational equations bordered with the control and period columns
    (Seydel, *Practical Bifurcation and Stability Analysis*, 3rd ed., §7.3). Each shooting
    evaluation integrates the compiled RK4 (:func:`ornithopter.sim.flight.rk4_k`) with
    ``n_steps`` steps per stroke, dt = T / n_steps, so the orbit closes exactly on the
    integration grid. Symmetric (longitudinal) flight fixes the lateral unknowns at zero and
    drops the lateral residuals (the model keeps lateral states at zero exactly under
    mirror-symmetric inputs).

Definitions (all in still air)
    Mean airspeed V̄: the stroke mean of |(u, v, w)| of the reference point. Mean
    flight-path angle γ̄ = atan2(−Δz / T, V̄_h), with Δz the altitude change over one stroke
    and V̄_h the stroke mean of the horizontal ground speed. Turn rate ψ̇ [rad/s]: the heading
    advance per stroke divided by T.

The averaged (cycle-mean) trim :func:`averaged_trim` freezes the body state (constant
u v w p q r, attitude) and drives the crank through one stroke at f_cmd(throttle); it asks
that the stroke means of the six fuselage accelerations vanish (the quasi-steady averaged
model, SPEC §7; Deng, Schenato & Sastry 2006 averaging of flapping flight).
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numba import njit

from ornithopter.errors import ModelError, OrnithopterWarning, TrimError
from ornithopter.log import FlightLog
from ornithopter.rotations import (
    quat_conjugate,
    quat_from_rotvec,
    quat_multiply,
    quat_to_dcm,
    quat_to_rotvec,
)
from ornithopter.sim.flight import N_BASE, FlightModel, flight_rhs_k, rk4_k

__all__ = [
    "DEFAULT_AIRSPEED",
    "AveragedTrim",
    "PeriodicTrim",
    "TrimMap",
    "TrimResidual",
    "averaged_trim",
    "lateral_mask",
    "trim",
    "trim_map",
]

#: Default trim airspeed [m/s] of :func:`trim`. The calibrated default vehicle
#: (scripts/calibrate_default_vehicle.py, whose flight stage measures the book's pitch-rate
#: and heave-acceleration oscillations in this trim) trims in level flight from about 7.75
#: to 10 m/s (below 7.75 m/s the continuation finds no level orbit, a turning point of
#: the trim branch; above 10 m/s the throttle runs out), near the book's regime of a few
#: m/s (SPEC §2). At 8 m/s it flaps at 5.5 Hz with mean alpha about 0.006 rad: the wing
#: sections (0.1 rad incidence) lift, and the tail pushes down (elevator trailing edge
#: up) because the CoM lies ahead of the wings' force centre. See :func:`trim_map`.
DEFAULT_AIRSPEED = 8.0

#: Default RK4 steps per stroke (dt = T / n_steps).
DEFAULT_STEPS = 128

#: Default altitude [m] of the trim (ISA density unless the model freezes it).
DEFAULT_ALTITUDE = 10.0

_G0 = 9.80665



# ---------------------------------------------------------------------- results
@dataclass(frozen=True)
class TrimResidual:
    """The residual of a trim at its solution.

    Attributes
    ----------
    norm : float
        Euclidean norm of ``vector`` (mixed units: rad, m/s, rad/s, Hz, cycles).
    vector : ndarray
        The per-equation residuals (the active ones; lateral rows dropped in symmetric trim).
    names : tuple of str
        Name of each equation (e.g. ``"periodic:u"``, ``"continuity1:w"``, ``"airspeed"``).
    """

    norm: float
    vector: np.ndarray
    names: tuple[str, ...]

    def as_dict(self) -> dict[str, float]:
        """Residuals by equation name."""
        return dict(zip(self.names, (float(v) for v in self.vector), strict=True))


@dataclass(frozen=True, eq=False)
class PeriodicTrim:
    """A periodic trim: the stroke-synchronous orbit of steady mean flight (SPEC §7).

    Attributes
    ----------
    controls : mapping
        Control settings by input name (throttle [0-1], servo commands [rad]).
    state0 : ndarray, shape (n_x,)
        State at crank (stroke) phase 0, ``model.state_names`` (position (0, 0, -altitude),
        heading 0).
    period : float
        Stroke period T [s] = 1 / flapping frequency.
    frequency : float
        Flapping frequency [Hz].
    residual : TrimResidual
        Residual at the solution.
    orbit : FlightLog
        One stroke of the orbit from :func:`ornithopter.simulate` on the same grid (n_steps
        + 1 samples, the last one at phase 1), plus ideal (noise-free, unfiltered) IMU
        channels ``gyro_*`` and ``acc_*`` (specific force at the IMU location).
    states : ndarray, shape (n_steps + 1, n_x)
        The orbit's states.
    iterations : int
        Levenberg–Marquardt iterations.
    mean_airspeed : float
        Stroke-mean airspeed [m/s].
    mean_climb : float
        Mean flight-path angle [rad].
    turn_rate : float
        Mean turn rate [rad/s] (heading advance / T).
    airspeed, climb : float
        The requested flight condition [m/s, rad].
    altitude : float
        Altitude of the start [m].
    symmetric : bool
        Whether the lateral unknowns were fixed at zero.
    n_steps : int
        RK4 steps per stroke.
    segments : int
        Shooting segments per stroke.
    wall_time : float
        Solver wall time [s].
    input_names : tuple of str
        Names of the controls in ``model.input_names`` order (the order of :attr:`u`).
    """

    controls: Mapping[str, float]
    state0: np.ndarray
    period: float
    frequency: float
    residual: TrimResidual
    orbit: FlightLog
    states: np.ndarray
    iterations: int
    mean_airspeed: float
    mean_climb: float
    turn_rate: float
    airspeed: float
    climb: float
    altitude: float
    symmetric: bool
    n_steps: int
    segments: int
    wall_time: float
    input_names: tuple[str, ...] = field(default=())

    @property
    def u(self) -> np.ndarray:
        """The controls as a vector in ``input_names`` order."""
        return np.array([self.controls[k] for k in self.input_names])


@dataclass(frozen=True, eq=False)
class AveragedTrim:
    """A cycle-mean (averaged) trim: stroke-mean fuselage accelerations at a frozen body state.

    Attributes
    ----------
    controls : mapping
        Control settings by input name.
    state : ndarray, shape (n_x,)
        The frozen state (crank phase 0, flapping frequency f_cmd(throttle)).
    alpha, beta : float
        Angle of attack and sideslip of the reference point [rad].
    roll, pitch : float
        Euler angles [rad] (heading 0).
    frequency : float
        Flapping frequency [Hz].
    mean_accel : ndarray, shape (6,)
        Stroke-mean (u̇, v̇, ẇ, ṗ, q̇, ṙ) at the solution [m/s², rad/s²].
    residual : float
        Norm of the residual vector.
    iterations : int
    airspeed, climb, turn_rate : float
        The flight condition [m/s, rad, rad/s].
    """

    controls: Mapping[str, float]
    state: np.ndarray
    alpha: float
    beta: float
    roll: float
    pitch: float
    frequency: float
    mean_accel: np.ndarray
    residual: float
    iterations: int
    airspeed: float
    climb: float
    turn_rate: float
    input_names: tuple[str, ...] = field(default=())

    @property
    def u(self) -> np.ndarray:
        """The controls as a vector in ``input_names`` order."""
        return np.array([self.controls[k] for k in self.input_names])


@dataclass(frozen=True, eq=False)
class TrimMap:
    """Periodic trims over a range of airspeeds (:func:`trim_map`).

    Attributes
    ----------
    airspeeds : ndarray
        Requested airspeeds [m/s] (those that trimmed).
    trims : tuple of PeriodicTrim
    controls : mapping of str to ndarray
        Each control against airspeed.
    pitch : ndarray
        Pitch angle at phase 0 [rad].
    frequency : ndarray
        Flapping frequency [Hz].
    failed : tuple of float
        Airspeeds at which no trim was found.
    """

    airspeeds: np.ndarray
    trims: tuple[PeriodicTrim, ...]
    controls: Mapping[str, np.ndarray]
    pitch: np.ndarray
    frequency: np.ndarray
    failed: tuple[float, ...]


# ---------------------------------------------------------------------- helpers
def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _qz(angle: float) -> np.ndarray:
    return np.array([math.cos(angle / 2.0), 0.0, 0.0, math.sin(angle / 2.0)])


def _euler_quat(phi: float, theta: float) -> np.ndarray:
    """q_nb of 3-2-1 Euler angles (ψ = 0, θ, φ)."""
    cp, sp = math.cos(phi / 2.0), math.sin(phi / 2.0)
    ct, st = math.cos(theta / 2.0), math.sin(theta / 2.0)
    return np.array([ct * cp, ct * sp, st * cp, -st * sp])


def _qlog_err(q_ref: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Body-axis rotation vector of q_ref^-1 ⊗ q [rad]."""
    return quat_to_rotvec(quat_multiply(quat_conjugate(q_ref), q))


def _quat_euler_rp(q: np.ndarray) -> tuple[float, float, float]:
    q0, q1, q2, q3 = q
    phi = math.atan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2))
    theta = math.asin(max(-1.0, min(1.0, 2 * (q0 * q2 - q3 * q1))))
    psi = math.atan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3))
    return phi, theta, psi


def lateral_mask(model: FlightModel) -> np.ndarray:
    """Which servos are lateral (their joint axis, at zero angles, is not the body y axis).

    Returns
    -------
    ndarray of bool, shape (n_servos,)
    """
    veh = model.vehicle
    rots = [np.eye(3)]
    axes = [np.zeros(3)]
    for b in veh.bodies[1:]:
        Rp = rots[b.parent]
        axes.append(Rp @ np.asarray(b.joint.axis, float))
        rots.append(Rp @ np.asarray(b.joint.rotation, float))
    out = []
    for s in model.actuators.servos:
        ax = axes[s.joint + 1]
        out.append(abs(ax[1]) < 0.9 * np.linalg.norm(ax))
    return np.array(out, dtype=bool)


def _check_model(model: Any) -> FlightModel:
    if not isinstance(model, FlightModel):
        raise ModelError(f"model must be a FlightModel, got {type(model).__name__}")
    return model


def _finite(name: str, value: Any, *, lo: float | None = None, hi: float | None = None) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ModelError(f"{name} must be finite and in [{lo}, {hi}], got {value!r}")
    return v


# ---------------------------------------------------------------------- LM solver
@dataclass(frozen=True)
class _LMResult:
    z: np.ndarray
    r: np.ndarray
    iterations: int
    converged: bool
    message: str


def _levenberg_marquardt(fun, jac, z0, *, tol, max_iter, on_accept=None):
    """Levenberg–Marquardt with Marquardt's scaling D = diag(JᵀJ) (Marquardt 1963).

    ``fun(z) -> r`` (None when the evaluation fails, e.g. the orbit diverged), ``jac(z, r)
    -> J``; ``on_accept(z) -> z`` re-bases manifold coordinates after an accepted step.
    """
    z = z0.copy()
    r = fun(z)
    if r is None:
        return _LMResult(z, np.full(1, np.inf), 0, False, "the initial guess diverged")
    lam = 1e-3
    f = float(r @ r)
    it = 0
    while it < max_iter:
        if math.sqrt(f) <= tol:
            return _LMResult(z, r, it, True, "converged")
        it += 1
        J = jac(z, r)
        JtJ = J.T @ J
        g = J.T @ r
        d = np.maximum(np.diag(JtJ), 1e-12 * max(1.0, float(np.max(np.diag(JtJ)))))
        accepted = False
        # 1) the (Gauss-)Newton step with backtracking (damped Newton)
        try:
            newton = np.linalg.lstsq(J, -r, rcond=None)[0]
        except np.linalg.LinAlgError:  # pragma: no cover - lstsq of finite J
            newton = None
        if newton is not None and np.all(np.isfinite(newton)):
            for a in (1.0, 0.5, 0.25):
                zt = z + a * newton
                rt = fun(zt)
                if rt is not None and np.all(np.isfinite(rt)) and float(rt @ rt) < f:
                    z, r, f = zt, rt, float(rt @ rt)
                    accepted = True
                    break
        # 2) otherwise Levenberg-Marquardt steps of increasing damping
        for _ in range(0 if accepted else 30):
            try:
                step = np.linalg.solve(JtJ + lam * np.diag(d), -g)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            zt = z + step
            rt = fun(zt)
            if rt is not None and np.all(np.isfinite(rt)):
                ft = float(rt @ rt)
                if ft < f:
                    z, r, f = zt, rt, ft
                    lam = max(lam / 5.0, 1e-12)
                    accepted = True
                    break
            lam *= 8.0
        if accepted and on_accept is not None:
            z = on_accept(z)
        if not accepted:
            return _LMResult(z, r, it, False, "no step reduced the residual "
                             f"(lambda = {lam:.3g}, stationary point of the residual norm)")
    conv = math.sqrt(f) <= tol
    return _LMResult(z, r, it, conv, "converged" if conv else
                     f"no convergence in {max_iter} iterations")


# ---------------------------------------------------------------------- the shooting problem
class _Shooting:
    """Layout, unpacking and residuals of the (multiple-)shooting trim problem (internal)."""

    def __init__(self, model: FlightModel, *, airspeed, climb, turn_rate, altitude,
                 n_steps, segments, symmetric):
        self.model = model
        self.P = model.params
        self.nx, self.nu = model.n_x, model.n_u
        self.ns = len(model.actuators.servos)
        self.V, self.gamma, self.psidot = airspeed, climb, turn_rate
        self.altitude = altitude
        self.n, self.K = n_steps, segments
        self.m = n_steps // segments
        lat_servo = lateral_mask(model)
        servo_names = model.state_names[N_BASE + 2:]
        servo_lat = [bool(lat_servo[i // 2]) for i in range(2 * self.ns)]
        # block 0: state at phase 0
        self.names0 = ["phi", "theta", "u", "v", "w", "p", "q", "r", "flap_freq", *servo_names]
        lat0 = [True, False, False, True, False, True, False, True, False, *servo_lat]
        # boundary blocks
        self.namesb = ["x", "y", "z", "dth_x", "dth_y", "dth_z", "u", "v", "w", "p", "q", "r",
                       "flap_freq", "crank_phase", *servo_names]
        latb = [False, True, False, True, False, True, False, True, False, True, False, True,
                False, False, *servo_lat]
        latu = [False, *[bool(x) for x in lat_servo]]
        self.n0, self.nb = len(self.names0), len(self.namesb)
        names = [f"s0:{s}" for s in self.names0]
        lat = list(lat0)
        for k in range(1, self.K):
            names += [f"s{k}:{s}" for s in self.namesb]
            lat += latb
        names += [f"u:{s}" for s in model.input_names] + ["period"]
        lat += [*latu, False]
        self.znames = tuple(names)
        self.zfree = ~np.array(lat) if symmetric else np.ones(len(lat), bool)
        # residual layout
        rn, rl = [], []
        rest = ["u", "v", "w", "p", "q", "r", "flap_freq", "crank_phase", *servo_names]
        rest_lat = [False, True, False, True, False, True, False, False, *servo_lat]
        for k in range(1, self.K):
            rn += [f"continuity{k}:{s}" for s in
                   ["x", "y", "z", "att_x", "att_y", "att_z", *rest]]
            rl += [False, True, False, True, False, True, *rest_lat]
        rn += [f"periodic:{s}" for s in ["att_x", "att_y", "att_z", *rest]]
        rl += [True, False, True, *rest_lat]
        rn += ["airspeed", "climb"]
        rl += [False, False]
        self.rnames_all = tuple(rn)
        self.rfree = ~np.array(rl) if symmetric else np.ones(len(rl), bool)
        if int(self.zfree.sum()) != int(self.rfree.sum()):  # pragma: no cover - layout bug
            raise AssertionError("trim layout is not square")
        self.rnames = tuple(n for n, f in zip(rn, self.rfree, strict=True) if f)
        self.qref = [np.array([1.0, 0, 0, 0]) for _ in range(self.K)]
        self.i_u = self.n0 + (self.K - 1) * self.nb
        self.i_T = self.i_u + self.nu

    # -- packing
    def pack(self, starts: Sequence[np.ndarray], u: np.ndarray, T: float) -> np.ndarray:
        z = np.zeros(len(self.znames))
        x0 = starts[0]
        phi, theta, _psi = _quat_euler_rp(x0[3:7])
        z[0], z[1] = phi, theta
        z[2:8] = x0[7:13]
        z[8] = x0[N_BASE]
        z[9:self.n0] = x0[N_BASE + 2:]
        for k in range(1, self.K):
            xs = starts[k]
            i = self.n0 + (k - 1) * self.nb
            z[i:i + 3] = xs[0:3]
            self.qref[k] = xs[3:7] / np.linalg.norm(xs[3:7])
            z[i + 6:i + self.nb] = xs[7:]
        z[self.i_u:self.i_T] = u
        z[self.i_T] = T
        return z

    def unpack(self, z: np.ndarray) -> tuple[list[np.ndarray], np.ndarray, float]:
        nx = self.nx
        x0 = np.zeros(nx)
        x0[2] = -self.altitude
        x0[3:7] = _euler_quat(z[0], z[1])
        x0[7:13] = z[2:8]
        x0[N_BASE] = z[8]
        x0[N_BASE + 1] = 0.0
        x0[N_BASE + 2:] = z[9:self.n0]
        starts = [x0]
        for k in range(1, self.K):
            i = self.n0 + (k - 1) * self.nb
            xs = np.zeros(nx)
            xs[0:3] = z[i:i + 3]
            xs[3:7] = quat_multiply(self.qref[k], quat_from_rotvec(z[i + 3:i + 6]))
            xs[7:] = z[i + 6:i + self.nb]
            starts.append(xs)
        return starts, z[self.i_u:self.i_T].copy(), float(z[self.i_T])

    def rebase(self, z: np.ndarray) -> np.ndarray:
        z = z.copy()
        starts, _u, _T = self.unpack(z)
        for k in range(1, self.K):
            i = self.n0 + (k - 1) * self.nb
            self.qref[k] = starts[k][3:7].copy()
            z[i + 3:i + 6] = 0.0
        return z

    # -- integration
    def segment(self, k: int, xs: np.ndarray, u: np.ndarray, T: float) -> np.ndarray | None:
        dt = T / self.n
        U = np.tile(u, (2 * self.m + 1, 1))
        X, ok = rk4_k(np.ascontiguousarray(xs), k * self.m * dt, dt, self.m, U, self.P)
        return X if ok else None

    def residual(self, z: np.ndarray, segs: list | None = None, *, only: int | None = None,
                 base: list | None = None) -> tuple[np.ndarray | None, list | None]:
        starts, u, T = self.unpack(z)
        if not (T > 0.0 and math.isfinite(T)):
            return None, None
        if segs is None:
            segs = []
            for k in range(self.K):
                if only is not None and base is not None and k != only:
                    segs.append(base[k])
                    continue
                X = self.segment(k, starts[k], u, T)
                if X is None:
                    return None, None
                segs.append(X)
        r = []
        for k in range(self.K - 1):
            end, nxt = segs[k][-1], starts[k + 1]
            r.append(end[0:3] - nxt[0:3])
            r.append(_qlog_err(nxt[3:7], end[3:7]))
            r.append(end[7:] - nxt[7:])
        end, x0 = segs[-1][-1], starts[0]
        q_target = quat_multiply(_qz(self.psidot * T), x0[3:7])
        r.append(_qlog_err(q_target, end[3:7]))
        dx = end[7:] - x0[7:]
        dx[N_BASE + 1 - 7] -= 1.0
        r.append(dx)
        Xall = np.concatenate([s[:-1] for s in segs])
        Vm = float(np.mean(np.linalg.norm(Xall[:, 7:10], axis=1)))
        dz = sum(float(s[-1, 2] - s[0, 2]) for s in segs)
        C = quat_to_dcm(Xall[:, 3:7])
        vel = np.einsum("nij,nj->ni", C, Xall[:, 7:10])
        Vh = float(np.mean(np.hypot(vel[:, 0], vel[:, 1])))
        gam = math.atan2(-dz / T, Vh)
        r.append(np.array([Vm - self.V, gam - self.gamma]))
        rv = np.concatenate(r)[self.rfree]
        return rv, segs

    # -- full-vector <-> free-vector
    def expand(self, zf: np.ndarray, zfull: np.ndarray) -> np.ndarray:
        z = zfull.copy()
        z[self.zfree] = zf
        return z

    def block_of(self, j: int) -> int | None:
        """Segment whose start unknown j is (None: controls or period affect all)."""
        if j < self.n0:
            return 0
        if j < self.i_u:
            return 1 + (j - self.n0) // self.nb
        return None


def _initial_guess(prob: _Shooting, model: FlightModel, guess: Any, symmetric: bool
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(state at phase 0, controls) to start from."""
    if isinstance(guess, PeriodicTrim):
        return np.array(guess.state0, float), guess.u.copy()
    if isinstance(guess, AveragedTrim):
        av = guess
    elif guess is None:
        try:
            av = averaged_trim(model, airspeed=prob.V, climb=prob.gamma,
                               turn_rate=prob.psidot, altitude=prob.altitude,
                               symmetric=symmetric)
        except TrimError:
            if symmetric:
                raise
            # a turn (or the full problem) from the straight-flight averaged trim
            av = averaged_trim(model, airspeed=prob.V, climb=prob.gamma,
                               altitude=prob.altitude, symmetric=True)
    else:
        raise ModelError("guess must be a PeriodicTrim, an AveragedTrim or None")
    x = np.array(av.state, float)
    u = av.u.copy()
    # shift one simulated stroke from the averaged state so that its stroke mean equals the
    # averaged state (the orbit oscillates about its mean; the phase-0 state is not the mean)
    f = float(x[N_BASE])
    T = 1.0 / f
    dt = T / prob.n
    U = np.tile(u, (2 * prob.n + 1, 1))
    X, ok = rk4_k(x, 0.0, dt, prob.n, U, model.params)
    if ok:
        mean = X[:-1].mean(axis=0)
        xg = x.copy()
        xg[7:13] = x[7:13] + (X[-1, 7:13] - mean[7:13])
        if symmetric:
            xg[[8, 10, 12]] = 0.0
        return xg, u
    return x, u


def trim(model: FlightModel, *, airspeed: float | None = None, climb: float = 0.0,
         turn_rate: float = 0.0, altitude: float = DEFAULT_ALTITUDE,
         symmetric: bool | None = None, segments: int = 1, n_steps: int = DEFAULT_STEPS,
         guess: PeriodicTrim | AveragedTrim | None = None, tol: float = 1e-9,
         max_iter: int = 30, fd_step: float = 1e-7) -> PeriodicTrim:
    """Periodic trim of steady mean flight (straight and level, climbing or turning).

    Newton/Levenberg–Marquardt shooting over one stroke (module docstring; SPEC §7).
    Single shooting from the averaged trim can fail when the orbit is far from the
    cycle-mean state (large inertial and aerodynamic oscillations, a strongly unstable
    pitch motion); without an explicit ``guess``, a failed single-shooting solve is
    therefore retried by two-segment multiple shooting (better conditioned), whose orbit
    then starts the single-shooting solve again (the result is a single-shooting trim).

    Parameters
    ----------
    model : FlightModel
        The flight model (still air; ``FlightModel(density=...)`` freezes the density).
    airspeed : float, optional
        Stroke-mean airspeed [m/s]; default :data:`DEFAULT_AIRSPEED`.
    climb : float
        Mean flight-path angle γ̄ [rad] (positive up).
    turn_rate : float
        Turn rate ψ̇ [rad/s] (positive to the right); needs ``symmetric=False``.
    altitude : float
        Altitude at phase 0 [m].
    symmetric : bool, optional
        Fix the lateral unknowns at zero and drop the lateral residuals (longitudinal trim).
        Default: True for straight flight, False for a turn.
    segments : int
        Shooting segments per stroke K (multiple shooting; must divide ``n_steps``).
    n_steps : int
        RK4 steps per stroke.
    guess : PeriodicTrim or AveragedTrim, optional
        Starting point; default the averaged trim at the same condition, shifted by one
        simulated stroke so that its stroke mean matches.
    tol : float
        Convergence tolerance on the residual norm.
    max_iter : int
        Iteration limit.
    fd_step : float
        Relative forward-difference step of the Jacobian.

    Returns
    -------
    PeriodicTrim

    Raises
    ------
    TrimError
        No convergence: carries ``residual`` (norm), ``iterations`` and ``last`` (the last
        iterate as a mapping name -> value).
    ModelError
        Bad arguments.
    """
    options = dict(airspeed=airspeed, climb=climb, turn_rate=turn_rate, altitude=altitude,
                   symmetric=symmetric, n_steps=n_steps, tol=tol, max_iter=max_iter,
                   fd_step=fd_step)
    t_wall = time.perf_counter()
    try:
        return _trim(model, segments=segments, guess=guess, **options)
    except TrimError as exc:
        if guess is not None or segments != 1 or isinstance(n_steps, bool) \
                or not isinstance(n_steps, int) or n_steps % 2:
            raise
        first = exc
    try:
        start = _trim(model, segments=2, guess=None, **options)
        tr = _trim(model, segments=1, guess=start, **options)
    except TrimError:
        raise first from None
    return dataclasses.replace(tr, wall_time=time.perf_counter() - t_wall,
                               iterations=start.iterations + tr.iterations)


def _trim(model: FlightModel, *, airspeed: float | None, climb: float, turn_rate: float,
          altitude: float, symmetric: bool | None, segments: int, n_steps: int,
          guess: PeriodicTrim | AveragedTrim | None, tol: float, max_iter: int,
          fd_step: float) -> PeriodicTrim:
    """One shooting solve of :func:`trim` (same arguments)."""
    t_wall = time.perf_counter()
    model = _check_model(model)
    V = DEFAULT_AIRSPEED if airspeed is None else _finite("airspeed", airspeed, lo=0.5)
    gamma = _finite("climb", climb, lo=-1.2, hi=1.2)
    psidot = _finite("turn_rate", turn_rate, lo=-10.0, hi=10.0)
    alt = _finite("altitude", altitude, lo=-500.0, hi=20000.0)
    if symmetric is None:
        symmetric = psidot == 0.0
    if symmetric and psidot != 0.0:
        raise ModelError("a turn (turn_rate != 0) is not symmetric: use symmetric=False")
    if isinstance(segments, bool) or int(segments) != segments or segments < 1:
        raise ModelError(f"segments must be a positive integer, got {segments!r}")
    if isinstance(n_steps, bool) or int(n_steps) != n_steps or n_steps < 8:
        raise ModelError(f"n_steps must be an integer >= 8, got {n_steps!r}")
    segments, n_steps = int(segments), int(n_steps)
    if n_steps % segments:
        raise ModelError(f"segments ({segments}) must divide n_steps ({n_steps})")
    tol = _finite("tol", tol, lo=0.0)
    fd_step = _finite("fd_step", fd_step, lo=1e-12, hi=1e-2)
    prob = _Shooting(model, airspeed=V, climb=gamma, turn_rate=psidot, altitude=alt,
                     n_steps=n_steps, segments=segments, symmetric=bool(symmetric))
    x0, u0 = _initial_guess(prob, model, guess, bool(symmetric))
    x0 = x0.copy()
    x0[0:2] = 0.0
    x0[2] = -alt
    q = x0[3:7] / np.linalg.norm(x0[3:7])
    phi, theta, _psi = _quat_euler_rp(q)
    x0[3:7] = _euler_quat(phi, theta)
    x0[N_BASE + 1] = 0.0
    T0 = 1.0 / max(float(x0[N_BASE]), 1e-3)
    # starts of the further segments from one simulated stroke
    starts = [x0]
    if segments > 1:
        U = np.tile(u0, (2 * n_steps + 1, 1))
        X, ok = rk4_k(x0, 0.0, T0 / n_steps, n_steps, U, model.params)
        if not ok:
            raise TrimError("the initial guess diverged within one stroke", residual=math.inf,
                            iterations=0, last=None)
        starts += [X[k * prob.m].copy() for k in range(1, segments)]
    zfull = prob.pack(starts, u0, T0)
    zfull_ref = [zfull]  # the latest full vector (fixed lateral entries)
    cache: dict[str, Any] = {}

    def fun(zf: np.ndarray) -> np.ndarray | None:
        z = prob.expand(zf, zfull_ref[0])
        r, segs = prob.residual(z)
        cache["z"], cache["segs"] = zf.copy(), segs
        return r

    def jac(zf: np.ndarray, r: np.ndarray) -> np.ndarray:
        if "z" not in cache or not np.array_equal(cache["z"], zf):
            fun(zf)
        base = cache["segs"]
        z = prob.expand(zf, zfull_ref[0])
        free_idx = np.flatnonzero(prob.zfree)
        J = np.empty((r.size, free_idx.size))
        for c, j in enumerate(free_idx):
            h = fd_step * max(1.0, abs(z[j]))
            zp = z.copy()
            zp[j] += h
            blk = prob.block_of(j)
            rp, _ = prob.residual(zp, only=blk, base=base) if blk is not None else \
                prob.residual(zp)
            if rp is None:
                rp2 = None
                zm = z.copy()
                zm[j] -= h
                rp2, _ = prob.residual(zm)
                if rp2 is None:
                    raise TrimError("the orbit diverges next to the current iterate",
                                    residual=float(np.linalg.norm(r)), iterations=None,
                                    last=dict(zip(prob.znames, z.tolist(), strict=True)))
                J[:, c] = (r - rp2) / h
            else:
                J[:, c] = (rp - r) / h
        return J

    def on_accept(zf: np.ndarray) -> np.ndarray:
        z = prob.rebase(prob.expand(zf, zfull_ref[0]))
        zfull_ref[0] = z
        cache.clear()
        return z[prob.zfree]

    res = _levenberg_marquardt(fun, jac, zfull[prob.zfree], tol=tol, max_iter=max_iter,
                               on_accept=on_accept)
    z = prob.expand(res.z, zfull_ref[0])
    last = dict(zip(prob.znames, z.tolist(), strict=True))
    rnorm = float(np.linalg.norm(res.r))
    if not res.converged:
        worst = prob.rnames[int(np.argmax(np.abs(res.r)))] if res.r.size == len(prob.rnames) \
            else "?"
        raise TrimError(f"periodic trim did not converge at V = {V} m/s, climb = {gamma} rad, "
                        f"turn rate = {psidot} rad/s: {res.message}; residual norm "
                        f"{rnorm:.3g} (largest: {worst}) after {res.iterations} iterations",
                        residual=rnorm, iterations=res.iterations, last=last)
    starts, u, T = prob.unpack(z)
    return _make_trim(model, prob, starts[0], u, T, res, rnorm, bool(symmetric),
                      time.perf_counter() - t_wall)


def _ideal_imu(model: FlightModel, log: FlightLog) -> dict[str, np.ndarray]:
    from ornithopter.sensors import ImuSpec, _rotvec_dcm, specific_force

    imu = next((s for s in model.sensors if isinstance(s, ImuSpec)), None)
    if imu is None:
        return {}
    q = np.stack([log[f"q{i}"] for i in range(4)], axis=1)
    nu = np.stack([log[k] for k in ("u", "v", "w")], axis=1)
    w = np.stack([log[k] for k in ("p", "q", "r")], axis=1)
    nud = np.stack([log[k] for k in ("udot", "vdot", "wdot")], axis=1)
    wd = np.stack([log[k] for k in ("pdot", "qdot", "rdot")], axis=1)
    acc = nud + np.cross(w, nu)
    fs = specific_force(acc, w, wd, q, imu.location)
    # y = C_mis x, the convention of ornithopter.sensors.apply_channel
    Rg = _rotvec_dcm(np.asarray(imu.gyro.misalignment, float))
    Ra = _rotvec_dcm(np.asarray(imu.accel.misalignment, float))
    g = w @ Rg.T
    a = fs @ Ra.T
    return {"gyro_x": g[:, 0], "gyro_y": g[:, 1], "gyro_z": g[:, 2],
            "acc_x": a[:, 0], "acc_y": a[:, 1], "acc_z": a[:, 2]}


def _make_trim(model, prob, x0, u, T, res, rnorm, symmetric, wall) -> PeriodicTrim:
    from ornithopter.sim.simulation import simulate

    controls = dict(zip(model.input_names, (float(v) for v in u), strict=True))
    log = simulate(model, T, controls=controls, x0=x0, dt=T / prob.n, sensors=False)
    extra = _ideal_imu(model, log)
    ch = dict(log.channels)
    ch.update(extra)
    units = dict(log.units)
    meta = dict(log.meta)
    meta.update({"trim": "periodic orbit, one stroke", "ideal_imu": bool(extra)})
    orbit = FlightLog(log.t, ch, units=units, frames=dict(log.frames), meta=meta)
    dt = T / prob.n
    Xs, _ok = rk4_k(np.ascontiguousarray(x0), 0.0, dt, prob.n, np.tile(u, (2 * prob.n + 1, 1)),
                    model.params)
    Vm = float(np.mean(np.linalg.norm(Xs[:-1, 7:10], axis=1)))
    dz = float(Xs[-1, 2] - Xs[0, 2])
    C = quat_to_dcm(Xs[:-1, 3:7])
    vel = np.einsum("nij,nj->ni", C, Xs[:-1, 7:10])
    Vh = float(np.mean(np.hypot(vel[:, 0], vel[:, 1])))
    dpsi = float(quat_to_rotvec(quat_multiply(Xs[-1, 3:7], quat_conjugate(x0[3:7])))[2])
    rv = _ro(res.r)
    return PeriodicTrim(
        controls=MappingProxyType(controls),
        state0=_ro(x0),
        period=float(T),
        frequency=1.0 / float(T),
        residual=TrimResidual(rnorm, rv, prob.rnames),
        orbit=orbit,
        states=_ro(Xs),
        iterations=res.iterations,
        mean_airspeed=Vm,
        mean_climb=math.atan2(-dz / T, Vh),
        turn_rate=dpsi / T,
        airspeed=prob.V,
        climb=prob.gamma,
        altitude=prob.altitude,
        symmetric=symmetric,
        n_steps=prob.n,
        segments=prob.K,
        wall_time=wall,
        input_names=tuple(model.input_names),
    )


# ---------------------------------------------------------------------- averaged trim
def _frozen_state(model: FlightModel, V, alpha, beta, phi, theta, psidot, f, servo_u, alt):
    x = np.zeros(model.n_x)
    x[2] = -alt
    q = _euler_quat(phi, theta)
    x[3:7] = q
    x[7:10] = V * np.array([math.cos(alpha) * math.cos(beta), math.sin(beta),
                            math.sin(alpha) * math.cos(beta)])
    x[10:13] = quat_to_dcm(q).T @ np.array([0.0, 0.0, psidot])
    x[N_BASE:] = model.actuators.steady_state(throttle=0.0, servo_u=servo_u)
    x[N_BASE] = f
    return x


@njit(cache=True)
def _stroke_mean_accel_k(x, u, P, n_phase):
    """Stroke mean of the fuselage accelerations at a frozen state (compiled)."""
    acc = np.zeros(6)
    xs = x.copy()
    for k in range(n_phase):
        xs[N_BASE + 1] = k / n_phase
        xd = flight_rhs_k(0.0, xs, u, P)
        for i in range(6):
            acc[i] += xd[7 + i]
    return acc / n_phase


def _stroke_mean_accel(model: FlightModel, x: np.ndarray, u: np.ndarray, n_phase: int
                       ) -> np.ndarray:
    return _stroke_mean_accel_k(np.ascontiguousarray(x, dtype=float),
                                np.ascontiguousarray(u, dtype=float), model.params,
                                int(n_phase))


def warm() -> None:
    """Compile the trim kernels."""
    model = FlightModel()
    x = model.initial_state()
    _stroke_mean_accel(model, x, np.array([0.5, 0.0, 0.0]), 4)


def averaged_trim(model: FlightModel, *, airspeed: float | None = None, climb: float = 0.0,
                  turn_rate: float = 0.0, altitude: float = DEFAULT_ALTITUDE,
                  symmetric: bool | None = None, n_phase: int = 64, tol: float = 1e-10,
                  max_iter: int = 50) -> AveragedTrim:
    """Averaged (cycle-mean) trim: stroke-mean fuselage accelerations = 0 at a frozen state.

    The body state (airspeed, α, β, attitude, the body rates of a steady turn
    ω_b = C_bn (0, 0, ψ̇)) is held constant while the crank turns through one stroke at
    f = f_cmd(throttle); the stroke means (``n_phase`` equally spaced phases, exact for
    harmonics below n_phase) of u̇ v̇ ẇ ṗ q̇ ṙ from the full RHS (wing inertial reactions
    and quasi-steady strip aerodynamics included) must vanish, and the flight-path angle
    of the frozen velocity must equal ``climb``.

    Parameters
    ----------
    model : FlightModel
    airspeed : float, optional
        [m/s]; default :data:`DEFAULT_AIRSPEED`.
    climb : float
        Flight-path angle [rad].
    turn_rate : float
        [rad/s].
    altitude : float
        [m].
    symmetric : bool, optional
        Longitudinal only (β = φ = lateral controls = 0); default True for straight flight.
    n_phase : int
        Phase samples per stroke.
    tol : float
        Tolerance on the residual norm.
    max_iter : int
        Iteration limit.

    Returns
    -------
    AveragedTrim

    Raises
    ------
    TrimError
        No solution found (with the residual and the last iterate).
    """
    model = _check_model(model)
    V = DEFAULT_AIRSPEED if airspeed is None else _finite("airspeed", airspeed, lo=0.5)
    gamma = _finite("climb", climb, lo=-1.2, hi=1.2)
    psidot = _finite("turn_rate", turn_rate, lo=-10.0, hi=10.0)
    alt = _finite("altitude", altitude, lo=-500.0, hi=20000.0)
    if isinstance(n_phase, bool) or int(n_phase) != n_phase or n_phase < 4:
        raise ModelError(f"n_phase must be an integer >= 4, got {n_phase!r}")
    if symmetric is None:
        symmetric = psidot == 0.0
    if symmetric and psidot != 0.0:
        raise ModelError("a turn (turn_rate != 0) is not symmetric: use symmetric=False")
    lat_servo = lateral_mask(model)
    d = model.actuators.drive
    nu = model.n_u
    # unknowns: alpha, beta, phi, theta, throttle, servo commands
    names = ["alpha", "beta", "phi", "theta", *model.input_names]
    lat = np.array([False, True, True, False, False, *lat_servo])
    free = ~lat if symmetric else np.ones(lat.size, bool)
    rows = np.array([False, True, False, True, False, True, False]) if symmetric else None

    def unpack(z):
        alpha, beta, phi, theta = z[0:4]
        u = z[4:4 + nu]
        f = float(d.frequency_command(float(u[0])))
        x = _frozen_state(model, V, alpha, beta, phi, theta, psidot, f, u[1:], alt)
        return x, u

    def fun_full(z):
        x, u = unpack(z)
        acc = _stroke_mean_accel(model, x, u, int(n_phase))
        vel = quat_to_dcm(x[3:7]) @ x[7:10]
        gam = math.atan2(-vel[2], math.hypot(vel[0], vel[1]))
        return np.concatenate([acc, [gam - gamma]])

    # start near the hand-tuned cruise of the default vehicle (throttle 0.8, elevator -0.25,
    # alpha ~ 0.15 rad at ~10 m/s); the bounds keep the controls inside their ranges
    z0 = np.zeros(lat.size)
    z0[0] = 0.15
    z0[3] = 0.15 + gamma
    z0[4] = 0.7
    lo = np.full(lat.size, -np.inf)
    hi = np.full(lat.size, np.inf)
    lo[0:4] = (-0.6, -0.6, -1.2, -0.6 + gamma)
    hi[0:4] = (0.9, 0.6, 1.2, 0.9 + gamma)
    lo[4], hi[4] = 0.0, 1.0
    for i, s in enumerate(model.actuators.servos):
        z0[5 + i] = 0.0 if lat_servo[i] else -0.2
        lo[5 + i], hi[5 + i] = s.position_limits
    z0 = np.clip(z0, lo + 1e-9, hi - 1e-9)

    def fun(zf):
        z = z0.copy()
        z[free] = zf
        r = fun_full(z)
        return r[~rows] if rows is not None else r

    def jac(zf, r):
        J = np.empty((r.size, zf.size))
        for j in range(zf.size):
            h = 1e-7 * max(1.0, abs(zf[j]))
            zp = zf.copy()
            zp[j] += h
            J[:, j] = (fun(zp) - r) / h
        return J

    # the averaged equations have several solution branches (e.g. at 8 m/s one near
    # alpha = 0.15 rad with the elevator trailing edge up, and one near alpha = -0.06 rad);
    # the starts are tried in turn and the first solution inside the bounds is returned;
    # for the default vehicle at 7-10 m/s all of them reach the low-alpha branch
    starts = [(0.15, 0.6, -0.2), (0.15, 0.8, -0.25), (0.25, 0.7, -0.3), (0.1, 0.5, -0.2),
              (0.0, 0.5, 0.0)]
    best = None
    found = []
    for a0, th0, el0 in starts:
        zs = z0.copy()
        zs[0], zs[3], zs[4] = a0, a0 + gamma, th0
        for i in range(len(lat_servo)):
            if not lat_servo[i]:
                zs[5 + i] = el0
        try:
            res = _levenberg_marquardt(fun, jac, zs[free], tol=tol, max_iter=max_iter)
        except (FloatingPointError, np.linalg.LinAlgError):  # pragma: no cover
            continue
        zc = zs.copy()
        zc[free] = res.z
        inside = bool(np.all(zc >= lo) and np.all(zc <= hi))
        if res.converged and inside:
            found.append((res, zc))
            break
        if best is None or float(np.linalg.norm(res.r)) < float(np.linalg.norm(best[0].r)):
            best = (res, zc)
    if found:
        best = found[0]
    res, z = best
    rnorm = float(np.linalg.norm(res.r))
    if not (res.converged and np.all(z >= lo) and np.all(z <= hi)):
        raise TrimError(f"averaged trim did not converge at V = {V} m/s, climb = {gamma} rad, "
                        f"turn rate = {psidot} rad/s: residual norm {rnorm:.3g} from "
                        f"{len(starts)} starts", residual=rnorm, iterations=res.iterations,
                        last=dict(zip(names, z.tolist(), strict=True)))
    x, u = unpack(z)
    full = fun_full(z)
    return AveragedTrim(
        controls=MappingProxyType(dict(zip(model.input_names, (float(v) for v in u),
                                           strict=True))),
        state=_ro(x), alpha=float(z[0]), beta=float(z[1]), roll=float(z[2]),
        pitch=float(z[3]), frequency=float(x[N_BASE]), mean_accel=_ro(full[:6]),
        residual=rnorm, iterations=res.iterations, airspeed=V, climb=gamma,
        turn_rate=psidot, input_names=tuple(model.input_names))


# ---------------------------------------------------------------------- trim map
def trim_map(model: FlightModel, airspeeds: Sequence[float] | np.ndarray, **options: Any
             ) -> TrimMap:
    """Periodic trims over a range of airspeeds, by continuation.

    Each trim starts from the previous one (the airspeeds are visited in the given order);
    an airspeed without a trim is listed in ``failed`` (with a warning) and the next starts
    from the last success.

    Parameters
    ----------
    model : FlightModel
    airspeeds : sequence of float
        [m/s].
    **options
        Passed to :func:`trim` (``climb``, ``turn_rate``, ``altitude``, ``symmetric``,
        ``segments``, ``n_steps``, ``tol``, ``max_iter``); unknown names raise TypeError.

    Returns
    -------
    TrimMap
    """
    model = _check_model(model)
    allowed = {"climb", "turn_rate", "altitude", "symmetric", "segments", "n_steps", "tol",
               "max_iter", "fd_step"}
    bad = set(options) - allowed
    if bad:
        raise TypeError(f"trim_map() got unexpected keyword arguments {sorted(bad)}")
    speeds = np.asarray(airspeeds, dtype=float).reshape(-1)
    if speeds.size == 0 or not np.all(np.isfinite(speeds)):
        raise ModelError("airspeeds must be a non-empty sequence of finite numbers")
    trims: list[PeriodicTrim] = []
    ok: list[float] = []
    failed: list[float] = []
    prev: PeriodicTrim | None = None
    for V in speeds:
        try:
            tr = trim(model, airspeed=float(V), guess=prev, **options)
        except TrimError as exc:
            if prev is None:
                failed.append(float(V))
                warnings.warn(f"no trim at {V} m/s: {exc}", OrnithopterWarning, stacklevel=2)
                continue
            try:
                tr = trim(model, airspeed=float(V), **options)
            except TrimError as exc2:
                failed.append(float(V))
                warnings.warn(f"no trim at {V} m/s: {exc2}", OrnithopterWarning,
                              stacklevel=2)
                continue
        trims.append(tr)
        ok.append(float(V))
        prev = tr
    names = model.input_names
    controls = {k: _ro(np.array([t.controls[k] for t in trims])) for k in names}
    pitch = _ro(np.array([_quat_euler_rp(t.state0[3:7])[1] for t in trims]))
    return TrimMap(airspeeds=_ro(np.array(ok)), trims=tuple(trims),
                   controls=MappingProxyType(controls), pitch=pitch,
                   frequency=_ro(np.array([t.frequency for t in trims])),
                   failed=tuple(failed))
