"""Simulate a few flapping cycles of the default vehicle and plot the periodic motion.

Run: python examples/flap_cycle_simulation.py [OUT_DIR]
"""

import numpy as np
from _common import out_dir, save
from matplotlib.figure import Figure

import ornithopter as orn

model = orn.FlightModel()
x0 = model.initial_state(airspeed=8.0, pitch=0.1, throttle=0.8, servo_u=[-0.35, 0.0])
log = orn.simulate(model, 1.0, controls={"throttle": 0.8, "elevator": -0.35}, x0=x0, seed=0)
print(f"{len(log)} samples; flapping at {np.mean(log['flap_freq']):.2f} Hz; "
      f"pitch rate between {log['q'].min():.2f} and {log['q'].max():.2f} rad/s")

fig = Figure(figsize=(8, 5), layout="constrained")
axs = fig.subplots(3, 1, sharex=True)
for ax, ch in zip(axs, ("wing_angle", "q", "acc_z")):
    y = log[ch]
    ok = np.isfinite(y)
    ax.plot(log.t[ok], y[ok])
    ax.set_ylabel(f"{ch} [{log.units[ch]}]")
axs[-1].set_xlabel("time [s]")
save(fig, out_dir() / "flap_cycle.png")
