"""Forward sensitivity equations of the flight model (ornithopter.sim.sensitivity) and their
use by FlightOutputErrorModel / output_error."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.errors import ModelError
from ornithopter.sim.flight import rk4_k
from ornithopter.sim.sensitivity import forward_sensitivity, output_sensitivity
from ornithopter.sysid import LinearStateSpaceModel, Manoeuvre, output_error
from ornithopter.sysid.workflows.flight_oe import FlightOutputErrorModel

SURF = ["wing_right", "wing_left", "tail_poly"]
DT = 0.005  # 200 Hz
# compared states: u, w, q, q2 (pitch part of the attitude), tail-pitch servo position
COLS = [7, 9, 11, 5, 15]


@pytest.fixture(scope="module")
def flight():
    fm = orn.FlightModel(surfaces=SURF)
    x0 = fm.initial_state(airspeed=5.0, pitch=0.4, throttle=0.8, servo_u=[-0.25, 0.0])
    n = 200  # 1 s
    th = np.arange(2 * n + 1) * 0.5 * DT
    elev = -0.25 + 0.08 * np.sin(2 * np.pi * 1.3 * th)
    thr = 0.8 + 0.1 * (th > 0.3)  # a throttle step moves the drive's time constant
    U = np.ascontiguousarray(np.column_stack([thr, elev, np.zeros(th.size)]))
    return fm, x0, n, U


PARAMS = ["tail_poly.Cm.alpha", "tail_poly.CZ.alpha", "tail_pitch_servo.natural_frequency",
          "tail_pitch_servo.damping_ratio", "flap_drive.time_constant"]


def _slots(fm):
    """The kernel's index map for PARAMS (built by the adapter from the vehicle file)."""
    return [(s.table, s.index) for s in FlightOutputErrorModel(fm, PARAMS, ["q"]).slots]


def _perturbed(P, table, index, value):
    """A copy of P with one parameter entry replaced (independent of the kernel's aliasing)."""
    if table in ("r_coef", "p_tab"):
        a = np.array(getattr(P.aero, table))
        a[index] = value
        a.setflags(write=False)
        return P._replace(aero=P.aero._replace(**{table: a}))
    a = np.array(getattr(P, table))
    a[index] = value
    a.setflags(write=False)
    return P._replace(**{table: a})


def _central_fd(P, x0, n, U, table, index, rel=1e-5):
    """dX/dtheta by central differences of the whole compiled simulator."""
    v = float(getattr(P.aero, table)[index] if table in ("r_coef", "p_tab")
              else getattr(P, table)[index])
    h = rel * max(abs(v), 1.0)
    Xp, okp = rk4_k(x0, 0.0, DT, n, U, _perturbed(P, table, index, v + h))
    Xm, okm = rk4_k(x0, 0.0, DT, n, U, _perturbed(P, table, index, v - h))
    assert okp and okm
    return (Xp - Xm) / (2 * h)


def test_slot_map_points_at_the_file_values(flight):
    fm = flight[0]
    vals = [fm.params.aero.r_coef[i] if t == "r_coef" else getattr(fm.params, t)[i]
            for t, i in _slots(fm)]
    np.testing.assert_array_equal(vals, [-3.32, -1.6, 35.0, 0.7, 0.2])


@pytest.mark.parametrize("central, tol", [(False, 1e-5), (True, 1e-7)])
def test_sensitivities_match_central_differences_of_the_simulator(flight, central, tol):
    fm, x0, n, U = flight
    P = fm.params
    slots = _slots(fm)
    sp = forward_sensitivity(P, x0, 0.0, DT, n, U, slots, central=central)
    assert sp.ok
    # the state is the plain simulator's (to rounding), and the model is untouched
    X, _ = rk4_k(x0, 0.0, DT, n, U, P)
    np.testing.assert_allclose(sp.X, X, rtol=0, atol=1e-12)
    assert sp.n_rhs == 4 * n * (1 + (2 if central else 1) * len(slots))
    np.testing.assert_array_equal(P.aero.r_coef, fm.params.aero.r_coef)
    assert not P.servo.flags.writeable
    for j, (table, index) in enumerate(slots):
        ref = _central_fd(P, x0, n, U, table, index)[:, COLS]
        got = sp.S[:, j, COLS]
        err = np.max(np.abs(got - ref)) / np.max(np.abs(ref))
        assert err < tol, (table, index, err)
        assert np.max(np.abs(ref)) > 1e-6  # the parameter really moves the flight


