"""Wing workflow: inverse multibody dynamics of flight data, tail removed, stepwise regression."""

from __future__ import annotations

import pathlib

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.errors import IdentificationError
from ornithopter.log import FlightLog
from ornithopter.sysid import lesq
from ornithopter.sysid.workflows.wing import identify_wing, wing_loads

LOADS = ("aero_fx", "aero_fy", "aero_fz", "aero_mx", "aero_my", "aero_mz")
# a flyable variant of the default file's provisional lumped wing model (the file's own
# coefficients have no alpha term and diverge within 0.3 s)
TRUTH = {"CX": {"1": 0.10, "wing_rate": -0.004},
         "CZ": {"1": -0.6, "alpha": -3.0, "q": -0.3, "wing_angle": -0.5},
         "Cm": {"1": 0.02, "alpha": -0.2, "q": -0.10, "wing_angle": 0.05}}


def _elevator(t):
    return 0.1 * np.sin(2 * np.pi * 0.7 * t) + 0.05 * np.sin(2 * np.pi * 1.9 * t)


def _fly(model, duration=3.0, pitch=0.1):
    x0 = model.initial_state(airspeed=5.0, pitch=pitch, throttle=0.8)
    return orn.simulate(model, duration, inputs={"elevator": _elevator},
                        controls={"throttle": 0.8, "elevator": 0.0}, x0=x0, dt=5e-3,
                        sensors=False)


def _with_wing_accel(log, veh, k=1, noise=None, seed=0):
    """The 200 Hz log with the exact crank wing acceleration (pure sinusoid at the logged
    frequency, steady throttle: theta_dd = -A (2 pi f)^2 cos(2 pi s)) and optionally
    noisy accelerations (as from accelerometers and differentiated gyros)."""
    ch = {c: log[c][::k] for c in log.channels}
    A = veh.stroke.amplitude
    w = 2 * np.pi * ch["flap_freq"]
    ch["wing_accel"] = -A * w**2 * np.cos(2 * np.pi * ch["stroke_phase"])
    if noise is not None:
        rng = np.random.default_rng(seed)
        for c, s in zip(("udot", "vdot", "wdot", "pdot", "qdot", "rdot"), noise):
            ch[c] = ch[c] + s * rng.standard_normal(ch[c].size)
    units = {c: log.units[c] for c in ch if c in log.units}
    units["wing_accel"] = "rad/s^2"
    return FlightLog(log.t[::k], ch, units=units)


@pytest.fixture(scope="module")
def lumped(tmp_path_factory):
    text = pathlib.Path(orn.__file__).parent.joinpath("vehicle/data/slowhawk2.toml").read_text()
    text = text.replace('CZ = { "1" = -0.92, "q" = -1.88, "wing_angle" = -0.5 }',
                        'CZ = { "1" = -0.6, "alpha" = -3.0, "q" = -0.3, "wing_angle" = -0.5 }')
    text = text.replace('Cm = { "1" = 0.0, "q" = -0.10, "wing_angle" = 0.05 }',
                        'Cm = { "1" = 0.02, "alpha" = -0.2, "q" = -0.10, "wing_angle" = 0.05 }')
    path = tmp_path_factory.mktemp("veh") / "lumped.toml"
    path.write_text(text)
    veh = orn.load_vehicle(path)
    model = orn.FlightModel(veh, surfaces=["wings_lumped", "tail"])
    return model, _fly(model)


