"""Benchmark: 10 s of flight of the full model at 1 kHz RK4 vs SciPy's DOP853.

The full model: multibody (5 bodies, 4 prescribed joints) + 2 x 8 wing strips + tail plate +
flapping drive + two servos, in the hand-tuned cruise of the default vehicle (constant
throttle and tail). Timed:

* our compiled fixed-step RK4 loop (``rk4_k``) for 10 s at dt = 1 ms, and the whole
  ``orn.simulate`` call (RK4 + outputs + sensors + FlightLog);
* ``scipy.integrate.solve_ivp`` (DOP853) driving the *same compiled* right-hand side, at the
  tolerance whose final-state error (against a tight DOP853 reference) matches RK4's.

Targets (issue 3): RK4 10 s <= 100 ms (>= 100x real time) and >= 10x faster than DOP853 at
matched accuracy.
"""

from __future__ import annotations

import json
import time

import numpy as np

DURATION = 10.0
DT = 1e-3
ACC_T = 1.0  # accuracy matching over the first second (DOP853 is slow)


def _best(fn, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def run() -> dict:
    from scipy.integrate import solve_ivp

    import ornithopter as orn
    from ornithopter.sim.flight import flight_rhs_k, rk4_k

    model = orn.FlightModel()
    controls = {"throttle": 0.8, "elevator": -0.25, "rudder": 0.0}
    u = np.array([controls[k] for k in model.input_names])
    x0 = model.initial_state(airspeed=5.0, pitch=0.4, throttle=0.8, servo_u=[-0.25, 0.0])
    P = model.params
    n = round(DURATION / DT)
    U = np.tile(u, (2 * n + 1, 1))
    rk4_k(x0, 0.0, DT, 10, U, P)  # warm
    t_rk4 = _best(lambda: rk4_k(x0, 0.0, DT, n, U, P))
    t_sim = _best(lambda: orn.simulate(model, DURATION, controls=controls, x0=x0, seed=0),
                  repeat=2)

    def fun(t, x):
        return flight_rhs_k(t, x, u, P)

    def dop(rtol, T):
        return solve_ivp(fun, (0.0, T), x0, method="DOP853", rtol=rtol, atol=rtol * 1e-2)

    ref = dop(1e-12, ACC_T).y[:, -1]
    m = round(ACC_T / DT)
    err_rk4 = float(np.linalg.norm(rk4_k(x0, 0.0, DT, m, U[: 2 * m + 1], P)[0][-1] - ref))
    matched = None
    for rtol in (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10):
        e = float(np.linalg.norm(dop(rtol, ACC_T).y[:, -1] - ref))
        if e <= err_rk4:
            matched = (rtol, e)
            break
    rtol = matched[0] if matched else 1e-10
    sol = dop(rtol, DURATION)
    t0 = time.perf_counter()
    sol = dop(rtol, DURATION)
    t_dop = time.perf_counter() - t0
    results = [
        {"case": "RK4 1 kHz, 10 s of flight (compiled loop)", "value": t_rk4, "unit": "s",
         "peer": "solve_ivp DOP853 (same compiled RHS)", "ratio": t_rk4 / t_dop,
         "target": "<= 0.100 s; ratio <= 0.1"},
        {"case": "real-time factor of the compiled loop", "value": DURATION / t_rk4,
         "unit": "x", "peer": None, "ratio": None, "target": ">= 100"},
        {"case": "orn.simulate 10 s (RK4 + outputs + sensors + log)", "value": t_sim,
         "unit": "s", "peer": None, "ratio": None, "target": "-"},
        {"case": f"DOP853 10 s at rtol {rtol:g} ({sol.nfev} RHS calls)", "value": t_dop,
         "unit": "s", "peer": None, "ratio": None, "target": "-"},
        {"case": "final-state error after 1 s: RK4 1 ms", "value": err_rk4, "unit": "-",
         "peer": None, "ratio": None, "target": "-"},
        {"case": "final-state error after 1 s: DOP853 at matched rtol",
         "value": matched[1] if matched else float("nan"), "unit": "-", "peer": None,
         "ratio": None, "target": "-"},
        {"case": "RHS evaluation (compiled, mean inside the RK4 loop)",
         "value": t_rk4 / (4 * n) * 1e6, "unit": "us", "peer": None, "ratio": None,
         "target": "<= 2.5"},
    ]
    return {"name": "flight simulation (issue 3)", "results": results,
            "notes": "Errors are 2-norms of the full state against DOP853 at rtol 1e-12."}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
