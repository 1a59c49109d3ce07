"""Batch scaling on Dask: 2 workers vs 1 on the same batch, and the cost per item as it grows.

Items: coarse Monte Carlo flights (2 s of flight at dt = 1 ms with turbulence, sensors and a
dispersed vehicle, :func:`ornithopter.batch.montecarlo_item`), on loopback LocalClusters
(processes, one thread per worker, BLAS/numba limited to one thread), warmed by a first
small batch so that compilation and imports are not timed. Times are the wall time of
:func:`ornithopter.batch.run_batch` minus its connection/warm-up part (each item's Parquet
part and the consolidated table are included).
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import result


def _plan(n: int, seed: int):
    from ornithopter.batch import Dispersion, montecarlo_plan

    return montecarlo_plan(n, duration=2.0, turbulence=2.0, seed=seed,
                           dispersions=[Dispersion("bodies.fuselage.mass", "normal", 0.03,
                                                   relative=True)])


def _cluster(n_workers: int):
    import dask
    from distributed import LocalCluster

    from ornithopter.batch._core import THREAD_ENV

    with dask.config.set({"distributed.nanny.pre-spawn-environ": dict(THREAD_ENV)}):
        return LocalCluster(processes=True, n_workers=n_workers, threads_per_worker=1,
                            host="127.0.0.1", dashboard_address=None, silence_logs=40)


def _timed(plan, address: str, tmp: Path, conc: list | None = None) -> float:
    from ornithopter.batch import run_batch

    out = tmp / f"run{time.perf_counter_ns()}"
    res = run_batch(plan, out=out, scheduler=address, resume=False)
    if res.n_failed:
        raise RuntimeError(f"{res.n_failed} items failed: {res.failed['error_message'][0]}")
    elapsed = res.wall_time - res.warm_time
    if conc is not None:
        conc.append(float(res.table["wall_time"].sum()) / elapsed)
    return elapsed


def run() -> dict:
    n_cmp = 12
    sizes = (4, 8, 16)
    times: dict[int, float] = {}
    per_item: dict[int, float] = {}
    conc: dict[int, list] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for workers in (1, 2):
            cluster = _cluster(workers)
            try:
                _timed(_plan(2, 99), cluster.scheduler_address, tmp)  # warm every worker
                times[workers] = min(_timed(_plan(n_cmp, 1), cluster.scheduler_address, tmp,
                                            conc[workers]) for _ in range(2))
                if workers == 2:
                    for n in sizes:
                        per_item[n] = _timed(_plan(n, 2), cluster.scheduler_address, tmp) / n
            finally:
                cluster.close()
    load = os.getloadavg()[0]
    speedup = times[1] / times[2]
    results = [
        result(f"{n_cmp} flights, 1 worker", times[1], "s", target="reference"),
        result(f"{n_cmp} flights, 2 workers", times[2], "s", peer="1 worker",
               ratio=times[2] / times[1], target="ratio <= 0.67"),
        result("speed-up 2 workers vs 1", speedup, "x", target=">= 1.5"),
        result("concurrency (sum of item times / elapsed), 1 worker", max(conc[1]), "x",
               target="~ 1"),
        result("concurrency (sum of item times / elapsed), 2 workers", max(conc[2]), "x",
               target="~ 2 (items really run side by side)"),
    ]
    base = per_item[sizes[0]]
    for n in sizes:
        results.append(result(f"cost per item, {n} items, 2 workers", per_item[n], "s",
                              peer=f"{sizes[0]} items", ratio=per_item[n] / base,
                              target="flat (ratio ~ 1)"))
    results.append(result("load average (1 min) after the runs", load, "processes",
                          target=f"<= {os.cpu_count()} (cores) for a meaningful speed-up"))
    return {"name": "batch", "results": results,
            "notes": "Monte Carlo items of 2 s of flight (RK4, dt 1 ms, Dryden turbulence, "
                     "sensors); loopback LocalCluster, 1 thread per worker; warm-up excluded; "
                     "best of 2 for the 1-vs-2 comparison. The concurrency shows whether the "
                     "items run side by side; the speed-up reaches it only when the cores are "
                     "otherwise idle (compare the load average with the core count)."}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