@pytest.mark.parametrize("central, coarse", [(False, False), (True, False), (False, True)])
def test_threaded_pass_equals_the_single_thread_pass_bit_for_bit(flight, central, coarse):
    fm, x0, n, U = flight
    slots = _slots(fm)
    one = forward_sensitivity(fm.params, x0, 0.0, DT, n, U, slots, central=central,
                              coarse=coarse)
    for threads in (2, 3, 9):  # 9 > 5 directions: one direction per group
        par = forward_sensitivity(fm.params, x0, 0.0, DT, n, U, slots, central=central,
                                  threads=threads, coarse=coarse)
        assert par.ok
        np.testing.assert_array_equal(par.X, one.X)
        np.testing.assert_array_equal(par.S, one.S)
        groups = min(threads, len(slots))  # each group repeats the nominal evaluation
        assert par.n_rhs == one.n_rhs + 4 * n * (groups - 1)
    # the output sensitivities of a threaded pass (its tables restored, unperturbed)
    T = np.arange(n + 1) * DT
    a1, d1, _ = output_sensitivity(one, T, U[::2])
    a2, d2, _ = output_sensitivity(par, T, U[::2])
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(d1, d2)
    with pytest.raises(ModelError, match="threads"):
        forward_sensitivity(fm.params, x0, 0.0, DT, n, U, slots, threads=0)
    # no directions at all: the plain RK4 flight, whatever the thread count
    none = forward_sensitivity(fm.params, x0, 0.0, DT, n, U, [], central=central,
                               coarse=coarse, threads=2)
    assert none.S.shape == (n + 1, 0, fm.n_x) and none.n_rhs == 4 * n
    np.testing.assert_array_equal(none.X, one.X)


def test_coarse_sensitivities_are_second_order_and_the_states_exact(flight):
    """Heun's step for the sensitivities: the states are RK4's bit for bit, the RHS work
    is 4 + 2 n_d per step, and the error against the RK4 tangent falls as dt^2."""
    fm, x0, _, _ = flight
    slots = _slots(fm)
    errs = []
    for dt in (DT, DT / 2):
        n = round(0.5 / dt)
        th = np.arange(2 * n + 1) * 0.5 * dt
        U = np.ascontiguousarray(np.column_stack(
            [np.full(th.size, 0.8), -0.25 + 0.08 * np.sin(2 * np.pi * 1.3 * th),
             np.zeros(th.size)]))
        fine = forward_sensitivity(fm.params, x0, 0.0, dt, n, U, slots, central=True)
        co = forward_sensitivity(fm.params, x0, 0.0, dt, n, U, slots, coarse=True)
        assert co.ok
        np.testing.assert_array_equal(co.X, fine.X)
        assert co.n_rhs == n * (4 + 2 * len(slots))
        # (the drive's time constant is inert at constant throttle: its S is exactly 0)
        moving = [j for j in range(len(slots)) if np.max(np.abs(fine.S[:, j])) > 0]
        assert len(moving) == len(slots) - 1
        np.testing.assert_array_equal(co.S[:, [j for j in range(len(slots)) if j not in moving]],
                                      0.0)
        errs.append(max(np.max(np.abs(co.S[:, j] - fine.S[:, j])) / np.max(np.abs(fine.S[:, j]))
                        for j in moving))
    assert errs[0] < 0.05, errs
    assert 3.0 < errs[0] / errs[1] < 5.5, errs  # second order: halving dt quarters it


