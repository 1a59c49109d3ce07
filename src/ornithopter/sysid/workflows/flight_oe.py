"""The full nonlinear flight model as an output-error model (nonlinear output error).

:class:`FlightOutputErrorModel` wraps a :class:`~ornithopter.sim.flight.FlightModel` so that
:func:`ornithopter.sysid.output_error` can fit its physical parameters to flight logs by
maximum likelihood with the multibody dynamics, aerodynamics and actuators in the loop
(Klein & Morelli, *Aircraft System Identification*, 2006, ch. 6; Grauer & Hubbard 2013,
ch. 7). Each simulation runs the compiled fixed-step RK4 of the flight model
(:func:`ornithopter.sim.flight.rk4_k`) with a copy of the packed parameters in which the
chosen entries are replaced; the model's own arrays are never modified.

Output sensitivities (``sensitivities``): ``"forward"`` (default) integrates the forward
sensitivity equations S_dot = f_x S + f_theta together with the flight in one compiled RK4
pass (:mod:`ornithopter.sim.sensitivity`; Jacobian-vector products as one-sided directional
differences of the compiled RHS, 1 + n_d RHS evaluations per stage), ``"forward-central"``
the same with central directional differences (1 + 2 n_d per stage, about 10 times more
accurate; with ``"forward"`` the estimator takes one final Gauss–Newton step with these,
:meth:`FlightOutputErrorModel.refined_sensitivity`), ``"central"`` none:
:func:`~ornithopter.sysid.output_error` then takes central differences of whole
simulations (2 n_p + 1 runs per iteration). Output sensitivities follow from the state
sensitivities through the output map (states directly; Euler angles and air data by their
analytic derivatives; auxiliary outputs by directional differences of the compiled output
function).

Parameters are named by the vehicle file:

- ``"<regression surface>.<output>.<term>"``, e.g. ``"wings_lumped.CZ.q"``,
  ``"tail_poly.Cm.alpha"``: a regression coefficient (the term must be in the file);
- ``"<flat plate>.cn_alpha" | ".cd90" | ".cd0"``: flat-plate coefficients;
- ``"<drive>.gain" | ".offset" | ".time_constant"`` (e.g. ``"flap_drive.gain"``);
- ``"<servo>.natural_frequency" | ".damping_ratio"`` (e.g. ``"tail_pitch_servo.damping_ratio"``).

Outputs are state names (``FlightModel.state_names``), servo joint angles by their log
channel (``tail_pitch``, ``tail_roll``), ``phi theta psi`` (3-2-1 Euler
angles [rad]), ``airspeed alpha beta`` (still air) or the auxiliary outputs
(``ornithopter.sim.flight.AUX_NAMES``: ``udot`` ... ``aero_fx`` ... ``wing_angle``).
Inputs of a :class:`~ornithopter.sysid.Manoeuvre` are the model's ``input_names`` in order,
sampled at the manoeuvre times and interpolated linearly onto the integration grid (as
``orn.simulate`` does with a log of commands); ``Manoeuvre.x0`` is the full flight state.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from ornithopter.aero.regression import OUTPUTS, parse_terms
from ornithopter.aero.tail import PLATE_COLS
from ornithopter.errors import ModelError
from ornithopter.sim.flight import AUX_NAMES, FlightModel, FlightParams, outputs_k, rk4_k
from ornithopter.sim.sensitivity import forward_sensitivity, output_sensitivity
from ornithopter.sysid.oem import Manoeuvre

__all__ = ["FlightOutputErrorModel", "RunCounter"]

_SENSITIVITIES = ("forward", "forward-central", "central")


@dataclass
class RunCounter:
    """Work done by a :class:`FlightOutputErrorModel` (mutable; ``reset()`` to zero).

    Attributes
    ----------
    simulations : int
        Plain simulations (outputs only).
    sensitivity_passes : int
        Augmented passes (state and forward sensitivities together).
    rhs_evaluations : int
        Evaluations of the compiled flight-model RHS / output function, all passes.
    """

    simulations: int = 0
    sensitivity_passes: int = 0
    rhs_evaluations: int = 0

    def reset(self) -> None:
        """Set every count to zero."""
        self.simulations = self.sensitivity_passes = self.rhs_evaluations = 0

_DRIVE = {"gain": 0, "offset": 1, "time_constant": 2}
_SERVO = {"natural_frequency": 0, "damping_ratio": 1}
_PLATE = {"cn_alpha": PLATE_COLS["cn_alpha"], "cd90": PLATE_COLS["cd90"],
          "cd0": PLATE_COLS["cd0"]}
_EULER = ("phi", "theta", "psi")
_AIR = ("airspeed", "alpha", "beta")


def _usable_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS, Windows
        return max(1, os.cpu_count() or 1)


@dataclass(frozen=True)
class _Slot:
    table: str  # "r_coef", "p_tab", "drive", "servo"
    index: tuple[int, ...]


def _locate(model: FlightModel, spec: str) -> _Slot:
    parts = spec.split(".")
    head = parts[0]
    aero = model.aero
    if head in aero.surfaces:
        j = aero.surfaces.index(head)
        kind = aero.kinds[j]
        if kind == "regression" and len(parts) == 3:
            out, term = parts[1], parts[2]
            if out not in OUTPUTS:
                raise ModelError(f"{spec!r}: unknown output {out!r} (known: {OUTPUTS})")
            r = int(np.flatnonzero(aero.regression_surface == j)[0])
            exps = parse_terms(term)
            tab = model.params.aero
            for t in range(int(tab.r_nterm[r])):
                if np.array_equal(tab.r_exp[r, t], exps):
                    return _Slot("r_coef", (r, t, OUTPUTS.index(out)))
            raise ModelError(f"{spec!r}: surface {head!r} has no term {term!r} "
                             "(add it to the vehicle file, with value 0 if unknown)")
        if kind == "flat_plate" and len(parts) == 2 and parts[1] in _PLATE:
            k = int(np.flatnonzero(aero.plate_surface == j)[0])
            return _Slot("p_tab", (k, _PLATE[parts[1]]))
        raise ModelError(f"{spec!r}: {kind} surface parameters are "
                         + ("<output>.<term>" if kind == "regression" else
                            ", ".join(_PLATE) if kind == "flat_plate" else "not available"))
    act = model.actuators
    if len(parts) == 2 and head == act.drive.name and parts[1] in _DRIVE:
        return _Slot("drive", (_DRIVE[parts[1]],))
    for i, s in enumerate(act.servos):
        if len(parts) == 2 and head == s.name and parts[1] in _SERVO:
            return _Slot("servo", (i, _SERVO[parts[1]]))
    known = list(aero.surfaces) + [act.drive.name] + [s.name for s in act.servos]
    raise ModelError(f"unknown parameter {spec!r} (names start with one of: {', '.join(known)})")


@dataclass(frozen=True)
class FlightOutputErrorModel:
    """A FlightModel as an :func:`~ornithopter.sysid.output_error` model.

    Parameters
    ----------
    model : FlightModel
        The flight model (its vehicle, surfaces and density).
    parameters : sequence of str
        Parameters to estimate (module docstring).
    outputs : sequence of str
        Outputs compared with the measurements (module docstring).
    substeps : int, default 1
        RK4 steps per sample interval.
    sensitivities : {"forward", "forward-central", "central"}, default "forward"
        How output sensitivities are computed (module docstring).
    sensitivity_step : float, optional
        Relative step of the directional differences, h_j = step * max(|theta_j|, 1)
        (default :data:`ornithopter.sim.sensitivity.STEP_ONE_SIDED` or ``STEP_CENTRAL``;
        the central refinement pass of ``"forward"`` keeps ``STEP_CENTRAL``).
    threads : int, optional
        Threads of a sensitivity pass (its directions split into groups, see
        :func:`~ornithopter.sim.sensitivity.forward_sensitivity`; identical results for
        any number). Default: the CPUs this process may run on.

    Attributes
    ----------
    names : tuple of str
        The parameter names.
    n_params, n_states : int
        Number of parameters; number of flight-model states.
    theta0 : ndarray
        The parameters' values in the model (vehicle file).
    counter : RunCounter
        Simulations, sensitivity passes and RHS evaluations since creation (or ``reset``).
    provides_sensitivity : bool
        Whether :meth:`simulate_sensitivity` is offered to the estimator.

    Examples
    --------
    >>> import ornithopter as orn
    >>> from ornithopter.sysid.workflows import FlightOutputErrorModel
    >>> fm = orn.FlightModel(surfaces=["wing_right", "wing_left", "tail_poly"])
    >>> m = FlightOutputErrorModel(fm, ["tail_poly.Cm.alpha"], ["q", "theta"])
    >>> float(m.theta0[0])
    -3.32
    """

    model: FlightModel
    parameters: tuple[str, ...]
    outputs: tuple[str, ...]
    substeps: int = 1
    sensitivities: str = "forward"
    sensitivity_step: float | None = None
    threads: int | None = None
    counter: RunCounter = field(default_factory=RunCounter, repr=False, compare=False)
    slots: tuple[_Slot, ...] = field(init=False, repr=False, compare=False)
    theta0: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.model, FlightModel):
            raise ModelError(f"model must be a FlightModel, got {type(self.model).__name__}")
        object.__setattr__(self, "parameters", tuple(str(p) for p in self.parameters))
        object.__setattr__(self, "outputs", tuple(str(o) for o in self.outputs))
        if not self.parameters or len(set(self.parameters)) != len(self.parameters):
            raise ModelError("parameters must be non-empty and unique")
        if not self.outputs:
            raise ModelError("name at least one output")
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise ModelError(f"substeps must be a positive integer, got {self.substeps!r}")
        if self.sensitivities not in _SENSITIVITIES:
            raise ModelError(f"sensitivities must be one of {_SENSITIVITIES}, "
                             f"got {self.sensitivities!r}")
        if self.sensitivity_step is not None and not 0 < self.sensitivity_step < 1:
            raise ModelError(f"sensitivity_step must lie in (0, 1), got {self.sensitivity_step}")
        if self.threads is None:
            object.__setattr__(self, "threads", _usable_cpus())
        elif int(self.threads) != self.threads or self.threads < 1:
            raise ModelError(f"threads must be a positive integer, got {self.threads!r}")
        known = (*self.model.state_names, *self._joint_channels(), *_EULER, *_AIR, *AUX_NAMES)
        bad = [o for o in self.outputs if o not in known]
        if bad:
            raise ModelError(f"unknown outputs {bad} (states, {_EULER}, {_AIR} or {AUX_NAMES})")
        slots = tuple(_locate(self.model, p) for p in self.parameters)
        object.__setattr__(self, "slots", slots)
        th = np.array([self._get(self.model.params, s) for s in slots])
        th.setflags(write=False)
        object.__setattr__(self, "theta0", th)

    def _joint_channels(self) -> dict[str, int]:
        """Log channel of each servo's joint angle (``tail_pitch``...) -> state index."""
        n0 = self.model.state_names.index("crank_phase") + 1
        return {self.model.servo_joint_channel(i): n0 + 2 * i
                for i in range(len(self.model.actuators.servos))}

    @property
    def names(self) -> tuple[str, ...]:
        """Parameter names (for the estimator's table)."""
        return self.parameters

    @property
    def n_params(self) -> int:
        """Number of parameters."""
        return len(self.parameters)

    @property
    def n_states(self) -> int:
        """Number of flight-model states."""
        return self.model.n_x

    @property
    def provides_sensitivity(self) -> bool:
        """False with ``sensitivities="central"`` (the estimator differences simulations)."""
        return self.sensitivities != "central"

    @staticmethod
    def _get(P: FlightParams, s: _Slot) -> float:
        if s.table == "r_coef":
            return float(P.aero.r_coef[s.index])
        if s.table == "p_tab":
            return float(P.aero.p_tab[s.index])
        if s.table == "drive":
            return float(P.drive[s.index])
        return float(P.servo[s.index])

    def params_for(self, theta: np.ndarray) -> FlightParams:
        """The model's packed parameters with ``theta`` substituted (copies, never in place).

        Raises ModelError on a non-finite θ or a non-positive time constant / natural
        frequency.
        """
        theta = np.asarray(theta, dtype=float).ravel()
        if theta.size != self.n_params or not np.all(np.isfinite(theta)):
            raise ModelError(f"theta must be {self.n_params} finite values")
        P = self.model.params
        aero = P.aero
        arrays = {}
        for s, v in zip(self.slots, theta):
            if s.table not in arrays:
                src = getattr(aero, s.table) if s.table in ("r_coef", "p_tab") else getattr(
                    P, s.table)
                arrays[s.table] = np.array(src, dtype=float)
            if s.table == "drive" and s.index[0] == 2 and v <= 0:
                raise ModelError(f"time constant must be positive, got {v}")
            if s.table == "servo" and s.index[1] == 0 and v <= 0:
                raise ModelError(f"natural frequency must be positive, got {v}")
            arrays[s.table][s.index] = v
        for a in arrays.values():  # read-only like the model's own arrays: the compiled
            a.setflags(write=False)  # kernels keep their signature (no recompilation)
        if "r_coef" in arrays or "p_tab" in arrays:
            aero = aero._replace(**{k: arrays[k] for k in ("r_coef", "p_tab") if k in arrays})
        rest = {k: arrays[k] for k in ("drive", "servo") if k in arrays}
        return P._replace(aero=aero, **rest)

    def _grid(self, man: Manoeuvre):
        t = man.t
        d = np.diff(t)
        dt = float(np.mean(d))
        if np.max(np.abs(d - dt)) > 1e-9 * max(dt, 1.0):
            raise ModelError(f"manoeuvre {man.name!r}: the flight model needs uniform sampling")
        if man.u.shape[1] != self.model.n_u:
            raise ModelError(f"manoeuvre {man.name!r}: u needs the {self.model.n_u} inputs "
                             f"{self.model.input_names}, got {man.u.shape[1]} columns")
        h = dt / self.substeps
        n_steps = (t.size - 1) * self.substeps
        th = t[0] + 0.5 * h * np.arange(2 * n_steps + 1)
        U = np.column_stack([np.interp(th, t, man.u[:, j]) for j in range(man.u.shape[1])])
        return h, n_steps, np.ascontiguousarray(U)

    def simulate(self, theta: np.ndarray, manoeuvre: Manoeuvre,
                 x0: np.ndarray | None = None) -> np.ndarray:
        """Outputs (N, n_y) of the flight model with parameters θ on a manoeuvre.

        Returns NaN outputs when the flight diverges (the estimator then backs off).
        """
        P = self.params_for(theta)
        x = self._start(manoeuvre, x0)
        x[3:7] /= np.linalg.norm(x[3:7])
        h, n_steps, U = self._grid(manoeuvre)
        X, ok = rk4_k(x, float(manoeuvre.t[0]), h, n_steps, U, P)
        self.counter.simulations += 1
        self.counter.rhs_evaluations += 4 * n_steps
        n_y = len(self.outputs)
        if not ok:
            return np.full((manoeuvre.t.size, n_y), np.nan)
        X = X[:: self.substeps]
        return self._outputs(manoeuvre.t, X, manoeuvre.u, P)

    def _start(self, manoeuvre: Manoeuvre, x0: np.ndarray | None) -> np.ndarray:
        xs = manoeuvre.x0 if x0 is None else x0
        if xs is None:
            raise ModelError("the manoeuvre needs x0 (the full flight state)")
        x = np.array(xs, dtype=float).ravel()
        if x.shape != (self.model.n_x,) or not np.all(np.isfinite(x)):
            raise ModelError(f"x0 must have {self.model.n_x} finite entries")
        if np.linalg.norm(x[3:7]) < 1e-9:
            raise ModelError("the attitude quaternion of x0 is zero")
        return x

    def simulate_sensitivity(self, theta: np.ndarray, manoeuvre: Manoeuvre,
                             x0: np.ndarray | None = None):
        """Outputs and their forward sensitivities from one augmented compiled pass.

        Parameters
        ----------
        theta : (n_p,)
            Parameters.
        manoeuvre : Manoeuvre
            Inputs and times (uniform sampling).
        x0 : (n_x,), optional
            Initial state; when given (the estimator estimates initial states) the
            sensitivities to it are integrated too (n_x more directions).

        Returns
        -------
        y : (N, n_y)
        dy_dtheta : (N, n_y, n_p)
        dy_dx0 : (N, n_y, n_x)
            Zeros unless ``x0`` was given.

        Raises
        ------
        ModelError
            ``sensitivities="central"`` (no model sensitivities) or bad input.
        """
        if not self.provides_sensitivity:
            raise ModelError("this model was built with sensitivities='central'")
        return self._sensitivity_pass(theta, manoeuvre, x0,
                                      self.sensitivities == "forward-central")

    def refined_sensitivity(self, theta: np.ndarray, manoeuvre: Manoeuvre,
                            x0: np.ndarray | None = None):
        """With ``sensitivities="forward"``: the central-difference pass (about twice the
        cost, ~10 times more accurate), which :func:`~ornithopter.sysid.output_error` uses
        for one final Gauss–Newton step; otherwise None (nothing more accurate)."""
        if self.sensitivities != "forward":
            return None
        return self._sensitivity_pass(theta, manoeuvre, x0, True)

    def coarse_sensitivity(self, theta: np.ndarray, manoeuvre: Manoeuvre,
                           x0: np.ndarray | None = None):
        """With ``sensitivities="forward"``: the pass with Heun's step for the
        sensitivities (about half the RHS work, sensitivities to O(dt^2), exact outputs),
        which :func:`~ornithopter.sysid.output_error` uses far from the minimum; otherwise
        None."""
        if self.sensitivities != "forward":
            return None
        return self._sensitivity_pass(theta, manoeuvre, x0, False, coarse=True)

    def _sensitivity_pass(self, theta, manoeuvre, x0, central: bool, coarse: bool = False):
        P = self.params_for(theta)
        with_x0 = x0 is not None
        x = self._start(manoeuvre, x0)
        h, n_steps, U = self._grid(manoeuvre)
        step = self.sensitivity_step if self.sensitivities == ("forward-central" if central
                                                              else "forward") else None
        sp = forward_sensitivity(P, x, float(manoeuvre.t[0]), h, n_steps, U,
                                 [(s.table, s.index) for s in self.slots],
                                 initial_state=with_x0, central=central,
                                 rel_step=step, typical=1.0, stride=self.substeps,
                                 threads=int(self.threads), coarse=coarse)
        self.counter.sensitivity_passes += 1
        self.counter.rhs_evaluations += sp.n_rhs
        N, n_y, n_p, n_x = manoeuvre.t.size, len(self.outputs), self.n_params, self.model.n_x
        if not sp.ok:
            return (np.full((N, n_y), np.nan), np.full((N, n_y, n_p), np.nan),
                    np.full((N, n_y, n_x), np.nan))
        y, dy = self._outputs_sens(manoeuvre, sp)
        dx0 = dy[:, :, n_p:] if with_x0 else np.zeros((N, n_y, n_x))
        return y, np.ascontiguousarray(dy[:, :, :n_p]), dx0

    def _outputs_sens(self, man: Manoeuvre, sp) -> tuple[np.ndarray, np.ndarray]:
        """Outputs (N, n_y) and their derivatives (N, n_y, n_d) from a sensitivity pass."""
        X, S = sp.X, sp.S  # (N, n_x), (N, n_d, n_x)
        names = self.model.state_names
        joints = self._joint_channels()
        N, n_d = X.shape[0], S.shape[1]
        y = np.empty((N, len(self.outputs)))
        dy = np.empty((N, len(self.outputs), n_d))
        aux = daux = None
        euler = deuler = None
        for c, o in enumerate(self.outputs):
            if o in names or o in joints:
                i = names.index(o) if o in names else joints[o]
                y[:, c] = X[:, i]
                dy[:, c, :] = S[:, :, i]
            elif o in _EULER:
                if euler is None:
                    euler, deuler = _euler_sens(X[:, 3:7], S[:, :, 3:7])
                k = _EULER.index(o)
                y[:, c] = euler[:, k]
                dy[:, c, :] = deuler[:, :, k]
            elif o in _AIR:
                y[:, c], dy[:, c, :] = _air_sens(o, X[:, 7:10], S[:, :, 7:10])
            else:
                if aux is None:
                    aux, daux, n_eval = output_sensitivity(sp, man.t, man.u)
                    self.counter.rhs_evaluations += n_eval
                k = AUX_NAMES.index(o)
                y[:, c] = aux[:, k]
                dy[:, c, :] = daux[:, :, k]
        return y, dy

    def _outputs(self, t, X, u, P) -> np.ndarray:
        names = self.model.state_names
        joints = self._joint_channels()
        cols = []
        aux = None
        for o in self.outputs:
            if o in names:
                cols.append(X[:, names.index(o)])
            elif o in joints:
                cols.append(X[:, joints[o]])
            elif o in _EULER:
                from ornithopter.rotations import quat_to_euler

                cols.append(quat_to_euler(X[:, 3:7])[:, _EULER.index(o)])
            elif o in _AIR:
                uvw = X[:, 7:10]
                V = np.linalg.norm(uvw, axis=1)
                cols.append(V if o == "airspeed" else np.arctan2(uvw[:, 2], uvw[:, 0])
                            if o == "alpha" else np.arcsin(np.clip(uvw[:, 1] / V, -1, 1)))
            else:
                if aux is None:
                    aux = outputs_k(np.ascontiguousarray(t), np.ascontiguousarray(X),
                                    np.ascontiguousarray(u), P)
                cols.append(aux[:, AUX_NAMES.index(o)])
        return np.column_stack(cols)

    def manoeuvre(self, log, *, x0: np.ndarray, t0: float | None = None,
                  t1: float | None = None, name: str = "") -> Manoeuvre:
        """A :class:`~ornithopter.sysid.Manoeuvre` from a FlightLog: the model's inputs and
        this adapter's outputs as channels, ``x0`` the full state at the first sample."""
        return Manoeuvre.from_log(log, self.model.input_names, self.outputs, x0=x0, t0=t0,
                                  t1=t1, name=name)


