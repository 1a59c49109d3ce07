"""Benchmark: 10 s of flight of the full model at 1 kHz RK4 vs SciPy's DOP853.

The full model: multibody (5 bodies, 4 prescribed joints) + 2 x 8 wing strips + tail plate +
flapping drive + two servos, in the hand-tuned cruise of the default vehicle (constant
throttle and tail). Timed:

* our compiled fixed-step RK4 loop (``rk4_k``) for 10 s at dt = 1 ms, and the whole
  ``orn.simulate`` call (RK4 + outputs + sensors + FlightLog);
* a profile: the same compiled loop with parts of the model removed (wings only, tail only,
  no aerodynamic surface, added mass on) and the multibody free-joint RK4 alone
  (``multibody.kernels.rollout_k``), each as us per RHS evaluation inside the loop;
* ``scipy.integrate.solve_ivp`` (DOP853) driving the *same compiled* right-hand side
  (``flight_rhs_k``, called from Python once per stage), at matched accuracy.

Matched accuracy (the method; see ``notes`` in the results): over the first ACC_T seconds
the final-state error (2-norm of the full state) of each integrator is measured against a
tight DOP853 reference (rtol 1e-12, atol 1e-14). DOP853's tolerance is swept from loose to
tight on a quarter-decade grid (rtol = 10^(-k/4), atol = rtol / 100 on every state) and the
*loosest* rtol whose error does not exceed RK4's 1 ms error is used for the 10 s timing, so
DOP853 is not asked for more accuracy than RK4 delivers (to within a quarter decade). Both
timings are the best of several runs; the number of DOP853 RHS calls is reported.

Targets (issue 3): RK4 10 s <= 100 ms (>= 100x real time) and >= 10x faster than DOP853 at
matched accuracy.
"""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np

DURATION = 10.0
DT = 1e-3
ACC_T = 1.0  # accuracy matching over the first second (the tight reference is slow)


def _best(fn, repeat=5):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _profile(model, x0, U, n) -> list[dict]:
    """us per RHS of the compiled RK4 loop for variants of the model (same start, inputs)."""
    import ornithopter as orn
    from ornithopter.multibody.kernels import rollout_k
    from ornithopter.sim.flight import outputs_k, rk4_k

    veh = model.vehicle
    kinds = {s.name: s.kind for s in veh.surfaces}
    active = model.aero.surfaces
    wings = [s for s in active if kinds[s] == "strip_wing"]
    tail = [s for s in active if kinds[s] == "flat_plate"]
    surfs = tuple(dataclasses.replace(s, params={**s.params, "added_mass": True})
                  if s.kind == "strip_wing" else s for s in veh.surfaces)
    variants = {
        "full model": model.params,
        "wings only (2 x 8 strips)": orn.FlightModel(veh, surfaces=wings).params,
        "tail only": orn.FlightModel(veh, surfaces=tail).params,
        "no aerodynamic surface": orn.FlightModel(veh, surfaces=()).params,
        "full model + added mass": orn.FlightModel(
            dataclasses.replace(veh, surfaces=surfs)).params,
    }
    for P in variants.values():
        rk4_k(x0, 0.0, DT, 10, U, P)  # compile / warm
    best = {k: np.inf for k in variants}
    for _ in range(5):  # interleaved rounds, best of each (shared machines)
        for k, P in variants.items():
            t0 = time.perf_counter()
            rk4_k(x0, 0.0, DT, n, U, P)
            best[k] = min(best[k], time.perf_counter() - t0)
    rows = [{"case": f"profile: {k}", "value": v / (4 * n) * 1e6, "unit": "us/RHS",
             "peer": None, "ratio": None, "target": "-"} for k, v in best.items()]
    # the multibody core alone: free-joint CRBA + RNEA + Cholesky of all 11 rows, RK4
    tree = model.system.tree
    nv = model.system.n_v
    p0 = np.zeros(nv + 1)
    p0[3] = 1.0
    v0 = np.zeros(nv)
    v0[0] = 5.0
    tau = np.zeros((n, nv - 6))
    ext = np.zeros((n, nv))
    rollout_k(tree, p0, v0, DT, 10, tau[:10], ext[:10])
    t_mb = _best(lambda: rollout_k(tree, p0, v0, DT, n, tau, ext))
    rows.append({"case": "profile: multibody free-joint RK4 alone (rollout_k)",
                 "value": t_mb / (4 * n) * 1e6, "unit": "us/RHS", "peer": None,
                 "ratio": None, "target": "-"})
    X, _ = rk4_k(x0, 0.0, DT, n, U, model.params)
    T = DT * np.arange(n + 1)
    Uo = U[::2]
    outputs_k(T[:10], X[:10], Uo[:10], model.params)
    t_out = _best(lambda: outputs_k(T, X, Uo, model.params))
    rows.append({"case": "profile: outputs (accelerations, loads, joint torques) per row",
                 "value": t_out / (n + 1) * 1e6, "unit": "us/row", "peer": None,
                 "ratio": None, "target": "-"})
    return rows


