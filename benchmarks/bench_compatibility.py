"""Data-compatibility benchmark: strapdown throughput, flight-path reconstruction and
time-skew wall times on a synthetic flapping flight (closed-form truth).

Peer for the strapdown: SciPy's ``Rotation`` composing the same per-sample rotation
increments in a Python loop (timed on a subsample, scaled).
"""

from __future__ import annotations

import json
import time

import numpy as np
from scipy.spatial.transform import Rotation

G = 9.80665


def _flight(n: int, fs: float = 200.0, f: float = 4.0):
    t = np.arange(n) / fs
    w = 2 * np.pi * f
    om = np.column_stack([0.05 * np.sin(0.3 * t), 5.6 * np.cos(w * t), 0.02 * np.cos(0.2 * t)])
    acc = np.column_stack([3.0 * np.sin(2 * w * t), 0 * t, -G + 46.0 * np.sin(w * t)])
    return t, om, acc


def run() -> dict:
    from ornithopter.estimation.compatibility import (
        reconstruct_flight_path,
        strapdown,
        time_skew,
    )

    results = []
    n = 1_000_000
    t, om, f = _flight(n)
    strapdown(t[:10], om[:10], f[:10], q0=[1, 0, 0, 0])  # compile
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        path = strapdown(t, om, f, q0=[1, 0, 0, 0])
        best = min(best, time.perf_counter() - t0)
    ours = n / best
    m = 20_000
    h = t[1] - t[0]
    t0 = time.perf_counter()
    r = Rotation.identity()
    for k in range(1, m):
        r = r * Rotation.from_rotvec(0.5 * h * (om[k - 1] + om[k]))
    peer = m / (time.perf_counter() - t0)
    q_peer = r.as_quat()[[3, 0, 1, 2]]
    d = float(2 * np.arccos(min(1.0, abs(float(np.dot(q_peer, path.q[m - 1]))))))
    results.append({"case": "strapdown throughput (attitude, velocity, position)",
                    "value": ours, "unit": "samples/s", "peer": "scipy Rotation loop",
                    "ratio": ours / peer, "target": ">= 1e6 samples/s"})
    results.append({"case": "strapdown attitude vs peer after 2e4 samples", "value": d,
                    "unit": "rad", "peer": "scipy Rotation loop", "ratio": None,
                    "target": "< 1e-3 rad (coning term differs)"})
    # reconstruction: 10 s at 200 Hz, position and attitude references at 100 Hz
    rng = np.random.default_rng(0)
    t, om, f = _flight(2000)
    path = strapdown(t, om, f, q0=[1, 0, 0, 0], v0=[6.0, 0, 0])
    bg, ba = np.array([0.004, -0.003, 0.002]), np.array([0.05, -0.04, 0.03])
    gyro = om + bg + 0.005 * rng.standard_normal(om.shape)
    acc = f + ba + 0.05 * rng.standard_normal(f.shape)
    s = slice(None, None, 2)
    pos = (t[s], path.position[s] + 0.003 * rng.standard_normal((t[s].size, 3)))
    att = (t[s], path.q[s])
    t0 = time.perf_counter()
    res = reconstruct_flight_path(t, gyro, acc, position=pos, attitude=att,
                                  gyro_noise=0.005, acc_noise=0.05)
    wall = time.perf_counter() - t0
    results.append({"case": "reconstruct_flight_path, 10 s at 200 Hz, 15 parameters",
                    "value": wall, "unit": "s", "peer": None, "ratio": None,
                    "target": "< 10 s"})
    z = np.concatenate([(res.gyro_bias - bg) / res.gyro_bias_std,
                        (res.acc_bias - ba) / res.acc_bias_std])
    results.append({"case": "largest |bias error| / reported sigma", "value": float(
        np.max(np.abs(z))), "unit": "-", "peer": None, "ratio": None, "target": "< 3"})
    x = np.sin(2 * np.pi * 4.0 * t) + 0.3 * np.sin(2 * np.pi * 8.0 * t + 0.4)
    y = np.interp(t - 0.0123, t, x)
    time_skew(t, x, y, max_delay=0.05)  # first call imports SciPy's spline and optimiser
    t0 = time.perf_counter()
    sk = time_skew(t, x, y, max_delay=0.05)
    results.append({"case": "time_skew on 2000 samples", "value": time.perf_counter() - t0,
                    "unit": "s", "peer": None, "ratio": None, "target": "< 0.1 s"})
    results.append({"case": "time_skew error (12.3 ms delay)", "value": abs(sk.delay - 0.0123),
                    "unit": "s", "peer": None, "ratio": None, "target": "< 2e-4 s"})
    return {"name": "compatibility", "results": results,
            "notes": "synthetic flapping flight (4 Hz, 5.6 rad/s pitch rate, 46 m/s^2 heave)"}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