def test_initial_state_sensitivities_match_central_differences(flight):
    """dx/dx0 including the quaternion normalisation (x0's quaternion deliberately not unit)."""
    fm, x0, n, U = flight
    n = 60
    U = U[: 2 * n + 1]
    x0 = x0.copy()
    x0[3:7] *= 1.1
    sp = forward_sensitivity(fm.params, x0, 0.0, DT, n, U, [("drive", (2,))],
                             initial_state=True, central=True)
    assert sp.S.shape == (n + 1, 1 + fm.n_x, fm.n_x)

    def run(x):
        x = x.copy()
        x[3:7] /= np.linalg.norm(x[3:7])
        return rk4_k(x, 0.0, DT, n, U, fm.params)[0]

    for i in [2, 3, 5, 7, 9, 11, 13, 15]:
        h = 1e-6 * max(abs(x0[i]), 1.0)
        e = np.zeros(fm.n_x)
        e[i] = h
        ref = (run(x0 + e) - run(x0 - e)) / (2 * h)
        got = sp.S[:, 1 + i, :]
        assert np.max(np.abs(got - ref)) < 1e-6 * max(np.max(np.abs(ref)), 1.0), i
    # the quaternion sensitivities stay tangent to the unit sphere (renormalisation)
    q = sp.X[:, 3:7]
    dots = np.einsum("ki,kji->kj", q, sp.S[:, :, 3:7])
    assert np.max(np.abs(dots)) < 1e-9


def test_servo_sensitivity_obeys_the_closed_form(flight):
    """The tail-pitch servo is a linear second-order system driven by its command alone:
    after a command step of size a from rest, y(t) = a g(wn t; zeta), so
    dy/dwn = (t / wn) y_dot = a t e^(-zeta wn t) sin(wd t) / sqrt(1 - zeta^2) exactly; and
    dy/dzeta matches the exact (matrix-exponential) sensitivities of LinearStateSpaceModel.
    The kernel integrates the whole flight; only the servo rows are checked."""
    fm, _, _, _ = flight
    x0 = fm.initial_state(airspeed=5.0, pitch=0.4, throttle=0.8, servo_u=[-0.25, 0.0])
    sub = 8
    n = 100 * sub  # 0.5 s in steps of DT / 8 (RK4 error (wn h)^4 ~ 2e-8)
    a = 0.1
    U = np.tile([0.8, -0.25 + a, 0.0], (2 * n + 1, 1))
    slots = [("servo", (0, 0)), ("servo", (0, 1))]
    sp = forward_sensitivity(fm.params, x0, 0.0, DT / sub, n, U, slots, central=True,
                             stride=sub)
    wn, zeta = fm.params.servo[0, 0], fm.params.servo[0, 1]
    t = np.arange(101) * DT
    wd = wn * math.sqrt(1 - zeta**2)
    dwn = a * t * np.exp(-zeta * wn * t) * np.sin(wd * t) / math.sqrt(1 - zeta**2)
    i = fm.state_names.index("tail_pitch_servo_pos")
    np.testing.assert_allclose(sp.S[:, 0, i], dwn, rtol=0, atol=1e-6 * np.max(np.abs(dwn)))

    def mats(th):
        w, z = th
        A = np.array([[0.0, 1.0], [-w * w, -2 * z * w]])
        B = np.array([[0.0], [w * w]])
        return A, B, np.array([[1.0, 0.0]]), np.zeros((1, 1))

    lin = LinearStateSpaceModel(mats, 2, 2)
    man = Manoeuvre(t, np.full(t.size, a), np.zeros(t.size))
    _, dy, _ = lin.simulate_sensitivity(np.array([wn, zeta]), man, np.zeros(2))
    for j in range(2):
        np.testing.assert_allclose(sp.S[:, j, i], dy[:, 0, j], rtol=0,
                                   atol=1e-6 * np.max(np.abs(dy[:, 0, j])))


OUTS = ["u", "w", "q", "theta", "tail_pitch", "alpha", "airspeed", "beta", "phi", "qdot",
        "aero_fz"]


