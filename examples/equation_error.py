"""Equation-error identification of the flapping drive (throttle -> flapping frequency):
least squares with Cramér-Rao bounds corrected for coloured residuals (Klein & Morelli §5).

Run: python examples/equation_error.py [OUT_DIR]
"""

import numpy as np
from _common import out_dir, save
from matplotlib.figure import Figure

import ornithopter as orn
from ornithopter.data.signal import smooth_derivative
from ornithopter.sim.inputs import design_multisines

model = orn.FlightModel()
design = design_multisines(1, 3.0, f_min=0.3, f_max=3.0, amplitude=0.1, flap_frequency=4.8)
x0 = model.initial_state(airspeed=8.0, pitch=0.1, throttle=0.8, servo_u=[-0.35, 0.0])
log = orn.simulate(model, 3.0, {"throttle": lambda t: design(t)[..., 0]},
                   controls={"throttle": 0.8, "elevator": -0.35}, x0=x0, seed=3,
                   sensors=False)

rng = np.random.default_rng(3)
t = log.t[::5]
f = log["flap_freq"][::5] + 0.02 * rng.standard_normal(t.size)   # a noisy tachometer
fdot = smooth_derivative(f, t[1] - t[0], method="savgol", window=0.15)
X = np.column_stack([log["throttle"][::5], f, np.ones_like(f)])
fit = orn.sysid.lesq(X[20:-20], fdot[20:-20], names=("throttle", "f", "bias"))
print(orn.sysid.format_table(fit, title="df/dt = a throttle + b f + c"))
tau = -1 / fit.theta[1]
drive = model.actuators.drive
print(f"time constant {tau:.3f} s (true {drive.time_constant}); "
      f"gain {-fit.theta[0] / fit.theta[1]:.2f} Hz (true {drive.gain})")

fig = Figure(figsize=(6, 3), layout="constrained")
ax = fig.subplots()
ax.plot(t[20:-20], fdot[20:-20], lw=0.6, label="measured")
ax.plot(t[20:-20], X[20:-20] @ fit.theta, "--", label="model")
ax.set_xlabel("time [s]")
ax.set_ylabel("df/dt [Hz/s]")
ax.legend()
save(fig, out_dir() / "equation_error.png")
