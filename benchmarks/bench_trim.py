"""Benchmark: periodic trim of the default vehicle, and its monodromy + Floquet multipliers.

Targets (issue 6): default trim <= 5 s wall; monodromy and multipliers <= 1 s. The monodromy
by sub-interval products of the LTP model (Magnus, :func:`ornithopter.floquet`) is compared
with a naive variational integration of the same A(t) through SciPy's ``solve_ivp``
(Φ̇ = A(t) Φ, RK45, rtol 1e-8), in time and in agreement.

Run: ``python benchmarks/bench_trim.py`` (prints a JSON dict).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import best_of, result


def run() -> dict:
    from scipy.integrate import solve_ivp

    import ornithopter as orn
    from ornithopter.linear.linearization import linearize, neutral_directions
    from ornithopter.linear.periodic_trim import averaged_trim

    model = orn.FlightModel()
    orn.trim(model, n_steps=32, max_iter=2, tol=1e9)  # load the compiled kernels once
    t_trim, tr = best_of(lambda: orn.trim(model), repeat=2)
    t_ms, _ = best_of(lambda: orn.trim(model, segments=4), repeat=1)
    t_avg, _ = best_of(lambda: averaged_trim(model), repeat=2)
    t_lin, ltp = best_of(lambda: linearize(model, tr), repeat=2)
    nd = neutral_directions(model, tr, ltp)
    t_flq, fl = best_of(lambda: orn.floquet(ltp, neutral=nd, neutral_tol=1e-4, n_steps=256))
    n = ltp.n_states

    def naive():
        sol = solve_ivp(lambda t, y: (ltp.A_at(t) @ y.reshape(n, n)).ravel(),
                        (0.0, ltp.period), np.eye(n).ravel(), rtol=1e-8, atol=1e-10)
        return sol.y[:, -1].reshape(n, n)

    t_naive, M_naive = best_of(naive, repeat=1)
    diff = float(np.abs(M_naive - fl.monodromy).max() / np.abs(M_naive).max())
    res = [
        result("periodic trim, default vehicle (symmetric, single shooting)", t_trim, "s",
               target="<= 5 s"),
        result("periodic trim, 4-segment multiple shooting", t_ms, "s", target="informative"),
        result("averaged trim", t_avg, "s", target="informative"),
        result("linearize (A, B, C, D at 128 points)", t_lin, "s", target="informative"),
        result("monodromy + multipliers (Magnus-4 sub-interval products, 256 steps)", t_flq, "s",
               peer="solve_ivp variational RK45", ratio=t_naive / t_flq, target="<= 1 s"),
        result("monodromy relative difference vs solve_ivp", diff, "-",
               peer="solve_ivp variational RK45", target="< 1e-5"),
        result("trim iterations", float(tr.iterations), "-", target="informative"),
    ]
    return {"name": "trim", "results": res,
            "notes": f"default trim at {tr.airspeed} m/s, T = {tr.period:.4f} s, residual "
                     f"{tr.residual.norm:.2e}; spectral radius (non-neutral) "
                     f"{fl.spectral_radius:.4f}; timings are best of a few runs on a shared "
                     f"2-core machine, after the numba cache is loaded"}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