def run() -> dict:
    from scipy.integrate import solve_ivp

    import ornithopter as orn
    from ornithopter.sim.flight import flight_rhs_k, rk4_k

    model = orn.FlightModel()
    controls = {"throttle": 0.8, "elevator": -0.35, "rudder": 0.0}
    u = np.array([controls[k] for k in model.input_names])
    x0 = model.initial_state(airspeed=8.0, pitch=0.1, throttle=0.8, servo_u=[-0.35, 0.0])
    P = model.params
    n = round(DURATION / DT)
    U = np.tile(u, (2 * n + 1, 1))
    rk4_k(x0, 0.0, DT, 10, U, P)  # warm
    t_rk4 = _best(lambda: rk4_k(x0, 0.0, DT, n, U, P))
    t_sim = _best(lambda: orn.simulate(model, DURATION, controls=controls, x0=x0, seed=0),
                  repeat=2)
    profile = _profile(model, x0, U, n)

    def fun(t, x):
        return flight_rhs_k(t, x, u, P)

    def dop(rtol, T):
        return solve_ivp(fun, (0.0, T), x0, method="DOP853", rtol=rtol, atol=rtol * 1e-2)

    ref = dop(1e-12, ACC_T).y[:, -1]
    m = round(ACC_T / DT)
    err_rk4 = float(np.linalg.norm(rk4_k(x0, 0.0, DT, m, U[: 2 * m + 1], P)[0][-1] - ref))
    matched = None
    for k in range(12, 45):  # rtol 1e-3 ... 1e-11 in quarter decades, loose to tight
        rtol = 10.0 ** (-k / 4)
        sol = dop(rtol, ACC_T)
        e = float(np.linalg.norm(sol.y[:, -1] - ref))
        if e <= err_rk4:
            matched = (rtol, e, sol.nfev)
            break
    rtol = matched[0] if matched else 1e-11
    sol = dop(rtol, DURATION)
    t_dop = _best(lambda: dop(rtol, DURATION), repeat=2)
    results = [
        {"case": "RK4 1 kHz, 10 s of flight (compiled loop)", "value": t_rk4, "unit": "s",
         "peer": "solve_ivp DOP853 (same compiled RHS)", "ratio": t_rk4 / t_dop,
         "target": "<= 0.100 s; ratio <= 0.1"},
        {"case": "real-time factor of the compiled loop", "value": DURATION / t_rk4,
         "unit": "x", "peer": None, "ratio": None, "target": ">= 100"},
        {"case": "RHS evaluation (compiled, mean inside the RK4 loop)",
         "value": t_rk4 / (4 * n) * 1e6, "unit": "us", "peer": None, "ratio": None,
         "target": "<= 2.5"},
        {"case": "orn.simulate 10 s (RK4 + outputs + sensors + log)", "value": t_sim,
         "unit": "s", "peer": None, "ratio": None, "target": "-"},
        {"case": f"DOP853 10 s at matched rtol {rtol:.3g} ({sol.nfev} RHS calls, "
                 f"{t_dop / sol.nfev * 1e6:.1f} us per call)", "value": t_dop,
         "unit": "s", "peer": None, "ratio": None, "target": "-"},
        {"case": "final-state error after 1 s: RK4 1 ms", "value": err_rk4, "unit": "-",
         "peer": None, "ratio": None, "target": "-"},
        {"case": "final-state error after 1 s: DOP853 at matched rtol"
                 + (f" ({matched[2]} RHS calls)" if matched else ""),
         "value": matched[1] if matched else float("nan"), "unit": "-", "peer": None,
         "ratio": None, "target": "-"},
        *profile,
    ]
    notes = ("Errors are 2-norms of the full state after 1 s against DOP853 at rtol 1e-12, "
             "atol 1e-14. DOP853 rtol: the loosest of a quarter-decade sweep (atol = rtol/100) "
             "whose error does not exceed RK4's; both timings best of several runs. Profile "
             "rows: the same compiled RK4 loop over 10 s with parts of the model removed "
             "(interleaved, best of 5), the multibody free-joint RK4 alone, and the output "
             "function per logged row.")
    return {"name": "flight simulation (issue 3)", "results": results, "notes": notes}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