@pytest.fixture(scope="module")
def record(flight):
    fm = flight[0]
    x0 = fm.initial_state(airspeed=5.0, pitch=0.4, throttle=0.8, servo_u=[-0.25, 0.0])
    t = np.arange(161) * DT
    elev = -0.25 + 0.08 * np.sin(2 * np.pi * 1.3 * t)
    rud = 0.05 * np.sin(2 * np.pi * 0.9 * t)  # lateral motion: beta and phi move
    u = np.column_stack([np.full(t.size, 0.8), elev, rud])
    return Manoeuvre(t, u, np.zeros((t.size, len(OUTS))), x0=x0)


def test_output_sensitivities_match_central_differences_of_simulate(flight, record):
    """States, Euler angles, air data and auxiliary outputs through the output map."""
    fm = flight[0]
    names = ["tail_poly.Cm.alpha", "tail_pitch_servo.natural_frequency",
             "flap_drive.time_constant"]
    m = FlightOutputErrorModel(fm, names, OUTS, sensitivities="forward-central")
    th = m.theta0.copy()
    y, dy, dx0 = m.simulate_sensitivity(th, record)
    np.testing.assert_allclose(y, m.simulate(th, record), rtol=0, atol=1e-12)
    assert dx0.shape == (record.t.size, len(OUTS), fm.n_x) and not dx0.any()
    for j in range(len(names)):
        h = 1e-5 * max(abs(th[j]), 1.0)
        tp, tm = th.copy(), th.copy()
        tp[j] += h
        tm[j] -= h
        ref = (m.simulate(tp, record) - m.simulate(tm, record)) / (2 * h)
        for c, o in enumerate(OUTS):
            scale = np.max(np.abs(ref[:, c]))
            if scale < 1e-9:
                continue
            err = np.max(np.abs(dy[:, c, j] - ref[:, c])) / scale
            assert err < 1e-6, (names[j], o, err)
    # with x0 given: initial-state sensitivities through the same output map
    _, dy2, dx0 = m.simulate_sensitivity(th, record, record.x0)
    np.testing.assert_allclose(dy2, dy, rtol=0, atol=1e-9 * np.max(np.abs(dy)))
    for i in (7, 9, 11):
        e = np.zeros(fm.n_x)
        e[i] = 1e-5
        ref = (m.simulate(th, record, record.x0 + e) - m.simulate(th, record, record.x0 - e)) \
            / 2e-5
        np.testing.assert_allclose(dx0[:, :, i], ref, rtol=0, atol=1e-6 * np.max(np.abs(ref)))


def test_auxiliary_outputs_of_a_pass_equal_the_plain_output_function(flight):
    fm, x0, _, U = flight
    sp = forward_sensitivity(fm.params, x0, 0.0, DT, 20, U[:41], [("drive", (2,))])
    T = np.arange(21) * DT
    aux, daux, n_eval = output_sensitivity(sp, T, U[:41:2])
    from ornithopter.sim.flight import outputs_k

    np.testing.assert_array_equal(aux, outputs_k(T, sp.X, np.ascontiguousarray(U[:41:2]),
                                                 fm.params))
    assert daux.shape == (21, 1, aux.shape[1]) and n_eval == 2 * 21