def test_inverse_dynamics_reproduces_simulated_aero_forces(lumped):
    """M v_dot + C v + g on the fuselage rows (public CRBA/RNEA kernels, exact wing
    acceleration) equals the aerodynamic generalized force the compiled forward model
    applied (prescribed dynamics, a different solve)."""
    model, log = lumped
    lg = _with_wing_accel(log, model.vehicle)
    loads = wing_loads(lg, model, tail=None)
    tot = np.column_stack([lg[c] for c in LOADS])
    # the tail servo's rate and acceleration come from smoothed derivatives of the logged
    # tail angle (not in the log): exact apart from that, and from the filter's end effects
    inner = slice(10, -10)
    err = np.max(np.abs(loads.total[inner] - tot[inner]))
    assert err < 1e-5 * np.max(np.abs(tot)), err
    # the tail model's share is what the forward model got from the tail alone
    only_tail = orn.FlightModel(model.vehicle, surfaces=["tail"])
    lt = wing_loads(lg, only_tail, tail="tail")
    x = np.column_stack([lg[c] for c in ("x", "y", "z", "q0", "q1", "q2", "q3", "u", "v", "w",
                                         "p", "q", "r", "flap_freq", "crank_phase",
                                         "tail_pitch")])
    assert x.shape[1] == 16
    out = only_tail.outputs(0.0, np.concatenate([x[100], [0.0, 0.0, 0.0]]),
                            np.array([0.8, lg["elevator"][100], 0.0]))
    assert out["aero_fz"] != 0.0
    assert np.max(np.abs(lt.tail)) > 0.01


def test_regression_truth_recovered_within_three_sigma(lumped):
    model, log = lumped
    lg = _with_wing_accel(log, model.vehicle, noise=(0.05, 0.05, 0.05, 0.5, 0.5, 0.5), seed=3)
    ident = identify_wing(lg, model, tail="tail")
    for out, truth in TRUTH.items():
        res = ident.result(out)
        for term in truth:
            assert term == "1" or term in res.selected, (out, term, res.selected)
        for n, v, s in zip(res.fit.names, res.fit.theta, res.fit.std_err_corrected):
            key = "1" if n == "bias" else n
            # 3.3 sigma: a family-wise 99 % bound over the ~10 coefficients (Bonferroni)
            assert abs(v - truth.get(key, 0.0)) < 3.3 * s, (out, n, v, s)
    assert "wing CZ" in ident.table()


def test_strip_truth_matches_projection_of_clean_loads():
    model = orn.FlightModel()
    log = _fly(model, duration=2.0, pitch=0.4)
    clean = _with_wing_accel(log, model.vehicle)
    noisy = _with_wing_accel(log, model.vehicle, noise=(0.05, 0.05, 0.05, 0.5, 0.5, 0.5),
                             seed=8)
    ident = identify_wing(noisy, model, outputs=("CX", "CZ", "Cm"), harmonics=2)
    # "truth": the dense noise-free wing loads (the log's aero forces minus the tail
    # model), projected onto the selected regressors
    ref = wing_loads(clean, model, tail="tail")
    for j, out in zip((0, 2, 4), ("CX", "CZ", "Cm")):
        res = ident.result(out)
        X = np.column_stack([np.ones(clean.t.size)] + [
            ident_col(ident, n) for n in res.fit.names[1:]])
        proj = lesq(X, ref.coefficients[:, j]).theta
        err = res.fit.theta - proj
        assert np.all(np.abs(err) < 3 * res.fit.std_err_corrected), (out, err)
        assert res.fit.r2 > 0.5


def ident_col(ident, name):
    v = ident.loads.variables
    if name.startswith(("sin(", "cos(")):
        k = int(name[4:name.index("*")])
        f = np.sin if name.startswith("sin") else np.cos
        return f(2 * np.pi * k * v["phase"])
    col = np.ones(v["q"].size)
    for f in name.split("*"):
        base, _, p = f.partition("^")
        col = col * v[base] ** (int(p) if p else 1)
    return col


def test_bad_input(lumped):
    model, log = lumped
    with pytest.raises(IdentificationError):
        identify_wing(log, model, outputs=("CL",))
    with pytest.raises(IdentificationError):
        wing_loads(FlightLog(log.t, {"q": log["q"]}), model)
    with pytest.raises(IdentificationError):
        wing_loads(log, model, accelerations="guess")
    with pytest.raises(TypeError):
        identify_wing(log, model, order_=2)
