"""Benchmark: output-error ML vs scipy.optimize.least_squares on the same problem.

Problem (until the nonlinear flight-model adapter exists): a 4-state longitudinal linear
model (u, w, q, θ) with 10 unknown stability and control derivatives, one elevator input
(an orthogonal multisine plus a 3-2-1-1), 20 s at 200 Hz, four noisy outputs. Both
estimators start from the same point (every derivative 30 % off). least_squares uses a
finite-difference Jacobian ('2-point') and the residuals weighted by the output-error
method's final noise covariance, so that both minimise the same cost and their estimates
can be compared. Printed: wall times, numbers of full simulations, ratios, and the
largest relative difference of the estimates.
"""

from __future__ import annotations

import json
import time

import numpy as np
from scipy.optimize import least_squares

from ornithopter.sim.inputs import design_multisines, input_3211
from ornithopter.sysid import LinearStateSpaceModel, Manoeuvre, output_error

G = 9.80665
U0 = 4.0  # trim airspeed [m/s]
TRUE = np.array([-0.25, 0.4, -0.9, -3.0, 0.6, -4.0, -3.5, 0.3, -2.0, -18.0])
NAMES = ("X_u", "X_w", "Z_u", "Z_w", "M_u", "M_w", "M_q", "X_de", "Z_de", "M_de")


def matrices(th):
    x_u, x_w, z_u, z_w, m_u, m_w, m_q, x_d, z_d, m_d = th
    A = np.array([
        [x_u, x_w, 0.0, -G],
        [z_u, z_w, U0, 0.0],
        [m_u, m_w, m_q, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ])
    B = np.array([[x_d], [z_d], [m_d], [0.0]])
    return A, B, np.eye(4), np.zeros((4, 1))


def _problem(seed=0):
    dt, T = 0.005, 20.0
    t = np.arange(round(T / dt) + 1) * dt
    ms = design_multisines(1, T, f_min=0.05, f_max=2.0, amplitude=0.03)
    u = ms(t)[:, 0] + input_3211(t, amplitude=0.03, unit=0.4, start=1.0)
    model = LinearStateSpaceModel(matrices, 10, 4, names=NAMES)
    clean = model.simulate(TRUE, Manoeuvre(t, u, np.zeros((t.size, 4))), np.zeros(4))
    rng = np.random.default_rng(seed)
    sigma = np.array([0.02, 0.02, 0.01, 0.002])
    z = clean + sigma * rng.standard_normal(clean.shape)
    return model, Manoeuvre(t, u, z)


def run() -> dict:
    model, man = _problem()
    start = TRUE * 1.3
    model.simulate(TRUE, man, np.zeros(4))  # compile outside the timings
    model.simulate_sensitivity(TRUE, man, np.zeros(4))

    t0 = time.perf_counter()
    oe = output_error(model, man, start)
    t_oe = time.perf_counter() - t0

    t0 = time.perf_counter()
    oe_fd = output_error(model, man, start, sensitivity="central")
    t_oe_fd = time.perf_counter() - t0

    w = 1.0 / np.sqrt(np.diag(oe.noise_cov))
    count = [0]

    def fun(th):
        count[0] += 1
        return ((man.y - model.simulate(th, man, np.zeros(4))) * w).ravel()

    peers = {}
    for jac in ("2-point", "3-point"):
        count[0] = 0
        t0 = time.perf_counter()
        ls = least_squares(fun, start, jac=jac, method="trf", xtol=1e-12, ftol=1e-12,
                           gtol=1e-12)
        peers[jac] = (time.perf_counter() - t0, count[0], ls.x, 0.5 * float(ls.fun @ ls.fun))
    t_ls, n_ls, x_ls, _ = peers["2-point"]
    t_ls3, n_ls3, x_ls3, _ = peers["3-point"]
    cost_oe = 0.5 * float(fun(oe.theta) @ fun(oe.theta))
    diff = float(np.max(np.abs(x_ls - oe.theta) / np.abs(oe.theta)))
    diff3 = float(np.max(np.abs(x_ls3 - oe.theta) / np.abs(oe.theta)))
    diff_fd = float(np.max(np.abs(oe_fd.theta - oe.theta) / np.abs(oe.theta)))
    err = float(np.max(np.abs(oe.theta - TRUE) / oe.std_err))
    peer = "scipy.optimize.least_squares (2-point Jacobian)"
    results = [
        {"case": "output_error (forward sensitivities) wall time", "value": t_oe, "unit": "s",
         "peer": peer, "ratio": t_oe / t_ls, "target": "ratio <= 1"},
        {"case": "output_error (forward sensitivities) simulations", "value": oe.n_simulations,
         "unit": "runs", "peer": peer, "ratio": oe.n_simulations / n_ls,
         "target": "ratio < 1"},
        {"case": "output_error (central differences) wall time", "value": t_oe_fd, "unit": "s",
         "peer": peer, "ratio": t_oe_fd / t_ls, "target": "ratio <= 1"},
        {"case": "output_error (central differences) simulations",
         "value": oe_fd.n_simulations, "unit": "runs", "peer": peer,
         "ratio": oe_fd.n_simulations / n_ls, "target": "ratio < 1"},
        {"case": "least_squares 2-point wall time", "value": t_ls, "unit": "s", "peer": None,
         "ratio": None, "target": "reference"},
        {"case": "least_squares 2-point simulations", "value": n_ls, "unit": "runs",
         "peer": None, "ratio": None, "target": "reference"},
        {"case": "least_squares 3-point wall time", "value": t_ls3, "unit": "s", "peer": None,
         "ratio": None, "target": "reference"},
        {"case": "least_squares 3-point simulations", "value": n_ls3, "unit": "runs",
         "peer": None, "ratio": None, "target": "reference"},
        {"case": "max relative difference of estimates, OE vs least_squares 2-point",
         "value": diff, "unit": "-", "peer": peer, "ratio": None, "target": "<= 1e-6"},
        {"case": "max relative difference of estimates, OE vs least_squares 3-point",
         "value": diff3, "unit": "-", "peer": "least_squares 3-point", "ratio": None,
         "target": "<= 1e-6"},
        {"case": "weighted cost at the estimate: least_squares 2-point minus OE",
         "value": peers["2-point"][3] - cost_oe, "unit": "-", "peer": peer, "ratio": None,
         "target": ">= 0 (OE not worse)"},
        {"case": "max relative difference, OE sensitivities vs central differences",
         "value": diff_fd, "unit": "-", "peer": None, "ratio": None, "target": "<= 1e-6"},
        {"case": "max |estimate - truth| / CR bound", "value": err, "unit": "sigma",
         "peer": None, "ratio": None, "target": "< 4"},
    ]
    return {
        "name": "sysid",
        "results": results,
        "notes": (
            f"linear longitudinal model, 10 parameters, {man.t.size} samples (20 s at 200 Hz), "
            f"4 outputs; OE {oe.iterations} iterations; forward sensitivity equations built "
            "(exact, for the linear adapter); the nonlinear flight-model case of issue 5 "
            "waits for the flight-model adapter."
        ),
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