def test_counter_and_options(flight, record):
    fm = flight[0]
    m = FlightOutputErrorModel(fm, ["tail_poly.Cm.alpha"], ["q"])
    assert m.sensitivities == "forward" and m.provides_sensitivity
    m.simulate(m.theta0, record)
    m.simulate_sensitivity(m.theta0, record)
    n = record.t.size - 1
    assert (m.counter.simulations, m.counter.sensitivity_passes) == (1, 1)
    assert m.counter.rhs_evaluations == 4 * n + 4 * n * 2
    m.counter.reset()
    assert m.counter.rhs_evaluations == 0
    c = FlightOutputErrorModel(fm, ["tail_poly.Cm.alpha"], ["q"], sensitivities="central")
    assert not c.provides_sensitivity
    with pytest.raises(ModelError, match="central"):
        c.simulate_sensitivity(c.theta0, record)
    with pytest.raises(ModelError, match="sensitivities"):
        FlightOutputErrorModel(fm, ["tail_poly.Cm.alpha"], ["q"], sensitivities="adjoint")
    with pytest.raises(ModelError, match="sensitivity_step"):
        FlightOutputErrorModel(fm, ["tail_poly.Cm.alpha"], ["q"], sensitivity_step=2.0)
    with pytest.raises(ModelError, match="threads"):
        FlightOutputErrorModel(fm, ["tail_poly.Cm.alpha"], ["q"], threads=0)
    assert m.threads >= 1  # default: the CPUs this process may use
    with pytest.raises(ModelError, match="table"):
        forward_sensitivity(fm.params, record.x0, 0.0, DT, 2, np.zeros((5, 3)),
                            [("wave_a", (0,))])
    with pytest.raises(ModelError, match="outside"):
        forward_sensitivity(fm.params, record.x0, 0.0, DT, 2, np.zeros((5, 3)),
                            [("drive", (7,))])
    with pytest.raises(ModelError, match="rows"):
        forward_sensitivity(fm.params, record.x0, 0.0, DT, 2, np.zeros((4, 3)),
                            [("drive", (2,))])


@pytest.fixture(scope="module")
def noisy(flight):
    fm = flight[0]
    x0 = fm.initial_state(airspeed=5.0, pitch=0.4, throttle=0.8)
    t = np.arange(401) * DT  # 2 s at 200 Hz
    elev = -0.25 + 0.1 * np.sin(2 * np.pi * 0.9 * t) + 0.05 * np.sin(2 * np.pi * 2.3 * t + 1)
    u = np.column_stack([0.8 + 0.1 * (t > 0.5), elev, np.zeros(t.size)])
    names = ["tail_poly.Cm.alpha", "tail_poly.CZ.alpha", "tail_pitch_servo.damping_ratio",
             "flap_drive.time_constant"]
    outs = ["q", "theta", "w", "flap_freq", "tail_pitch"]
    truth = FlightOutputErrorModel(fm, names, outs)
    clean = truth.simulate(truth.theta0, Manoeuvre(t, u, np.zeros((t.size, 5)), x0=x0))
    rng = np.random.default_rng(11)
    sig = np.array([0.02, 0.002, 0.02, 0.01, 0.003])
    man = Manoeuvre(t, u, clean + sig * rng.standard_normal(clean.shape), x0=x0)
    return fm, names, outs, man, truth.theta0, sig


def test_output_error_with_forward_sensitivities_recovers_the_truth(noisy):
    fm, names, outs, man, truth, sig = noisy
    start = truth * np.array([0.8, 1.2, 1.3, 1.3])
    fits = {}
    for mode in ("forward", "forward-central", "central"):
        m = FlightOutputErrorModel(fm, names, outs, sensitivities=mode)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fits[mode] = (output_error(m, man, start, max_iter=20), m.counter.rhs_evaluations)
    res, rhs = fits["forward"]
    assert res.converged
    err = res.theta - truth
    assert np.all(np.abs(err) < 3 * res.std_err), (err, res.std_err)
    assert np.all(res.std_err < 0.05 * np.abs(truth))
    np.testing.assert_allclose(np.sqrt(np.diag(res.noise_cov)), sig, rtol=0.2)
    # the same estimate as with central differences of whole simulations, for fewer RHS
    # evaluations (one-sided JVPs: 1 + n_p per stage against 2 n_p + 1 simulations)
    ref, rhs_c = fits["central"]
    assert ref.converged
    assert np.max(np.abs(res.theta - ref.theta) / res.std_err) < 1e-3
    assert rhs < rhs_c
    # one-sided passes, then one refined (central-JVP) step: the estimate of central JVPs
    # throughout
    acc, rhs_a = fits["forward-central"]
    assert acc.converged
    assert np.max(np.abs(res.theta - acc.theta) / res.std_err) < 1e-6
    assert rhs < rhs_a
