"""Periodic trim of level flight, the LTP model along the orbit and its Floquet multipliers,
compared with the eigenvalues of the averaged model.

Run: python examples/trim_and_floquet.py [OUT_DIR]
"""

import numpy as np
from _common import out_dir, save
from matplotlib.figure import Figure

import ornithopter as orn

model = orn.FlightModel()
trim = orn.trim(model, n_steps=100)
print(f"trim: {dict(trim.controls)}; period {trim.period:.4f} s; "
      f"residual {trim.residual.norm:.2e}")
ltp = orn.linearize(model, trim)
fl = orn.floquet(ltp, n_steps=4 * ltp.n_t)
lti = ltp.averaged()
print("|multipliers|:", np.round(np.abs(fl.multipliers), 4))
for m in lti.modes():
    print(f"  {m.name:24s} eigenvalue {complex(m.eigenvalue):.3f}")

fig = Figure(figsize=(5, 5), layout="constrained")
ax = fig.subplots()
th = np.linspace(0, 2 * np.pi, 200)
ax.plot(np.cos(th), np.sin(th), color="0.6")
ax.plot(fl.multipliers.real, fl.multipliers.imag, "x")
ax.set_aspect("equal")
ax.set_xlabel("Re μ")
ax.set_ylabel("Im μ")
save(fig, out_dir() / "floquet_multipliers.png")
