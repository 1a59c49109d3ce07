"""Detect wing strokes in a flight log and ensemble-average the pitch rate over the stroke.

Run: python examples/ensemble_averaging.py [OUT_DIR]
"""

import numpy as np
from _common import out_dir, save
from matplotlib.figure import Figure

import ornithopter as orn
from ornithopter.data.ensemble import phase_average

model = orn.FlightModel()
x0 = model.initial_state(airspeed=8.0, pitch=0.1, throttle=0.8, servo_u=[-0.35, 0.0])
log = orn.simulate(model, 2.0, controls={"throttle": 0.8, "elevator": -0.35}, x0=x0, seed=1)

strokes = orn.data.detect_strokes(log)             # from the wing-angle sensor
gyro = log["gyro_y"]
ok = np.isfinite(gyro)
wf = phase_average(log.t[ok], gyro[ok], strokes, n_phase=100)
print(f"{strokes.n_strokes} strokes at {np.mean(strokes.frequency):.2f} Hz; "
      f"pitch-rate amplitude {float(np.ravel(wf.amplitude)[0]):.2f} rad/s")

fig = Figure(figsize=(6, 4), layout="constrained")
ax = fig.subplots()
m, s = np.ravel(wf.mean), np.ravel(wf.std)
ax.fill_between(wf.phase, m - s, m + s, alpha=0.3, label="±1σ")
ax.plot(wf.phase, m, label=f"mean of {wf.n_strokes} strokes")
ax.set_xlabel("stroke phase [-] (0 = top of the stroke)")
ax.set_ylabel("gyro q [rad/s]")
ax.legend()
save(fig, out_dir() / "ensemble_pitch_rate.png")
