"""Benchmark: monodromy and Floquet multipliers of a 12-state LTP model.

A random but flight-like 12-state LTP model (stroke period 0.25 s, i.e. 4 Hz flapping;
averaged eigenvalues from about -25 to +2 1/s; three harmonics of A(t) and B(t) with
amplitudes comparable to the mean), sampled at n_t = 200 points per period and
Fourier-interpolated. Ours: ``orn.floquet`` (product of 200 Magnus-4 sub-interval
exponentials). Peer: the naive variational integration of Phi' = A(t) Phi (144 ODEs)
through ``scipy.integrate.solve_ivp`` (DOP853), its tolerance tightened until its error
is no worse than ours (matched accuracy). Error = max |M - M_ref| / max |M_ref| against
a Magnus-6 product with 4000 steps. Ratio = ours / peer time (lower is better). Also the
periodic LQR on the ZOH-lifted model (50 samples per period), both solvers.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import best_of, result

N, M_IN, N_T, T = 12, 4, 200, 0.25



def make_ltp():
    from ornithopter.linear import LTPModel

    rng = np.random.default_rng(2024)
    lam = np.concatenate([-rng.uniform(0.5, 25.0, N - 2), [1.5, 0.05]])  # a few unstable
    V = rng.normal(size=(N, N))
    A0 = V @ np.diag(lam) @ np.linalg.inv(V)
    scale = np.abs(A0).mean()
    w = 2 * np.pi / T
    t = np.arange(N_T) * (T / N_T)
    A = np.repeat(A0[None], N_T, axis=0)
    B = np.repeat(rng.normal(size=(N, M_IN))[None], N_T, axis=0)
    for k in range(1, 4):
        Ak = rng.normal(size=(N, N)) * scale / k
        Sk = rng.normal(size=(N, N)) * scale / k
        A += np.cos(k * w * t)[:, None, None] * Ak + np.sin(k * w * t)[:, None, None] * Sk
        B += np.cos(k * w * t)[:, None, None] * rng.normal(size=(N, M_IN)) / k
    return LTPModel(A, B, T)


def run() -> dict:
    from scipy.integrate import solve_ivp

    import ornithopter as orn
    from ornithopter.control import periodic_lqr
    from ornithopter.linear import discretize, monodromy

    ltp = make_ltp()
    ref = monodromy(ltp, T, 4000, method="magnus6")
    nref = np.max(np.abs(ref))
    orn.floquet(ltp)  # warm caches
    t_ours, res = best_of(lambda: orn.floquet(ltp), repeat=5)
    err_ours = float(np.max(np.abs(res.monodromy - ref)) / nref)
    t_m6, res6 = best_of(lambda: orn.floquet(ltp, method="magnus6"), repeat=5)
    err_m6 = float(np.max(np.abs(res6.monodromy - ref)) / nref)

    def naive(rtol):
        sol = solve_ivp(lambda t, y: (ltp.A_at(t) @ y.reshape(N, N)).ravel(), (0.0, T),
                        np.eye(N).ravel(), method="DOP853", rtol=rtol, atol=rtol * 1e-3)
        Mv = sol.y[:, -1].reshape(N, N)
        return Mv, np.linalg.eigvals(Mv), sol.nfev

    def matched(target):
        """Loosest rtol (decades from 1e-3) whose error is no worse than ``target``."""
        rtol = 1e-3
        while True:
            Mv, _, nfev = naive(rtol)
            err = float(np.max(np.abs(Mv - ref)) / nref)
            if err <= target or rtol < 1e-13:
                break
            rtol /= 10.0
        t, _ = best_of(lambda: naive(rtol), repeat=3)
        return rtol, t, err, nfev

    rtol, t_naive, err_naive, nfev = matched(err_ours)
    rtol6, t_naive6, err_naive6, nfev6 = matched(err_m6)
    mu_err = float(np.max(np.abs(np.sort_complex(res.multipliers)
                                 - np.sort_complex(np.linalg.eigvals(ref)))))

    plant = discretize(ltp, n_samples=50)
    Q, R = np.eye(N), 0.1 * np.eye(M_IN)
    t_ric, pr = best_of(lambda: periodic_lqr(plant, Q, R, method="riccati"), repeat=3)
    t_lift, pl = best_of(lambda: periodic_lqr(plant, Q, R, method="lifted"), repeat=2)
    agree = float(np.max(np.abs(pr.P - pl.P)) / np.max(np.abs(pr.P)))
    t_disc, _ = best_of(lambda: discretize(ltp, n_samples=50), repeat=3)

    results = [
        result("monodromy+multipliers, 12 states, n_t=200 (Magnus-4 product)", t_ours, "s",
               peer=f"solve_ivp DOP853 variational, rtol={rtol:g}", ratio=t_ours / t_naive,
               target="<= 1 s"),
        result("naive variational solve_ivp (144 ODEs) at matched accuracy", t_naive, "s",
               target="reference"),
        result("naive solve_ivp matched to the Magnus-6 accuracy", t_naive6, "s",
               target="reference"),
        result("relative monodromy error, ours", err_ours, "-", peer="solve_ivp",
               ratio=err_ours / max(err_naive, 1e-300), target="<= peer"),
        result("monodromy+multipliers, Magnus-6 product (same 200 steps)", t_m6, "s",
               peer=f"solve_ivp DOP853, rtol={rtol6:g}", ratio=t_m6 / t_naive6, target="<= 1 s"),
        result("relative monodromy error, Magnus-6", err_m6, "-", target="-"),
        result("max multiplier error, ours", mu_err, "-", target="< 1e-6"),
        result("ZOH discretisation, 50 samples per period", t_disc, "s", target="< 1 s"),
        result("periodic LQR, backward Riccati iteration (K=50)", t_ric, "s", peer="lifted DARE",
               ratio=t_ric / t_lift, target="< 1 s"),
        result("periodic LQR, lifted DARE (200 stacked inputs) + one sweep", t_lift, "s",
               target="< 5 s"),
        result("lifted vs iterated Riccati: max rel. difference of P", agree, "-", target="< 1e-8"),
    ]
    return {
        "name": "floquet",
        "results": results,
        "notes": (f"naive solve_ivp used {nfev} RHS evaluations at rtol {rtol:g} (error "
                  f"{err_naive:.2e} vs ours {err_ours:.2e}; DOP853 is far more accurate than "
                  f"its tolerance on this smooth problem) and {nfev6} at rtol {rtol6:g} (error "
                  f"{err_naive6:.2e} vs Magnus-6 {err_m6:.2e}); periodic LQR iterations "
                  f"{pr.iterations} periods; "
                  f"closed-loop spectral radius {pr.spectral_radius:.3f}"),
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
