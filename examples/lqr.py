"""LQR on the averaged model and stroke-synchronous periodic LQR on the lifted LTP model of
the longitudinal dynamics; closed-loop Floquet multipliers of both.

Run: python examples/lqr.py [OUT_DIR]
"""

import numpy as np
from _common import out_dir, save
from matplotlib.figure import Figure

import ornithopter as orn
from ornithopter.linear import LTPModel, discretize

model = orn.FlightModel()
trim = orn.trim(model, n_steps=100)
ltp = orn.linearize(model, trim)
states = ("att_y", "u", "w", "q", "flap_freq", "tail_pitch_servo_pos", "tail_pitch_servo_rate")
keep = [ltp.state_names.index(s) for s in states]
ukeep = [ltp.input_names.index(u) for u in ("throttle", "elevator")]
lon = LTPModel(ltp.A[:, keep][:, :, keep], ltp.B[:, keep][:, :, ukeep], ltp.period,
               state_names=states, input_names=("throttle", "elevator"))

Q = np.array([100.0, 1, 1, 1, 1, 25, 0.04])      # Bryson: 1 / (largest deviation)^2
R = np.array([25.0, 25.0])
avg = orn.control.lqr(lon.averaged(), Q, R)
plant = discretize(lon, n_samples=20)
h = lon.period / 20
per = orn.control.periodic_lqr(plant, Q * h, R * h, method="lifted")
mu_avg = orn.control.closed_loop_multipliers(plant, np.broadcast_to(avg.K, (20, 2, 7)))
mu_open = orn.linear.floquet_multipliers(lon.A_at, lon.period, 400)
print(f"open-loop spectral radius        {np.abs(mu_open).max():.4f}")
print(f"averaged LQR on the LTP plant    {np.abs(mu_avg).max():.4f}")
print(f"periodic LQR                     {per.spectral_radius:.4f}")

fig = Figure(figsize=(5, 5), layout="constrained")
ax = fig.subplots()
th = np.linspace(0, 2 * np.pi, 200)
ax.plot(np.cos(th), np.sin(th), color="0.6")
for mu, lab in ((mu_open, "open loop"), (mu_avg, "averaged LQR"),
                (per.closed_loop_multipliers, "periodic LQR")):
    ax.plot(np.real(mu), np.imag(mu), "x" if lab != "open loop" else "o", label=lab)
ax.set_aspect("equal")
ax.legend()
save(fig, out_dir() / "lqr_multipliers.png")
