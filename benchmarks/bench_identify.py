"""Benchmark: nonlinear output error on the full flight model vs scipy.optimize.least_squares.

Ten parameters of the default vehicle flown with its identified-tail surface
(``FlightModel(surfaces=["wing_right", "wing_left", "tail_poly"])``): eight longitudinal
tail-polynomial coefficients (three of them 0 in the file) and the tail-pitch servo's natural
frequency and damping ratio. A 20 s, 200 Hz record (an elevator multisine) is simulated by
the compiled flight model at the file's values with seeded white noise on u, w, q, theta
and tail_pitch. Every estimator starts from the same perturbed values:

- ``orn.sysid.output_error`` (Gauss–Newton, noise covariance re-estimated) with the flight
  model's forward sensitivity equations (:mod:`ornithopter.sim.sensitivity`): each
  accepted trial run is the next iteration's sensitivity pass, climbing a ladder as the
  minimum nears -- coarse passes (Heun's step for the sensitivities, 1 + n_p/2 RHS
  evaluations per stage) while the predicted relative cost decrease is >= 1e-3, then
  one-sided RK4-tangent passes (1 + n_p), then the central-JVP pass (1 + 2 n_p) below
  1e-5 -- and a plain run for the step predicted to be the last. Timed on all the CPUs
  the process may use (the pass splits its directions over threads, bit-identical
  results) and on one thread; for reference also without the refinement, with
  central-JVP sensitivities throughout and with the estimator's central differences of
  whole simulations (2 n_p + 1 runs per iteration);
- ``scipy.optimize.least_squares`` (trust region, 2-point and 3-point finite-difference
  Jacobians, tight tolerances) on the same residuals weighted by the output-error
  estimate's final R^-1/2 -- the problem output error solves at its fixed point -- and,
  to separate the optimiser from its Jacobian, with the central-JVP sensitivities as
  ``jac``.

Reported: wall time, full simulations, RHS evaluations (a sensitivity pass is counted
both as one pass and by its RHS evaluations; "simulation equivalents" = RHS evaluations /
those of one plain run), the differences of the estimates, and for each estimate the
Gauss–Newton step that remains to the minimum of the fixed-weight cost (computed with
the central-JVP sensitivities): it tells which estimator stopped short and by how much.
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

import ornithopter as orn
from ornithopter.sysid import Manoeuvre, output_error
from ornithopter.sysid.workflows.flight_oe import FlightOutputErrorModel

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import best_of

# (the drive's gain / offset are left out: a 1 % frequency error slips the stroke phase by a
# whole cycle over 20 s, which makes the cost surface of any time-domain fit multimodal)
PARAMS = ["tail_poly.CX.1", "tail_poly.CX.alpha", "tail_poly.CX.alpha^2", "tail_poly.CZ.1",
          "tail_poly.CZ.alpha", "tail_poly.CZ.alpha^2", "tail_poly.Cm.1", "tail_poly.Cm.alpha",
          "tail_pitch_servo.natural_frequency", "tail_pitch_servo.damping_ratio"]
OUTPUTS = ["u", "w", "q", "theta", "tail_pitch"]
NOISE = np.array([0.05, 0.05, 0.05, 0.005, 0.003])
ZERO_START = 0.02  # start of the parameters whose file value is 0
REPEAT = 2  # best of 2 for the timed headline fits (shared, noisy machine)


def problem(seed: int = 0):
    fm = orn.FlightModel(surfaces=["wing_right", "wing_left", "tail_poly"])
    model = FlightOutputErrorModel(fm, PARAMS, OUTPUTS)
    t = np.arange(4001) * 0.005
    thr = np.full(t.size, 0.8)
    elev = -0.25 + 0.06 * (np.sin(2 * np.pi * 0.35 * t) + np.sin(2 * np.pi * 1.1 * t + 1.0)
                           + np.sin(2 * np.pi * 2.3 * t + 2.0))
    u = np.column_stack([thr, elev, np.zeros(t.size)])
    x0 = fm.initial_state(airspeed=5.0, pitch=0.4, throttle=0.8, servo_u=[-0.25, 0.0])
    clean = model.simulate(model.theta0, Manoeuvre(t, u, np.zeros((t.size, len(OUTPUTS))),
                                                   x0=x0))
    if not np.all(np.isfinite(clean)):
        raise RuntimeError("the benchmark flight diverged")
    rng = np.random.default_rng(seed)
    man = Manoeuvre(t, u, clean + NOISE * rng.standard_normal(clean.shape), x0=x0)
    start = model.theta0 * (1 + 0.1 * np.array([1, -1, 1, -1, 1, -1, 1, -1, 1, -1]))
    start[model.theta0 == 0] = ZERO_START
    return model, man, start


def _remaining(gn_model, man, theta, R):
    """Gauss–Newton step left to the fixed-weight minimum: max |d| / sigma and
    max |d| / max(|theta|, 1e-3), with accurate (central-JVP) sensitivities."""
    y, dy, _ = gn_model.simulate_sensitivity(theta, man)
    w = 1.0 / np.sqrt(np.diag(R))
    r = ((man.y - y) * w).reshape(-1)
    J = (dy * w[None, :, None]).reshape(-1, dy.shape[2])
    M = J.T @ J
    d = np.linalg.solve(M, J.T @ r)
    sig = np.sqrt(np.diag(np.linalg.inv(M)))
    return float(np.max(np.abs(d) / sig)), float(np.max(np.abs(d) / np.maximum(np.abs(theta),
                                                                               1e-3)))


def _rel(a, b):
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-3)))


def run() -> dict:
    model, man, start = problem()
    fm = model.model
    n_steps = man.t.size - 1
    per_run = 4 * n_steps  # RHS evaluations of one plain simulation
    fwd = FlightOutputErrorModel(fm, PARAMS, OUTPUTS, sensitivities="forward")
    fwd1 = FlightOutputErrorModel(fm, PARAMS, OUTPUTS, sensitivities="forward", threads=1)
    fcen = FlightOutputErrorModel(fm, PARAMS, OUTPUTS, sensitivities="forward-central")
    cen = FlightOutputErrorModel(fm, PARAMS, OUTPUTS, sensitivities="central")
    # load the compiled kernels before timing (their compilation is `make warm`'s job)
    tiny = Manoeuvre(man.t[:3], man.u[:3], man.y[:3], x0=man.x0)
    fwd.simulate_sensitivity(start, tiny)
    fcen.simulate_sensitivity(start, tiny)
    oes = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for key, m, refine in (("forward", fwd, True), ("forward, 1 thread", fwd1, True),
                               ("forward, refine=False", fwd, False),
                               ("forward-central", fcen, True), ("central", cen, True)):
            def fit(m=m, refine=refine):
                m.counter.reset()
                return output_error(m, man, start, max_iter=20, refine=refine)

            t_fit, oe = best_of(fit, repeat=REPEAT if key.startswith("forward") else 1)
            oes[key] = (oe, t_fit, m.counter.rhs_evaluations, m.counter.sensitivity_passes,
                        m.counter.simulations)
    oe, t_oe, rhs_oe, passes_oe, sims_oe = oes["forward"]
    w = 1.0 / np.sqrt(np.diag(oe.noise_cov))
    count = [0]

    def resid(theta):
        count[0] += 1
        y = model.simulate(theta, man)
        if not np.all(np.isfinite(y)):
            return np.full(man.y.size, 1e6)
        return ((man.y - y) * w).ravel()

    def jac(theta):
        _y, dy, _ = fcen.simulate_sensitivity(theta, man)
        return -(dy * w[None, :, None]).reshape(-1, dy.shape[2])

    tight = {"ftol": 1e-12, "xtol": 1e-12, "gtol": 1e-12}

    def fit_ls():
        count[0] = 0
        return least_squares(resid, start, jac="2-point", x_scale="jac", diff_step=1e-6,
                             **tight)

    t_ls, ls = best_of(fit_ls, repeat=REPEAT)
    n_ls = count[0]
    count[0] = 0
    t0 = time.perf_counter()
    # ftol off here too: the 3-point Jacobian is accurate enough (~1e-10) for the trust
    # region to walk on until the step criterion (xtol) stops it ~1e-6 sigma from the
    # minimum; with ftol on it stops earlier, where the relative cost change drops below
    # what 20 000 residuals can resolve
    ls3 = least_squares(resid, start, jac="3-point", x_scale="jac", diff_step=1e-5,
                        ftol=None, xtol=1e-15, gtol=1e-15)
    t_ls3 = time.perf_counter() - t0
    n_ls3 = count[0]
    count[0] = 0
    fcen.counter.reset()
    # (ftol off: a relative cost change of ~1e-15 is reached ~1e-6 sigma from the minimum)
    lsj = least_squares(resid, start, jac=jac, x_scale="jac", ftol=None, xtol=1e-12,
                        gtol=1e-12)
    n_lsj = count[0]
    left = {k: _remaining(fcen, man, v[0].theta, oe.noise_cov) for k, v in oes.items()}
    left_ls = {k: _remaining(fcen, man, x, oe.noise_cov)
               for k, x in (("2-point", ls.x), ("3-point", ls3.x), ("jac", lsj.x))}
    sd = oe.std_err
    truth_sigma = float(np.max(np.abs(oe.theta - model.theta0) / sd))
    row = {"peer": None, "ratio": None, "target": "-"}
    t_oe1 = oes["forward, 1 thread"][1]
    res = [
        {"case": f"output_error (forward sensitivities, {fwd.threads} threads) wall time",
         "value": t_oe, "unit": "s", "peer": "scipy least_squares (2-point FD)",
         "ratio": t_oe / t_ls, "target": "ratio <= 1"},
        {"case": "output_error (forward sensitivities, 1 thread) wall time", "value": t_oe1,
         "unit": "s", "peer": "scipy least_squares (2-point FD)", "ratio": t_oe1 / t_ls,
         "target": "ratio <= 1"},
        {"case": "output_error (forward) full simulations (plain runs + sensitivity passes)",
         "value": float(oe.n_simulations), "unit": "runs",
         "peer": "scipy least_squares (2-point FD)", "ratio": oe.n_simulations / n_ls,
         "target": "ratio < 1"},
        {**row, "case": "output_error (forward) sensitivity passes", "value": float(passes_oe),
         "unit": "passes"},
        {"case": f"output_error (forward, {fwd.threads} threads) RHS evaluations / plain run "
         "(each thread repeats the nominal evaluation)", "value": rhs_oe / per_run,
         "unit": "runs", "peer": "scipy least_squares (2-point FD)",
         "ratio": rhs_oe / per_run / n_ls, "target": "-"},
        {"case": "output_error (forward, 1 thread) RHS evaluations / plain run",
         "value": oes["forward, 1 thread"][2] / per_run, "unit": "runs",
         "peer": "scipy least_squares (2-point FD)",
         "ratio": oes["forward, 1 thread"][2] / per_run / n_ls, "target": "ratio < 1"},
        {**row, "case": "least_squares (2-point) wall time", "value": t_ls, "unit": "s"},
        {**row, "case": "least_squares (2-point) full simulations", "value": float(n_ls),
         "unit": "runs"},
        {**row, "case": "least_squares (3-point) wall time", "value": t_ls3, "unit": "s"},
        {**row, "case": "least_squares (3-point) full simulations", "value": float(n_ls3),
         "unit": "runs"},
    ]
    for key in ("forward, refine=False", "forward-central", "central"):
        _o, t_k, rhs_k, _p, _s = oes[key]
        res.append({"case": f"output_error ({key}) wall time", "value": t_k, "unit": "s",
                    "peer": "scipy least_squares (2-point FD)", "ratio": t_k / t_ls,
                    "target": "-"})
        res.append({**row, "case": f"output_error ({key}) RHS evaluations / plain run",
                    "value": rhs_k / per_run, "unit": "runs"})
    res += [
        {"case": "estimates: max |LS(jac = central-JVP) - OE(forward)| / max(|OE|, 1e-3)",
         "value": _rel(lsj.x, oe.theta), "unit": "1",
         "peer": "least_squares, accurate jac", "ratio": None, "target": "<= 1e-6"},
        {"case": "estimates: max |LS(jac = central-JVP) - OE(forward-central)| / max(|OE|, "
         "1e-3)", "value": _rel(lsj.x, oes["forward-central"][0].theta), "unit": "1",
         "peer": "least_squares, accurate jac", "ratio": None, "target": "<= 1e-6"},
        {"case": "estimates: max |LS3 - OE(forward)| / max(|OE|, 1e-3)",
         "value": _rel(ls3.x, oe.theta), "unit": "1", "peer": "least_squares 3-point",
         "ratio": None, "target": "<= 1e-6"},
        {"case": "estimates: max |LS2 - OE(forward)| / max(|OE|, 1e-3)",
         "value": _rel(ls.x, oe.theta), "unit": "1", "peer": "least_squares 2-point",
         "ratio": None, "target": "- (2-point FD noise limits LS2)"},
        {**row, "case": "estimates: max |LS3 - OE(forward)| / CR bound",
         "value": float(np.max(np.abs(ls3.x - oe.theta) / sd)), "unit": "sigma"},
    ]
    for key, (sig, rel) in left.items():
        res.append({**row, "case": f"step left to the minimum: OE ({key}), / CR bound",
                    "value": sig, "unit": "sigma"})
        res.append({**row, "case": f"step left to the minimum: OE ({key}), relative",
                    "value": rel, "unit": "1"})
    for key, (sig, rel) in left_ls.items():
        res.append({**row, "case": f"step left to the minimum: least_squares ({key}), / CR "
                    "bound", "value": sig, "unit": "sigma"})
        res.append({**row, "case": f"step left to the minimum: least_squares ({key}), "
                    "relative", "value": rel, "unit": "1"})
    res += [
        {**row, "case": "OE estimates vs truth: max |error| / CR bound", "value": truth_sigma,
         "unit": "sigma", "target": "< 3-4"},
        {**row, "case": "output_error (forward) iterations", "value": float(oe.iterations),
         "unit": "1"},
    ]
    notes = (f"10 parameters, 20 s at 200 Hz (4001 samples, {len(OUTPUTS)} outputs); OE "
             f"converged={oe.converged} in {oe.iterations} iterations ({passes_oe} "
             f"sensitivity passes + {sims_oe} plain runs, {rhs_oe} RHS evaluations = "
             f"{rhs_oe / per_run:.0f} plain-run equivalents); least_squares 2-point status "
             f"{ls.status}, 3-point {ls3.status}, with the central-JVP jac {lsj.status} "
             f"({n_lsj} runs + {lsj.njev} sensitivity passes). Forward sensitivity "
             "equations: built (ornithopter.sim.sensitivity). least_squares' trust region "
             "accepts steps on cost decreases, which a 20 000-residual cost resolves only to "
             "~1e-16 relative, so even with an accurate jac it can stop up to ~1e-6 sigma "
             "short (seen in some runs); its finite-difference Jacobians of whole 20 s runs "
             "carry rounding that the flight amplifies (1e-6..1e-5 sigma short). The 'step "
             "left' rows (Gauss-Newton step to the "
             "fixed-weight minimum, central-JVP sensitivities) say which estimate stopped "
             "short. Wall times on a shared machine: compare with best-of-N ratios")
    return {"name": "identify", "results": res, "notes": notes}


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
