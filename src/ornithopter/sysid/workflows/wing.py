"""Wing aerodynamics from flight data: inverse multibody dynamics, tail removed, stepwise.

The wings of a flapping vehicle are heavy moving bodies, so the accelerometers and gyros
see inertial reactions of the wings as well as aerodynamic loads. Following Grauer &
Hubbard (2013, ch. 7; Grauer et al., AIAA 2010-7632), the measured motion is run through the
multibody model: with p = [r, q_nb, theta] and v = [nu, omega, theta_dot] from the log and
v_dot from the log's accelerations (or smoothed derivatives), the Boltzmann–Hamel equations
M(p) v_dot + C(p, v) v + g(p) = tau + a(p, v) (SPEC section 3) give on the six fuselage rows,
where tau = 0,

    a_fus = [M v_dot + C v + g]_{1..6},

the aerodynamic generalized force the motion needed, free of the wings' inertial loads.
Subtracting the tail model's generalized force (a vehicle surface, e.g. the flat plate or
the identified polynomial) leaves the wings' contribution. For a lumped model on the
fuselage at its origin (``wings_lumped``) the generalized force is the wrench itself, so

    C_X,Y,Z = a_fus[0:3] / (qbar S),   C_l,m,n = a_fus[3:6] / (qbar S c),   qbar = rho V^2 / 2

(V the fuselage airspeed, the file's reference quantities). Each coefficient is then
modelled by stepwise regression with PSE (Klein & Morelli 2006, §5.4) over candidate
regressors in wing angle, wing rate, pitch rate, alpha, V and stroke-phase harmonics.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ornithopter.aero.model import aero_wrenches_k, build_aero
from ornithopter.aero.regression import OUTPUTS
from ornithopter.errors import IdentificationError
from ornithopter.multibody.kernels import (
    body_velocities_k,
    coriolis_k,
    generalized_force_k,
    gravity_k,
    mass_matrix_k,
)
from ornithopter.sim.flight import FlightModel
from ornithopter.sysid.structure import (
    Candidates,
    StepwiseResult,
    harmonic_candidates,
    stepwise,
)
from ornithopter.sysid.workflows.tail import monomial_candidates

__all__ = ["WingIdentification", "WingLoads", "identify_wing", "wing_loads"]

_RATES = ("u", "v", "w", "p", "q", "r")
_ACCELS = ("udot", "vdot", "wdot", "pdot", "qdot", "rdot")


@dataclass(frozen=True)
class WingLoads:
    """Aerodynamic loads of the wings recovered from flight data.

    Attributes
    ----------
    t : ndarray (N,)
        Times [s].
    total : ndarray (N, 6)
        Aerodynamic generalized force on the fuselage rows M v_dot + C v + g [N, N m].
    tail : ndarray (N, 6)
        The tail model's share [N, N m] (zeros without a tail model).
    wing : ndarray (N, 6)
        total - tail [N, N m].
    coefficients : ndarray (N, 6)
        wing / (qbar S) and / (qbar S c) [-] (``OUTPUTS`` order).
    qbar : ndarray (N,)
        Dynamic pressure of the fuselage airspeed [Pa].
    variables : dict of str to ndarray
        Explanatory variables: ``wing_angle`` [rad], ``wing_rate`` [rad/s], ``p q r``
        [rad/s], ``alpha`` [rad], ``V`` [m/s], ``phase`` (stroke phase) [-].
    reference_area, reference_length : float
        S [m^2], c [m].
    tail_surface : str or None
        The tail model subtracted.
    """

    t: np.ndarray
    total: np.ndarray
    tail: np.ndarray
    wing: np.ndarray
    coefficients: np.ndarray
    qbar: np.ndarray
    variables: dict
    reference_area: float
    reference_length: float
    tail_surface: str | None


def _col(log, name: str, fallback: str | None = None) -> np.ndarray:
    for n in (name, fallback):
        if n is not None and n in log:
            v = np.asarray(log[n], dtype=float)
            if np.all(np.isfinite(v)):
                return v
    raise IdentificationError(f"the log needs a fully sampled channel {name!r}"
                              + (f" (or {fallback!r})" if fallback else "")
                              + ": resample multi-rate logs first")


def _derivative(x: np.ndarray, dt: float, window: float) -> np.ndarray:
    from ornithopter.data.signal import savgol_smooth

    return savgol_smooth(x, dt, window=window, polyorder=3, deriv=1)


def wing_loads(
    log,
    model: FlightModel | None = None,
    *,
    tail: str | None = "tail",
    accelerations: str = "log",
    window: float = 0.02,
    rho: float | None = None,
) -> WingLoads:
    """Wing aerodynamic loads from a flight log by inverse multibody dynamics.

    Parameters
    ----------
    log : FlightLog
        Uniformly sampled channels ``q0 q1 q2 q3 u v w p q r`` (estimated or
        measured states), the wing angle (``wing_angle_right`` / ``wing_angle_left`` or
        ``wing_angle``), ``wing_rate`` (else differentiated) and ``wing_accel`` (else
        differentiated), the tail angles (channels named by the joint roles, e.g.
        ``tail_pitch``, ``tail_roll``), ``airspeed`` and ``alpha`` (else from u, v, w),
        ``stroke_phase`` (optional), ``rho`` (optional).
    model : FlightModel, optional
        Gives the multibody system, reference geometry and tail model (default
        ``FlightModel()``).
    tail : str or None, default "tail"
        Vehicle surface subtracted as the tail model (None: nothing subtracted).
    accelerations : {"log", "differentiate"}
        v_dot from the channels ``udot ... rdot`` or from Savitzky–Golay derivatives of
        ``u ... r``.
    window : float, default 0.02
        Savitzky–Golay window for the derivatives [s].
    rho : float, optional
        Air density [kg/m^3] (default the ``rho`` channel, else 1.225).

    Returns
    -------
    WingLoads
    """
    fm = FlightModel() if model is None else model
    if not isinstance(fm, FlightModel):
        raise IdentificationError(f"model must be a FlightModel, got {type(fm).__name__}")
    if accelerations not in ("log", "differentiate"):
        raise IdentificationError(f"accelerations must be 'log' or 'differentiate', "
                                  f"got {accelerations!r}")
    veh = fm.vehicle
    sys = fm.system
    t = np.asarray(log["t"], dtype=float)
    n = t.size
    if n < 10:
        raise IdentificationError("need at least 10 samples")
    dt = float(np.mean(np.diff(t)))
    if np.max(np.abs(np.diff(t) - dt)) > 1e-6 * dt:
        raise IdentificationError("the log must be uniformly sampled (resample it first)")
    quat = np.column_stack([_col(log, c) for c in ("q0", "q1", "q2", "q3")])
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    nu_om = np.column_stack([_col(log, c) for c in _RATES])
    if accelerations == "log":
        acc = np.column_stack([_col(log, c) for c in _ACCELS])
    else:
        acc = _derivative(nu_om, dt, window)
    nj = sys.n_j
    theta = np.zeros((n, nj))
    thd = np.zeros((n, nj))
    thdd = np.zeros((n, nj))
    for k, body in enumerate(veh.bodies[1:]):
        role = body.joint.role if body.joint is not None else ""
        if role in ("wing_right", "wing_left"):
            side = role.split("_")[1]
            theta[:, k] = _col(log, f"wing_angle_{side}", "wing_angle")
            thd[:, k] = (_col(log, "wing_rate") if "wing_rate" in log
                         else _derivative(theta[:, k], dt, window))
            thdd[:, k] = (_col(log, "wing_accel") if "wing_accel" in log
                          else _derivative(thd[:, k], dt, window))
        else:
            name = role or body.name
            theta[:, k] = _col(log, name)
            thd[:, k] = _derivative(theta[:, k], dt, window)
            thdd[:, k] = _derivative(thd[:, k], dt, window)
    total = np.empty((n, 6))
    tail_gf = np.zeros((n, 6))
    rho_v = (np.full(n, float(rho)) if rho is not None else
             (_col(log, "rho") if "rho" in log else np.full(n, 1.225)))
    tail_aero = None
    if tail is not None:
        names = [s.name for s in veh.surfaces]
        if tail not in names:
            raise IdentificationError(f"no surface {tail!r} (have: {', '.join(names)})")
        tail_aero = build_aero(veh, surfaces=[tail])
    tree = sys.tree
    still = np.zeros((tree.mass.shape[0], 3))  # still air: the tail sees its own motion
    # the compiled kernels behind MultibodySystem.mass_matrix / coriolis / gravity (CRBA
    # and RNEA), called directly: the inputs were validated above
    for i in range(n):
        th = np.ascontiguousarray(theta[i])
        v = np.ascontiguousarray(np.concatenate([nu_om[i], thd[i]]))
        vd = np.concatenate([acc[i], thdd[i]])
        h = mass_matrix_k(tree, th) @ vd + coriolis_k(tree, th, v) + gravity_k(
            tree, np.ascontiguousarray(quat[i]), th)
        total[i] = h[:6]
        if tail_aero is not None:
            bv = body_velocities_k(tree, th, v)
            wr = aero_wrenches_k(tail_aero.tables, bv, still, float(rho_v[i]), 0.0, 0.0, 0.0)
            tail_gf[i] = generalized_force_k(tree, th, wr)[:6]
    wing = total - tail_gf
    uvw = nu_om[:, :3]
    V = _col(log, "airspeed") if "airspeed" in log else np.linalg.norm(uvw, axis=1)
    alpha = _col(log, "alpha") if "alpha" in log else np.arctan2(uvw[:, 2], uvw[:, 0])
    if np.any(V <= 0.1):
        raise IdentificationError("airspeed must stay above 0.1 m/s to form coefficients")
    ref = veh.reference
    S, c = float(ref.get("area", 1.0)), float(ref.get("chord", 1.0))
    qbar = 0.5 * rho_v * V**2
    coef = np.column_stack([wing[:, :3] / (qbar * S)[:, None],
                            wing[:, 3:] / (qbar * S * c)[:, None]])
    phase = (_col(log, "stroke_phase") if "stroke_phase" in log else np.full(n, np.nan))
    wa = theta[:, [k for k, b in enumerate(veh.bodies[1:])
                   if b.joint is not None and b.joint.role in ("wing_right", "wing_left")]]
    variables = {"wing_angle": wa.mean(axis=1) if wa.size else np.zeros(n),
                 "wing_rate": thd[:, [k for k, b in enumerate(veh.bodies[1:]) if b.joint
                                      is not None and b.joint.role.startswith("wing")]
                                  ].mean(axis=1) if wa.size else np.zeros(n),
                 "p": nu_om[:, 3], "q": nu_om[:, 4], "r": nu_om[:, 5], "alpha": alpha,
                 "V": V, "phase": phase}
    return WingLoads(t, total, tail_gf, wing, coef, qbar, variables, S, c, tail)


@dataclass(frozen=True)
class WingIdentification:
    """Result of :func:`identify_wing`.

    Attributes
    ----------
    outputs : tuple of str
        Coefficients modelled.
    results : tuple of StepwiseResult
        One stepwise search per output.
    loads : WingLoads
        The recovered loads and regressors.
    candidates : tuple of str
        Candidate regressor names.
    """

    outputs: tuple[str, ...]
    results: tuple[StepwiseResult, ...]
    loads: WingLoads
    candidates: tuple[str, ...]

    def result(self, output: str) -> StepwiseResult:
        """The stepwise result of one output."""
        if output not in self.outputs:
            raise IdentificationError(f"{output!r} was not identified (have {self.outputs})")
        return self.results[self.outputs.index(output)]

    def coefficients(self) -> dict[str, dict[str, float]]:
        """Output -> {term: estimate} (``"1"`` the bias; polynomial terms in the vehicle
        file's syntax, harmonics as ``sin(k*2pi*s)``)."""
        return {o: {("1" if n == "bias" else n): float(v)
                    for n, v in zip(r.fit.names, r.fit.theta)}
                for o, r in zip(self.outputs, self.results)}

    def table(self) -> str:
        """SIDPAC-style tables of every output."""
        return "\n\n".join(f"== wing {o} ==\n{r.table()}"
                           for o, r in zip(self.outputs, self.results))


def wing_candidates(loads: WingLoads, *, variables: Sequence[str] = (
        "wing_angle", "wing_rate", "q", "alpha"), order: int = 2,
        harmonics: int = 0) -> Candidates:
    """Candidate regressors: monomials of ``variables`` up to ``order`` (vehicle-file
    names) plus ``harmonics`` stroke-phase harmonics sin/cos(2 pi k s)."""
    bad = [v for v in variables if v not in loads.variables or v == "phase"]
    if bad:
        raise IdentificationError(f"unknown variables {bad} "
                                  f"(known: wing_angle, wing_rate, p, q, r, alpha, V)")
    cand = monomial_candidates({v: loads.variables[v] for v in variables}, max_order={},
                               total_order=int(order))
    if harmonics:
        ph = loads.variables["phase"]
        if not np.all(np.isfinite(ph)):
            raise IdentificationError("harmonic candidates need a stroke_phase channel")
        cand = cand + harmonic_candidates(ph, int(harmonics))
    return cand


def identify_wing(
    log,
    model: FlightModel | None = None,
    *,
    outputs: Sequence[str] = ("CX", "CZ", "Cm"),
    variables: Sequence[str] = ("wing_angle", "wing_rate", "q", "alpha"),
    order: int = 2,
    harmonics: int = 0,
    tail: str | None = "tail",
    accelerations: str = "log",
    window: float = 0.02,
    f_in: float = 4.0,
    f_out: float = 4.0,
) -> WingIdentification:
    """Identify the lumped wing coefficients from flight data (module docstring).

    Parameters
    ----------
    log : FlightLog
        See :func:`wing_loads`.
    model : FlightModel, optional
        Multibody system, reference geometry and tail model.
    outputs : sequence of str
        Coefficients to model (``OUTPUTS``).
    variables : sequence of str
        Explanatory variables for the polynomial candidates.
    order : int, default 2
        Largest total degree of the polynomial candidates.
    harmonics : int, default 0
        Stroke-phase harmonics added as candidates.
    tail, accelerations, window :
        As in :func:`wing_loads`.
    f_in, f_out : float, default 4
        Partial F to enter / leave.

    Returns
    -------
    WingIdentification
    """
    outs = tuple(outputs)
    bad = [o for o in outs if o not in OUTPUTS]
    if bad or not outs:
        raise IdentificationError(f"unknown outputs {bad} (known: {OUTPUTS})")
    loads = wing_loads(log, model, tail=tail, accelerations=accelerations, window=window)
    cand = wing_candidates(loads, variables=variables, order=order, harmonics=harmonics)
    res = tuple(stepwise(cand, loads.coefficients[:, OUTPUTS.index(o)], f_in=f_in,
                         f_out=f_out) for o in outs)
    return WingIdentification(outs, res, loads, cand.names)
