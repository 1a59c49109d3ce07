"""Attitude from gyro, accelerometer and magnetometer under flapping: the multiplicative EKF
with the stroke-mean gravity reference, compared with the true attitude.

Run: python examples/attitude_estimation.py [OUT_DIR]
"""

import numpy as np
from _common import out_dir, save
from matplotlib.figure import Figure

import ornithopter as orn
from ornithopter.rotations import quat_conjugate, quat_multiply

model = orn.FlightModel()
trim = orn.trim(model)  # trimmed level flight: the orbit's large pitch and heave oscillations
log = orn.simulate(model, 3.0, controls=dict(trim.controls), x0=trim.state0, seed=2)

imu = np.column_stack([log[k] for k in ("gyro_x", "gyro_y", "gyro_z",
                                        "acc_x", "acc_y", "acc_z")])
ok = np.all(np.isfinite(imu), axis=1)
t = log.t[ok]
field = next(s.field_ned for s in model.sensors if hasattr(s, "field_ned"))
mag = np.column_stack([np.interp(t, log.t[np.isfinite(log[k])], log[k][np.isfinite(log[k])])
                       for k in ("mag_x", "mag_y", "mag_z")])
strokes = orn.data.detect_strokes(log)
est = orn.estimation.mekf(t, imu[ok, :3], imu[ok, 3:], mag, mag_ref=field, strokes=strokes)

q_true = np.column_stack([log[k][ok] for k in ("q0", "q1", "q2", "q3")])
dq = quat_multiply(quat_conjugate(q_true), est.q)
err = np.degrees(2 * np.arctan2(np.linalg.norm(dq[:, 1:], axis=1), np.abs(dq[:, 0])))
print(f"attitude error: RMS {np.sqrt(np.mean(err**2)):.2f} deg, last second "
      f"{np.sqrt(np.mean(err[t > t[-1] - 1] ** 2)):.2f} deg")

fig = Figure(figsize=(6, 3), layout="constrained")
ax = fig.subplots()
ax.plot(t, err)
ax.set_xlabel("time [s]")
ax.set_ylabel("attitude error [deg]")
save(fig, out_dir() / "attitude_error.png")
