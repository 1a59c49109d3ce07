"""The full nonlinear flight model as an output-error model (nonlinear output error).

:class:`FlightOutputErrorModel` wraps a :class:`~ornithopter.sim.flight.FlightModel` so that
:func:`ornithopter.sysid.output_error` can fit its physical parameters to flight logs by
maximum likelihood with the multibody dynamics, aerodynamics and actuators in the loop
(Klein & Morelli, *Aircraft System Identification*, 2006, ch. 6; Grauer & Hubbard 2013,
ch. 7). Each simulation runs the compiled fixed-step RK4 of the flight model
(:func:`ornithopter.sim.flight.rk4_k`) with a copy of the packed parameters in which the
chosen entries are replaced; the model's own arrays are never modified. Output
sensitivities are the estimator's central differences on this compiled simulator (forward
sensitivity equations are not implemented).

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

from dataclasses import dataclass, field

import numpy as np

from ornithopter.aero.regression import OUTPUTS, parse_terms
from ornithopter.aero.tail import PLATE_COLS
from ornithopter.errors import ModelError
from ornithopter.sim.flight import AUX_NAMES, FlightModel, FlightParams, outputs_k, rk4_k
from ornithopter.sysid.oem import Manoeuvre

__all__ = ["FlightOutputErrorModel"]

_DRIVE = {"gain": 0, "offset": 1, "time_constant": 2}
_SERVO = {"natural_frequency": 0, "damping_ratio": 1}
_PLATE = {"cn_alpha": PLATE_COLS["cn_alpha"], "cd90": PLATE_COLS["cd90"],
          "cd0": PLATE_COLS["cd0"]}
_EULER = ("phi", "theta", "psi")
_AIR = ("airspeed", "alpha", "beta")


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

    Attributes
    ----------
    names : tuple of str
        The parameter names.
    n_params, n_states : int
        Number of parameters; number of flight-model states.
    theta0 : ndarray
        The parameters' values in the model (vehicle file).
    n_runs : int
        Not tracked (the model is immutable): count simulations with
        ``OutputErrorResult.n_simulations``.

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
        xs = manoeuvre.x0 if x0 is None else x0
        if xs is None:
            raise ModelError("the manoeuvre needs x0 (the full flight state)")
        x = np.ascontiguousarray(xs, dtype=float).copy()
        if x.shape != (self.model.n_x,):
            raise ModelError(f"x0 must have {self.model.n_x} entries")
        x[3:7] /= np.linalg.norm(x[3:7])
        h, n_steps, U = self._grid(manoeuvre)
        X, ok = rk4_k(x, float(manoeuvre.t[0]), h, n_steps, U, P)
        n_y = len(self.outputs)
        if not ok:
            return np.full((manoeuvre.t.size, n_y), np.nan)
        X = X[:: self.substeps]
        return self._outputs(manoeuvre.t, X, manoeuvre.u, P)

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
