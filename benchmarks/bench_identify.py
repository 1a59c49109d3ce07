"""Benchmark: nonlinear output error on the full flight model vs scipy.optimize.least_squares.

Ten parameters of the default vehicle flown with its identified-tail surface
(``FlightModel(surfaces=["wing_right", "wing_left", "tail_poly"])``): eight longitudinal
tail-polynomial coefficients (three of them 0 in the file) and the tail-pitch servo's natural
frequency and damping ratio. A 20 s, 200 Hz record (an elevator multisine) is simulated by
the compiled flight model at the file's values with seeded white noise on u, w, q, theta
and tail_pitch. Both estimators start from the same perturbed values:

- ``orn.sysid.output_error`` (Gauss–Newton, central-difference sensitivities on the
  compiled simulator, noise covariance re-estimated);
- ``scipy.optimize.least_squares`` (trust region, 2-point finite-difference Jacobian) on
  the same residuals weighted by the output-error estimate's final R^-1/2, the problem
  output error solves at its fixed point.

Reported: wall time, number of full 20 s simulations, and the largest difference of the
estimates relative to the Cramér–Rao bounds and to the values.
"""

from __future__ import annotations

import json
import time
import warnings

import numpy as np
from scipy.optimize import least_squares

import ornithopter as orn
from ornithopter.sysid import Manoeuvre, output_error
from ornithopter.sysid.workflows.flight_oe import FlightOutputErrorModel

# (the drive's gain / offset are left out: a 1 % frequency error slips the stroke phase by a
# whole cycle over 20 s, which makes the cost surface of any time-domain fit multimodal)
PARAMS = ["tail_poly.CX.1", "tail_poly.CX.alpha", "tail_poly.CX.alpha^2", "tail_poly.CZ.1",
          "tail_poly.CZ.alpha", "tail_poly.CZ.alpha^2", "tail_poly.Cm.1", "tail_poly.Cm.alpha",
          "tail_pitch_servo.natural_frequency", "tail_pitch_servo.damping_ratio"]
OUTPUTS = ["u", "w", "q", "theta", "tail_pitch"]
NOISE = np.array([0.05, 0.05, 0.05, 0.005, 0.003])
ZERO_START = 0.02  # start of the parameters whose file value is 0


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


def run() -> dict:
    model, man, start = problem()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        oe = output_error(model, man, start, max_iter=20)
        t_oe = time.perf_counter() - t0
    w = 1.0 / np.sqrt(np.diag(oe.noise_cov))
    count = [0]

    def resid(theta):
        count[0] += 1
        y = model.simulate(theta, man)
        if not np.all(np.isfinite(y)):
            return np.full(man.y.size, 1e6)
        return ((man.y - y) * w).ravel()

    t0 = time.perf_counter()
    ls = least_squares(resid, start, jac="2-point", x_scale="jac", ftol=1e-12, xtol=1e-12,
                       gtol=1e-12, diff_step=1e-6)
    t_ls = time.perf_counter() - t0
    n_ls = count[0]
    # the same problem with a central-difference Jacobian (the sensitivities OE uses),
    # for the agreement of the estimates
    count[0] = 0
    ls3 = least_squares(resid, start, jac="3-point", x_scale="jac", ftol=1e-14, xtol=1e-14,
                        gtol=1e-14, diff_step=1e-5)
    n_ls3 = count[0]
    d_sigma = float(np.max(np.abs(ls.x - oe.theta) / oe.std_err))
    d_rel = float(np.max(np.abs(ls.x - oe.theta) / np.maximum(np.abs(oe.theta), 1e-3)))
    d3_rel = float(np.max(np.abs(ls3.x - oe.theta) / np.maximum(np.abs(oe.theta), 1e-3)))
    d3_sigma = float(np.max(np.abs(ls3.x - oe.theta) / oe.std_err))
    truth_sigma = float(np.max(np.abs(oe.theta - model.theta0) / oe.std_err))
    res = [
        {"case": "output_error wall time", "value": t_oe, "unit": "s",
         "peer": "scipy least_squares (2-point FD)", "ratio": t_oe / t_ls,
         "target": "ratio <= 1"},
        {"case": "output_error full simulations", "value": float(oe.n_simulations),
         "unit": "runs", "peer": "scipy least_squares (2-point FD)",
         "ratio": oe.n_simulations / n_ls, "target": "ratio < 1"},
        {"case": "least_squares wall time", "value": t_ls, "unit": "s", "peer": None,
         "ratio": None, "target": "-"},
        {"case": "least_squares full simulations", "value": float(n_ls), "unit": "runs",
         "peer": None, "ratio": None, "target": "-"},
        {"case": "least_squares (3-point) full simulations", "value": float(n_ls3),
         "unit": "runs", "peer": None, "ratio": None, "target": "-"},
        {"case": "estimates: max |LS3 - OE| / max(|OE|, 1e-3)", "value": d3_rel, "unit": "1",
         "peer": "scipy least_squares 3-point", "ratio": None, "target": "<= 1e-6"},
        {"case": "estimates: max |LS3 - OE| / CR bound", "value": d3_sigma, "unit": "sigma",
         "peer": "scipy least_squares 3-point", "ratio": None, "target": "<< 1"},
        {"case": "estimates: max |LS - OE| / max(|OE|, 1e-3)", "value": d_rel, "unit": "1",
         "peer": "scipy least_squares", "ratio": None, "target": "<= 1e-6"},
        {"case": "estimates: max |LS - OE| / CR bound", "value": d_sigma, "unit": "sigma",
         "peer": "scipy least_squares", "ratio": None, "target": "<< 1"},
        {"case": "OE estimates vs truth: max |error| / CR bound", "value": truth_sigma,
         "unit": "sigma", "peer": None, "ratio": None, "target": "< 3-4"},
        {"case": "output_error iterations", "value": float(oe.iterations), "unit": "1",
         "peer": None, "ratio": None, "target": "-"},
    ]
    notes = (f"10 parameters, 20 s at 200 Hz (4001 samples, {len(OUTPUTS)} outputs); OE converged="
             f"{oe.converged}; least_squares status {ls.status} ({ls.message}); "
             "sensitivities by central differences on the compiled simulator (2 n_p + 1 "
             "runs per iteration): forward sensitivity equations were not built")
    return {"name": "identify", "results": res, "notes": notes}


if __name__ == "__main__":
    print(json.dumps(run(), indent=1))
