"""Attitude benchmark: TRIAD and QUEST on 10^6 vector pairs vs the ahrs package, and the
multiplicative EKF's throughput.

The peer (ahrs.filters.TRIAD / QUEST, one Python call per sample) is timed on a subsample
and scaled to 10^6; accuracy is the largest rotation angle between our attitude and the
peer's on that subsample (target 1e-9 rad) and against the known truth.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import best_time, result

N = 1_000_000
N_PEER = 20_000


def _angle(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    s = np.sum(q1 * q2, axis=-1)
    v = q1[:, :1] * q2[:, 1:] - q2[:, :1] * q1[:, 1:] - np.cross(q1[:, 1:], q2[:, 1:])
    return 2 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(s))



def run() -> dict:
    import ahrs

    from ornithopter.estimation import mekf, quest, triad

    rng = np.random.default_rng(0)
    rot = Rotation.random(N, random_state=1)
    q_true = rot.as_quat()[:, [3, 0, 1, 2]]
    g_ref = np.array([0.0, 0.0, 1.0])
    m_ref = np.array([0.43, 0.03, 0.90])
    m_ref /= np.linalg.norm(m_ref)
    acc = rot.inv().apply(g_ref) + 0.01 * rng.standard_normal((N, 3))
    mag = rot.inv().apply(m_ref) + 0.01 * rng.standard_normal((N, 3))
    results = []

    # --- TRIAD ---------------------------------------------------------------------------
    triad(acc[:10], mag[:10], g_ref, m_ref)  # compile
    t_ours = best_time(lambda: triad(acc, mag, g_ref, m_ref), repeat=3)
    q_ours = triad(acc, mag, g_ref, m_ref)
    peer = ahrs.filters.TRIAD(v1=g_ref, v2=m_ref)
    t0 = time.perf_counter()
    A = np.array([peer.estimate(acc[k], mag[k]) for k in range(N_PEER)])  # C_bn
    t_peer = (time.perf_counter() - t0) * N / N_PEER
    q_peer = Rotation.from_matrix(np.transpose(A, (0, 2, 1))).as_quat()[:, [3, 0, 1, 2]]
    d_peer = float(np.max(_angle(q_ours[:N_PEER], q_peer)))
    results += [
        result("triad 1e6 pairs", t_ours, "s", peer="ahrs.filters.TRIAD", ratio=t_peer / t_ours,
               target=">= 20x throughput"),
        result("triad max angle vs ahrs", d_peer, "rad", peer="ahrs", target="<= 1e-9 rad"),
        result("triad rms error vs truth", float(np.sqrt(np.mean(_angle(q_ours, q_true) ** 2))),
               "rad", target="noise-limited (0.01 noise)"),
    ]

    # --- QUEST ---------------------------------------------------------------------------
    b = np.stack([acc, mag], axis=1)
    r = np.stack([g_ref, m_ref])
    w = np.array([0.5, 0.5])
    quest(b[:10], r, w)
    t_ours = best_time(lambda: quest(b, r, w), repeat=3)
    q_ours = quest(b, r, w)
    peer = ahrs.filters.QUEST(weights=w, magnetic_dip=m_ref)
    t0 = time.perf_counter()
    q_peer = np.array([peer.estimate(acc[k], mag[k]) for k in range(N_PEER)])
    t_peer = (time.perf_counter() - t0) * N / N_PEER
    d_peer = float(np.max(_angle(q_ours[:N_PEER], q_peer)))
    results += [
        result("quest 1e6 pairs", t_ours, "s", peer="ahrs.filters.QUEST", ratio=t_peer / t_ours,
               target=">= 20x throughput"),
        result("quest max angle vs ahrs", d_peer, "rad", peer="ahrs", target="<= 1e-9 rad"),
        result("quest rms error vs truth", float(np.sqrt(np.mean(_angle(q_ours, q_true) ** 2))),
               "rad", target="noise-limited"),
    ]

    # --- MEKF throughput -----------------------------------------------------------------
    n = 400_000
    t = np.arange(n) * 0.002
    gyro = 0.01 * rng.standard_normal((n, 3))
    accs = np.array([0.0, 0.0, -9.80665]) + 0.05 * rng.standard_normal((n, 3))
    mags = m_ref + 0.01 * rng.standard_normal((n, 3))
    kw = dict(mag_ref=m_ref, mag_noise=0.01, flap_frequency=4.0)
    mekf(t[:500], gyro[:500], accs[:500], mags[:500], **kw)
    t_m = best_time(lambda: mekf(t, gyro, accs, mags, **kw), repeat=2)
    mekf(t[:500], gyro[:500], accs[:500], mags[:500], smooth=True, **kw)
    t_s = best_time(lambda: mekf(t, gyro, accs, mags, smooth=True, **kw), repeat=1)
    results += [
        result("mekf filter (gyro + cycle-mean acc + mag every sample)", n / t_m, "samples/s",
               target=">= 200k samples/s"),
        result("mekf filter + RTS smoother", n / t_s, "samples/s", target="report"),
    ]
    return {
        "name": "attitude",
        "results": results,
        "notes": (f"ahrs {ahrs.__version__} timed on {N_PEER} samples and scaled to {N}; "
                  "ours single-threaded numba kernels; QUEST with ahrs's own gravity (0,0,1) "
                  "and the given magnetic reference vector"),
    }


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
