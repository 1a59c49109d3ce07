"""Output-error (maximum-likelihood) identification of the tail-pitch servo, a second-order
system, from a simulated 3-2-1-1 manoeuvre, with Cramér-Rao bounds (Klein & Morelli §6).

Run: python examples/output_error.py [OUT_DIR]
"""

import numpy as np
from _common import out_dir, save
from matplotlib.figure import Figure

import ornithopter as orn
from ornithopter.sim.inputs import Input3211

model = orn.FlightModel()
x0 = model.initial_state(airspeed=8.0, pitch=0.1, throttle=0.8, servo_u=[-0.35, 0.0])
log = orn.simulate(model, 2.0, {"elevator": Input3211(amplitude=0.05, unit=0.1, start=0.2)},
                   controls={"throttle": 0.8, "elevator": -0.35}, x0=x0, seed=4,
                   sensors=False)
rng = np.random.default_rng(4)
u = log["elevator"] + 0.35
y = log["tail_pitch"] + 0.35 + 0.002 * rng.standard_normal(len(log))


def matrices(theta):
    wn, zeta = theta
    A = np.array([[0.0, 1.0], [-wn**2, -2 * zeta * wn]])
    return A, np.array([[0.0], [wn**2]]), np.array([[1.0, 0.0]]), np.zeros((1, 1))


man = orn.sysid.Manoeuvre(t=log.t, u=u[:, None], y=y[:, None], x0=np.array([y[0], 0.0]))
ssm = orn.sysid.LinearStateSpaceModel(matrices, 2, 2, names=("omega_n", "zeta"))
res = orn.sysid.output_error(ssm, man, np.array([20.0, 1.0]),
                             bounds=(np.array([1.0, 0.05]), np.array([1000.0, 5.0])))
servo = model.actuators.servos[0]
for name, val, se, true in zip(("omega_n [rad/s]", "zeta [-]"), res.theta,
                               res.std_err_corrected,
                               (servo.natural_frequency, servo.damping_ratio)):
    print(f"{name:16s} {val:9.4f} ± {se:.4f}   (true {true})")

fig = Figure(figsize=(6, 3), layout="constrained")
ax = fig.subplots()
ax.plot(log.t, y, lw=0.6, label="measured")
ax.plot(log.t, np.ravel(res.outputs[0] if isinstance(res.outputs, (list, tuple))
                        else res.outputs), "--", label="identified model")
ax.set_xlabel("time [s]")
ax.set_ylabel("tail pitch [rad]")
ax.legend()
save(fig, out_dir() / "output_error.png")
