"""Benchmark: batched rotations against scipy.spatial.transform, and vehicle loading.

100 000 random attitudes: quaternion -> DCM, DCM -> quaternion, quaternion -> 3-2-1 Euler,
Euler -> quaternion, quaternion products and vector rotation, each through
``ornithopter.rotations`` (input validation included) against the equivalent scipy
``Rotation`` call on the same data (scalar-last, so the conversion is counted for scipy
only where it must be). Ratio = ours / peer (lower is better). Also the time to load and
validate the embedded default vehicle and to compute its stroke mass-property variation.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import best_time, result

N = 100_000



def run() -> dict:
    from scipy.spatial.transform import Rotation

    import ornithopter as orn
    from ornithopter import rotations as R
    from ornithopter.vehicle.analysis import stroke_mass_variation

    rng = np.random.default_rng(0)
    q = R.quat_normalize(rng.normal(size=(N, 4)))
    q2 = R.quat_normalize(rng.normal(size=(N, 4)))
    v = rng.normal(size=(N, 3))
    xyzw = np.roll(q, -1, axis=1)
    xyzw2 = np.roll(q2, -1, axis=1)
    C = R.quat_to_dcm(q)
    e = R.quat_to_euler(q)
    zyx = e[:, ::-1].copy()
    rot, rot2 = Rotation.from_quat(xyzw), Rotation.from_quat(xyzw2)

    cases = [
        ("quat_to_dcm", lambda: R.quat_to_dcm(q), lambda: Rotation.from_quat(xyzw).as_matrix()),
        ("dcm_to_quat", lambda: R.dcm_to_quat(C), lambda: Rotation.from_matrix(C).as_quat()),
        ("quat_to_euler", lambda: R.quat_to_euler(q),
         lambda: Rotation.from_quat(xyzw).as_euler("ZYX")),
        ("euler_to_quat", lambda: R.euler_to_quat(e),
         lambda: Rotation.from_euler("ZYX", zyx).as_quat()),
        ("quat_multiply", lambda: R.quat_multiply(q, q2), lambda: (rot * rot2).as_quat()),
        ("quat_rotate", lambda: R.quat_rotate(q, v), lambda: rot.apply(v)),
    ]
    results = []
    for name, ours, peer in cases:
        t_ours, t_peer = best_time(ours), best_time(peer)
        results.append(result(f"{name} x{N}", t_ours * 1e3, "ms",
                              peer="scipy.spatial.transform.Rotation", ratio=t_ours / t_peer,
                              target="ratio <= 2 (numpy, validated)"))
    t_load = best_time(orn.load_vehicle, repeat=20)
    results.append(result("load_vehicle() embedded default", t_load * 1e3, "ms", target="< 50 ms"))
    veh = orn.load_vehicle()
    mp = orn.MultibodySystem(veh).mass_properties
    t_var = best_time(lambda: stroke_mass_variation(veh, mp, n_phase=240), repeat=3)
    results.append(result("stroke_mass_variation, 240 phases", t_var * 1e3, "ms",
                          target="< 200 ms"))
    return {"name": "vehicle", "results": results,
            "notes": "best of 5 (20 / 3 for the vehicle cases); single thread on a shared "
                     "2-core machine"}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
