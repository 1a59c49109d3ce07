"""Benchmark: output-error ML vs scipy.optimize.least_squares on the same problem.

Problem (the flight model has its own benchmark, bench_identify): a 4-state longitudinal
linear model (u, w, q, θ) with 10 unknown stability and control derivatives, one elevator input
(an orthogonal multisine plus a 3-2-1-1), 20 s at 200 Hz, four noisy outputs. Both
estimators start from the same point (every derivative 30 % off). least_squares uses a
finite-difference Jacobian ('2-point') and the residuals weighted by the output-error
method's final noise covariance, so that both minimise the same cost and their estimates
can be compared. Printed: wall times, numbers of full simulations, ratios, and the
largest relative difference of the estimates.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

from ornithopter.data.fourier import czt_spectrum, fourier_transform
from ornithopter.sim.inputs import design_multisines, input_3211
from ornithopter.sysid import LinearStateSpaceModel, Manoeuvre, lesq, output_error

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import best_of

G = 9.80665
REPEAT = 3  # best of 3 for the timed fits (shared, noisy machine)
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


def _step_left(model, man, theta, w):
    """max |d| / sigma of the Gauss-Newton step d to the minimum of the fixed-weight cost
    from theta (exact sensitivities): which estimate stopped short, and by how much."""
    y, dy, _ = model.simulate_sensitivity(theta, man, None)
    r = ((man.y - y) * w).reshape(-1)
    J = (dy * w[None, :, None]).reshape(-1, dy.shape[2])
    M = J.T @ J
    d = np.linalg.solve(M, J.T @ r)
    return float(np.max(np.abs(d) / np.sqrt(np.diag(np.linalg.inv(M)))))


def run() -> dict:
    model, man = _problem()
    start = TRUE * 1.3
    model.simulate(TRUE, man, np.zeros(4))  # compile outside the timings
    model.simulate_sensitivity(TRUE, man, np.zeros(4))

    t_oe, oe = best_of(lambda: output_error(model, man, start), repeat=REPEAT)
    t_oe_fd, oe_fd = best_of(lambda: output_error(model, man, start, sensitivity="central"),
                             repeat=REPEAT)

    w = 1.0 / np.sqrt(np.diag(oe.noise_cov))
    count = [0]

    def fun(th):
        count[0] += 1
        return ((man.y - model.simulate(th, man, np.zeros(4))) * w).ravel()

    peers = {}
    for jac in ("2-point", "3-point"):
        def fit(jac=jac):
            count[0] = 0
            return least_squares(fun, start, jac=jac, method="trf", xtol=1e-12, ftol=1e-12,
                                 gtol=1e-12)

        t_ls, ls = best_of(fit, repeat=REPEAT)
        peers[jac] = (t_ls, count[0], ls.x, 0.5 * float(ls.fun @ ls.fun))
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
         "ratio": oe_fd.n_simulations / n_ls,
         "target": "- (informative: central differences cost 2 n_p + 1 runs per iteration)"},
        {"case": "least_squares 2-point wall time", "value": t_ls, "unit": "s", "peer": None,
         "ratio": None, "target": "reference"},
        {"case": "least_squares 2-point simulations", "value": n_ls, "unit": "runs",
         "peer": None, "ratio": None, "target": "reference"},
        {"case": "least_squares 3-point wall time", "value": t_ls3, "unit": "s", "peer": None,
         "ratio": None, "target": "reference"},
        {"case": "least_squares 3-point simulations", "value": n_ls3, "unit": "runs",
         "peer": None, "ratio": None, "target": "reference"},
        {"case": "max relative difference of estimates, OE vs least_squares 2-point",
         "value": diff, "unit": "-", "peer": peer, "ratio": None,
         "target": "- (see the step left: the 2-point Jacobian's noise stops LS2 short)"},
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
    for key, x in (("OE", oe.theta), ("least_squares 2-point", x_ls),
                   ("least_squares 3-point", x_ls3)):
        results.append({"case": f"Gauss-Newton step left to the minimum (exact sensitivities): "
                        f"{key}, / CR bound", "value": _step_left(model, man, x, w),
                        "unit": "sigma", "peer": None, "ratio": None, "target": "-"})
    results += _equation_error_and_fourier()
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


def _best(fn, repeat=3):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def _equation_error_and_fourier() -> list[dict]:
    rng = np.random.default_rng(1)
    n, p = 20000, 10
    X = np.column_stack([np.ones(n), rng.standard_normal((n, p - 1)).cumsum(axis=0) / 50])
    z = X @ rng.standard_normal(p) + lfilter([1.0], [1.0, -0.8], rng.standard_normal(n))
    t_lesq = _best(lambda: lesq(X, z))
    t_np = _best(lambda: np.linalg.lstsq(X, z, rcond=None))
    dt = 0.005
    x = rng.standard_normal((n, 4))
    f = np.linspace(0.05, 5.0, 200)
    t_ft = _best(lambda: fourier_transform(x, dt, f))
    tt = np.arange(n) * dt

    def direct():
        return dt * np.exp(-2j * np.pi * np.outer(f, tt)) @ x

    t_direct = _best(direct)
    t_czt = _best(lambda: czt_spectrum(x, dt, f_start=0.05, f_stop=5.0, n_points=200))
    t_ms = _best(lambda: design_multisines(3, 20.0, f_min=0.1, f_max=3.0, flap_frequency=4.0),
                 repeat=1)
    return [
        {"case": "lesq N=20000 n_p=10 with coloured-residual bounds", "value": t_lesq,
         "unit": "s", "peer": "numpy.linalg.lstsq (estimates only)", "ratio": t_lesq / t_np,
         "target": "informative (extra work: SVD, FFT autocorrelation, projection debias)"},
        {"case": "finite Fourier integral (cubic), 20000 x 4 samples, 200 frequencies",
         "value": t_ft, "unit": "s", "peer": "direct matrix DFT (rectangle rule)",
         "ratio": t_ft / t_direct, "target": "ratio ~ 1 (end corrections are O(M))"},
        {"case": "chirp-z zoom spectrum, 20000 x 4 samples, 200 points", "value": t_czt,
         "unit": "s", "peer": "direct matrix DFT", "ratio": t_czt / t_direct,
         "target": "ratio < 1"},
        {"case": "design 3 orthogonal multisines (20 s, 0.1-3 Hz, flap 4 Hz excluded)",
         "value": t_ms, "unit": "s", "peer": None, "ratio": None, "target": "< 10 s"},
    ]


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
