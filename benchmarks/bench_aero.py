"""Benchmark: aerodynamic loads, actuators, turbulence and sensors of the default vehicle.

Cases (the flight-model budget is 10 s at 1 kHz RK4 = 40 000 right-hand-side calls in
<= 100 ms, i.e. 2.5 us per call for everything):

* ``aero_wrenches_k`` (2 x 8 strips + tail plate) called from compiled code [us/call];
  peer: the same strip + plate model written as vectorised numpy (in this file), which
  also cross-checks the kernel (max relative difference in the notes). Ratio = ours / peer
  time (lower is better).
* ``actuator_rhs_k`` (drive + 2 servos) from compiled code [us/call].
* Dryden turbulence, 10 s on a 1 kHz grid [ms].
* ``sensors.measure`` for the default suite over 10 s of 1 kHz trajectory [ms].
"""

from __future__ import annotations

import json
import time

import numpy as np
from numba import njit

from ornithopter.actuators import actuator_rhs_k
from ornithopter.aero.model import aero_wrenches_k

N_CALLS = 200_000


def _best(fn, repeat=5):
    """Best CPU time of this process [s] (process_time: the machine is shared)."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        best = min(best, time.process_time() - t0)
    return best


@njit(cache=True)
def _loop_aero(tab, bv, wb, n):
    acc = 0.0
    for i in range(n):
        out = aero_wrenches_k(tab, bv, wb, 1.225, (i % 100) / 100.0, 0.2, 1.0)
        acc += out[1, 2]
    return acc


def _numpy_strips(tab, bv, wb, rho, phase):
    """Vectorised numpy version of the strip + plate model (peer and cross-check)."""
    s = tab.s_tab
    b = tab.s_body
    r = s[:, 0:3]
    v = bv[b, :3] + np.cross(bv[b, 3:], r) - wb[b]
    es, ec, en, ep = s[:, 9:12], s[:, 3:6], s[:, 6:9], s[:, 12:15]
    u = -(v - np.sum(v * es, 1)[:, None] * es)
    v2 = np.sum(u * u, 1)
    speed = np.sqrt(v2)
    ag = np.arctan2(np.sum(u * en, 1), np.sum(u * ec, 1))
    alpha = ag + s[:, 20] * (s[:, 21] + s[:, 22] * np.cos(2 * np.pi * phase - s[:, 23]))
    a, a0, cd0, cd90, a_s, da, cm0, k = s[:, 25:33].T
    sa = np.abs(np.sin(alpha))
    x = np.clip((sa - np.sin(a_s - da)) / (np.sin(a_s + da) - np.sin(a_s - da)), 0, 1)
    sig = x * x * (3 - 2 * x)
    cla = 0.5 * a * np.sin(2 * (alpha - a0))
    cl = (1 - sig) * cla + sig * 0.5 * cd90 * np.sin(2 * alpha)
    cd = (1 - sig) * (cd0 + k * cla**2) + sig * (cd0 + cd90 * np.sin(alpha) ** 2)
    cn = cl * np.cos(alpha) + cd * np.sin(alpha)
    cm = (1 - sig) * cm0 - cn * 0.25 * (1 - np.cos(alpha))
    qa = 0.5 * rho * v2 * s[:, 18] * s[:, 19]
    el = -np.sin(ag)[:, None] * ec + np.cos(ag)[:, None] * en
    f = qa[:, None] * (cl[:, None] * el + cd[:, None] * u / speed[:, None])
    m = (qa * s[:, 18] * cm)[:, None] * ep + np.cross(r, f)
    out = np.zeros((bv.shape[0], 6))
    np.add.at(out, b, np.concatenate([f, m], 1))
    # flat plate
    p = tab.p_tab
    pb = tab.p_body
    rc = p[:, 9:12]
    u = -(bv[pb, :3] + np.cross(bv[pb, 3:], rc) - wb[pb])
    V = np.linalg.norm(u, axis=1)
    sn = np.sum(u * p[:, 6:9], 1) / V
    cnp = p[:, 14] * sn * np.sqrt(1 - sn**2) + p[:, 15] * sn * np.abs(sn)
    q = 0.5 * rho * V**2 * p[:, 13]
    fn = (q * cnp)[:, None] * p[:, 6:9]
    fd = (q * p[:, 16] / V)[:, None] * u
    xcp = 0.5 - 0.25 * np.sum(u * p[:, 3:6], 1) / V
    pc = p[:, 0:3] + (xcp * p[:, 12])[:, None] * p[:, 3:6]
    np.add.at(out, pb, np.concatenate([fn + fd, np.cross(pc, fn) + np.cross(rc, fd)], 1))
    return out


@njit(cache=True)
def _loop_act(dp, mean, a, b, sp, x, n):
    acc = 0.0
    u = np.array([0.1, -0.2])
    for i in range(n):
        xd, wing, _ = actuator_rhs_k(dp, mean, a, b, sp, x, 0.6 + 1e-9 * i, u)
        acc += xd[0] + wing[2]
    return acc


def run() -> dict:
    import ornithopter as orn
    from ornithopter.actuators import validate_actuators
    from ornithopter.aero import build_aero, dryden_turbulence
    from ornithopter.sensors import measure, validate_sensors

    veh = orn.load_vehicle()
    model = build_aero(veh)
    n_b = len(veh.bodies)
    rng = np.random.default_rng(0)
    bv = rng.normal(0, 3, (n_b, 6))
    wb = rng.normal(0, 1, (n_b, 3))
    results = []

    _loop_aero(model.tables, bv, wb, 10)
    t = _best(lambda: _loop_aero(model.tables, bv, wb, N_CALLS), repeat=3) / N_CALLS
    ref = _numpy_strips(model.tables, bv, wb, 1.225, 0.3)
    ours = aero_wrenches_k(model.tables, bv, wb, 1.225, 0.3, 0.0, 0.0)
    diff = float(np.max(np.abs(ours - ref)) / np.max(np.abs(ref)))
    t_np = _best(lambda: _numpy_strips(model.tables, bv, wb, 1.225, 0.3), repeat=200)
    results.append({"case": "aero_wrenches_k, 16 strips + tail, per call", "value": t * 1e6,
                    "unit": "us", "peer": "vectorised numpy strip model (this file)",
                    "ratio": t / t_np, "target": "<= 1 us (RHS budget 2.5 us per call)"})

    act = validate_actuators(veh)
    x = act.steady_state(throttle=0.6)
    args = (act.drive_params, act.mean, act.wave_a, act.wave_b, act.servo_params, x)
    _loop_act(*args, 10)
    ta = _best(lambda: _loop_act(*args, N_CALLS), repeat=3) / N_CALLS
    results.append({"case": "actuator_rhs_k, drive + 2 servos, per call", "value": ta * 1e6,
                    "unit": "us", "peer": None, "ratio": None, "target": "<= 0.2 us"})

    td = _best(lambda: dryden_turbulence(airspeed=4.0, duration=10.0, dt=1e-3, seed=1,
                                         altitude=10.0, wind_20ft=5.0), repeat=3)
    results.append({"case": "Dryden turbulence, 10 s at 1 kHz", "value": td * 1e3,
                    "unit": "ms", "peer": None, "ratio": None, "target": "<= 20 ms"})

    suite = validate_sensors(veh)
    n = 10001
    tt = np.arange(n) * 1e-3
    q = np.tile([1.0, 0, 0, 0], (n, 1))
    w = np.stack([np.zeros(n), 5 * np.sin(8 * np.pi * tt), np.zeros(n)], 1)
    wa = 0.5 * np.cos(8 * np.pi * tt)
    ts = _best(lambda: measure(suite, t=tt, quat=q, omega=w, accel=np.zeros((n, 3)),
                               wing_angle_right=wa, wing_angle_left=wa, seed=0), repeat=3)
    results.append({"case": "sensors.measure default suite, 10 s at 1 kHz", "value": ts * 1e3,
                    "unit": "ms", "peer": None, "ratio": None, "target": "<= 50 ms"})
    return {"name": "aero", "results": results,
            "notes": f"kernel vs numpy reference max relative difference {diff:.1e}; "
                     "compiled-loop timings exclude Python dispatch; CPU (process) time, "
                     "best of repeats, on a shared 2-core machine"}


if __name__ == "__main__":
    print(json.dumps(run(), indent=2))