def _euler_sens(q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """3-2-1 Euler angles (N, 3) of quaternions q (N, 4) and their derivatives (N, n_d, 3)
    along dq (N, n_d, 4), differentiating the normalisation too.

    phi = atan2(c32, c33), theta = asin(-c31), psi = atan2(c21, c11) with the DCM entries
    of q_nb (DESIGN.md); d atan2(a, b) = (b da - a db) / (a^2 + b^2) and
    d asin(s) = ds / sqrt(1 - s^2) (away from gimbal lock, where the angles themselves are
    singular).
    """
    from ornithopter.rotations import quat_to_euler

    n = np.linalg.norm(q, axis=1)
    qh = q / n[:, None]
    # derivative of q / |q|: (dq - qh (qh . dq)) / |q|
    dqh = (dq - qh[:, None, :] * np.einsum("ni,nji->nj", qh, dq)[:, :, None]) / n[:, None, None]
    q0, q1, q2, q3 = (qh[:, i][:, None] for i in range(4))
    d0, d1, d2, d3 = (dqh[:, :, i] for i in range(4))
    c32 = 2 * (q2 * q3 + q0 * q1)
    c33 = 1 - 2 * (q1 * q1 + q2 * q2)
    c31 = 2 * (q1 * q3 - q0 * q2)
    c21 = 2 * (q1 * q2 + q0 * q3)
    c11 = 1 - 2 * (q2 * q2 + q3 * q3)
    dc32 = 2 * (d2 * q3 + q2 * d3 + d0 * q1 + q0 * d1)
    dc33 = -4 * (q1 * d1 + q2 * d2)
    dc31 = 2 * (d1 * q3 + q1 * d3 - d0 * q2 - q0 * d2)
    dc21 = 2 * (d1 * q2 + q1 * d2 + d0 * q3 + q0 * d3)
    dc11 = -4 * (q2 * d2 + q3 * d3)
    dphi = (c33 * dc32 - c32 * dc33) / (c32 * c32 + c33 * c33)
    dtheta = -dc31 / np.sqrt(np.maximum(1 - c31 * c31, 1e-300))
    dpsi = (c11 * dc21 - c21 * dc11) / (c21 * c21 + c11 * c11)
    return quat_to_euler(qh), np.stack([dphi, dtheta, dpsi], axis=2)


def _air_sens(name: str, uvw: np.ndarray, duvw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Airspeed, alpha or beta (still air) of body velocities (N, 3) and their derivatives
    (N, n_d) along duvw (N, n_d, 3): V = |v|, alpha = atan2(w, u), beta = asin(v / V)."""
    u, v, w = (uvw[:, i][:, None] for i in range(3))
    du, dv, dw = (duvw[:, :, i] for i in range(3))
    V = np.sqrt(u * u + v * v + w * w)
    dV = (u * du + v * dv + w * dw) / V
    if name == "airspeed":
        return V[:, 0], dV
    if name == "alpha":
        return np.arctan2(w, u)[:, 0], (u * dw - w * du) / (u * u + w * w)
    s = np.clip(v / V, -1, 1)
    return np.arcsin(s)[:, 0], (dv / V - v * dV / (V * V)) / np.sqrt(np.maximum(1 - s * s, 1e-300))
