"""Benchmark: feedback design about the periodic trim and closed-loop nonlinear flight.

Cases: the four designs of :mod:`ornithopter.control.design` (wall time each); one second
of closed-loop flight (20 samples per stroke, ZOH, delay) against the open-loop
``orn.simulate`` of the same second on the same RK4 grid (peer: the overhead of the
sampled loop — one compiled controller step and one compiled RK4 call per constant-input
interval), for state feedback (periodic LQR) and for output feedback (periodic LQG: avionics
measurement, one RHS evaluation for the specific force, filter update).

Run: ``python benchmarks/bench_control.py`` (prints a JSON dict).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import best_of


def run() -> dict:
    import ornithopter as orn
    from ornithopter.control.design import design
    from ornithopter.linear.linearization import linearize
    from ornithopter.sim.closed_loop import simulate_closed_loop

    model = orn.FlightModel()
    tr = orn.trim(model, n_steps=100)
    ltp = linearize(model, tr)
    results = []
    designs = {}
    for kind in ("lqr", "periodic", "filtered", "periodic_lqg"):
        t, designs[kind] = best_of(lambda k=kind: design(model, tr, ltp, k), repeat=2)
        results.append({"case": f"design {kind}", "value": t, "unit": "s", "peer": None,
                        "ratio": None, "target": "< 5 s"})
    T = tr.period
    duration = round(1.0 / T) * T
    def open_loop():
        return orn.simulate(model, duration, controls=tr.controls, x0=tr.state0, dt=T / 100,
                            sensors=False)

    open_loop()
    for kind, target in (("periodic", "ratio <= 1.5"), ("periodic_lqg", "report")):
        fb = designs[kind].feedback
        simulate_closed_loop(model, fb, T, trim=tr)  # warm
        # interleaved (closed, open) pairs, best of 15 each and the median of the pair
        # ratios, on the same grid (shared machine: ratios only)
        t_cls, t_ols = [], []
        for _ in range(15):
            t_cls.append(best_of(lambda fb=fb: simulate_closed_loop(model, fb, duration + 1e-9,
                                                                  trim=tr), repeat=1)[0])
            t_ols.append(best_of(open_loop, repeat=1)[0])
        t_cl, t_ol = min(t_cls), min(t_ols)
        median_ratio = float(np.median(np.array(t_cls) / np.array(t_ols)))
        what = "state feedback" if kind == "periodic" else "output feedback, avionics + filter"
        results.append({"case": f"closed loop {duration:.3f} s flight ({kind}, {what}, "
                                f"{20 / T:.0f} Hz)", "value": t_cl, "unit": "s",
                        "peer": "orn.simulate open loop, same grid", "ratio": t_cl / t_ol,
                        "median_pair_ratio": median_ratio, "target": target})
    return {"name": "control", "results": results,
            "notes": "default vehicle, level trim, 100 RK4 steps per stroke; closed and open "
                     "loop in 15 interleaved pairs, ratio of the bests and median of the "
                     "pair ratios (designs: best of 2) on a shared 2-core machine"}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
