"""Dynamics: the three routes to C v agree, Hamel coefficients, Christoffel C, single-body
Newton-Euler, prescribed vs free consistency, and conservation laws (momentum in vacuum
while flapping, energy with free undamped joints at RK4's order), symmetry."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.multibody import rollout
from ornithopter.vehicle.model import Body, Joint, Stroke, Vehicle

from .helpers import chain_vehicle, random_state, single_body_vehicle, systems

SYSTEMS = systems()
IDS = ["default", "chain", "single"]


def _skew(x):
    return np.array([[0, -x[2], x[1]], [x[2], 0, -x[0]], [-x[1], x[0], 0]])


def se3_structure_constants(n_v):
    """Closed form: [X_j, X_k] = X_[e_j, e_k] with the se(3) bracket
    [(nu1, w1), (nu2, w2)] = (w1 x nu2 - w2 x nu1, w1 x w2); joint fields commute."""
    G = np.zeros((n_v, n_v, n_v))
    E = np.eye(6)
    for j in range(6):
        for k in range(6):
            n1, w1, n2, w2 = E[j, :3], E[j, 3:], E[k, :3], E[k, 3:]
            G[:6, j, k] = np.r_[np.cross(w1, n2) - np.cross(w2, n1), np.cross(w1, w2)]
    return G


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_hamel_coefficients_are_se3_structure_constants(sys):
    rng = np.random.default_rng(20)
    ref = se3_structure_constants(sys.n_v)
    for _ in range(3):
        p, _ = random_state(sys, rng)
        G = sys.hamel_coefficients(p)
        assert G.shape == (sys.n_v,) * 3
        np.testing.assert_allclose(G, ref, atol=1e-12)
        np.testing.assert_allclose(G, -G.transpose(0, 2, 1), atol=1e-12)


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_coriolis_hamel_newton_euler_and_rnea_agree(sys):
    rng = np.random.default_rng(21)
    for _ in range(20):
        p, v = random_state(sys, rng, vscale=3.0)
        c_fast = sys.coriolis(p, v)
        c_hamel = sys.coriolis_hamel(p, v)
        c_ne = sys.coriolis_newton_euler(p, v)
        scale = np.abs(c_fast).max()
        np.testing.assert_allclose(c_hamel, c_fast, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(c_ne, c_fast, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(sys.bias(p, v), c_fast + sys.gravity(p), atol=1e-12 * scale)


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_coriolis_is_quadratic_in_v(sys):
    rng = np.random.default_rng(22)
    p, v = random_state(sys, rng)
    np.testing.assert_allclose(sys.coriolis(p, 2.5 * v), 6.25 * sys.coriolis(p, v),
                               rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_mass_matrix_derivatives_match_finite_differences(sys):
    rng = np.random.default_rng(23)
    p, _ = random_state(sys, rng)
    dM = sys.mass_matrix_derivatives(p)
    h = 1e-6
    for k in range(sys.n_j):
        e = np.zeros(sys.n_p)
        e[7 + k] = h
        fd = (sys.mass_matrix(p + e) - sys.mass_matrix(p - e)) / (2 * h)
        np.testing.assert_allclose(dM[k], fd, atol=1e-10)


@pytest.mark.parametrize("sys", SYSTEMS, ids=IDS)
def test_christoffel_coriolis_matrix_and_skew_property(sys):
    """C v = coriolis(p, v) and M_dot - 2 C skew, with M_dot by finite differences of M
    along theta_dot (SPEC.md section 3)."""
    rng = np.random.default_rng(24)
    h = 1e-6
    for _ in range(5):
        p, v = random_state(sys, rng)
        C = sys.coriolis_matrix(p, v)
        np.testing.assert_allclose(C @ v, sys.coriolis(p, v), atol=1e-12)
        dp = np.zeros(sys.n_p)
        dp[7:] = h * v[6:]
        Mdot = (sys.mass_matrix(p + dp) - sys.mass_matrix(p - dp)) / (2 * h)
        S = Mdot - 2 * C
        np.testing.assert_allclose(S, -S.T, atol=1e-9)
        x = rng.normal(size=sys.n_v)
        assert abs(x @ S @ x) < 1e-9 * (x @ x)


def test_single_body_reduces_to_newton_euler():
    """About the CoM: m (nu_dot + w x nu) = F + m g_b, I w_dot + w x I w = M."""
    veh = single_body_vehicle(6, com=np.zeros(3))
    sys = orn.MultibodySystem(veh)
    b = veh.bodies[0]
    rng = np.random.default_rng(25)
    for _ in range(10):
        p, v = random_state(sys, rng, vscale=3.0)
        W = rng.normal(size=(1, 6))
        Q = sys.generalized_force(p, W)
        vd = sys.forward_dynamics(p, v, external=Q)
        nu, w = v[0:3], v[3:6]
        C = np.array(_dcm(p[3:7]))
        gb = C.T @ np.array([0, 0, 9.80665])
        np.testing.assert_allclose(b.mass * (vd[0:3] + np.cross(w, nu)), W[0, 0:3] + b.mass * gb,
                                   atol=1e-12)
        np.testing.assert_allclose(b.inertia @ vd[3:6] + np.cross(w, b.inertia @ w), W[0, 3:6],
                                   atol=1e-12)


def test_single_body_with_offset_com_accelerates_its_com_by_f_over_m():
    """With the frame origin off the CoM the CoM still obeys m a_c = F (no gravity)."""
    veh = single_body_vehicle(7)
    sys = orn.MultibodySystem(veh, gravity=0.0)
    c = veh.bodies[0].com
    rng = np.random.default_rng(26)
    p, v = random_state(sys, rng)
    W = rng.normal(size=(1, 6))
    vd = sys.forward_dynamics(p, v, external=sys.generalized_force(p, W))
    nu, w, wd = v[0:3], v[3:6], vd[3:6]
    a_c = vd[0:3] + np.cross(wd, c) + np.cross(w, nu + np.cross(w, c))
    np.testing.assert_allclose(veh.bodies[0].mass * a_c, W[0, 0:3], atol=1e-12)


def _dcm(q):
    from .helpers import dcm

    return dcm(q)


@pytest.mark.parametrize("sys", SYSTEMS[:2], ids=IDS[:2])
def test_prescribed_dynamics_consistent_with_forward_dynamics(sys):
    veh = chain_vehicle(8, stiffness=0.4, damping=0.01)
    systems_ = [sys, orn.MultibodySystem(veh)]
    rng = np.random.default_rng(27)
    for s in systems_:
        for _ in range(10):
            p, v = random_state(s, rng)
            thdd = rng.normal(size=s.n_j) * 10
            ext = rng.normal(size=s.n_v) * 0.1
            res = s.prescribed_dynamics(p, v, thdd, external=ext)
            a, tau = res
            assert a.shape == (6,) and tau.shape == (s.n_j,)
            vd = s.forward_dynamics(p, v, tau, external=ext)
            np.testing.assert_allclose(vd, np.r_[a, thdd], rtol=1e-10, atol=1e-10)


def test_forward_dynamics_satisfies_equations_of_motion():
    veh = chain_vehicle(9, stiffness=0.5, damping=0.02)
    s = orn.MultibodySystem(veh)
    rng = np.random.default_rng(28)
    K = np.array([b.joint.stiffness for b in veh.bodies[1:]])
    D = np.array([b.joint.damping for b in veh.bodies[1:]])
    for _ in range(5):
        p, v = random_state(s, rng)
        tau = rng.normal(size=s.n_j)
        ext = rng.normal(size=s.n_v)
        vd = s.forward_dynamics(p, v, tau, external=ext)
        lhs = s.mass_matrix(p) @ vd + s.coriolis_hamel(p, v) + s.gravity(p)
        rhs = ext + np.r_[np.zeros(6), tau - K * p[7:] - D * v[6:]]
        np.testing.assert_allclose(lhs, rhs, atol=1e-11)


# ---------------------------------------------------------------- integrations
def _prescribed_rk4(sys, p0, v0_fus, theta_fn, *, dt, n_steps):
    """Python RK4 of the fuselage states with joints prescribed by theta_fn(t) ->
    (theta, theta_dot, theta_ddot). Returns the p and v histories."""
    def f(t, y):
        th, thd, thdd = theta_fn(t)
        p = np.r_[y[0:7], th]
        v = np.r_[y[7:13], thd]
        pd = sys.kinematics(p, v)
        a, _ = sys.prescribed_dynamics(p, v, thdd)
        return np.r_[pd[0:7], a]

    y = np.r_[p0[0:7], v0_fus]
    ps, vs = [], []
    for n in range(n_steps + 1):
        t = n * dt
        th, thd, _ = theta_fn(t)
        ps.append(np.r_[y[0:7], th])
        vs.append(np.r_[y[7:13], thd])
        if n == n_steps:
            break
        k1 = f(t, y)
        k2 = f(t + dt / 2, y + dt / 2 * k1)
        k3 = f(t + dt / 2, y + dt / 2 * k2)
        k4 = f(t + dt, y + dt * k3)
        y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        y[3:7] /= np.linalg.norm(y[3:7])
    return np.array(ps), np.array(vs)


def _flapping(veh, freq=4.0, amp=0.6):
    w = 2 * np.pi * freq
    nj = len(veh.bodies) - 1
    phase = np.linspace(0, 1.0, nj, endpoint=False)
    amps = amp * np.linspace(1.0, 0.5, nj)

    def fn(t):
        return (amps * np.cos(w * t + 2 * np.pi * phase), -amps * w * np.sin(w * t + 2 * np.pi
                * phase), -amps * w**2 * np.cos(w * t + 2 * np.pi * phase))
    return fn


@pytest.mark.parametrize("veh", [orn.load_vehicle(), chain_vehicle(10)], ids=["default", "chain"])
def test_vacuum_flapping_conserves_momentum(veh):
    """No gravity, no aerodynamics: joint torques are internal, so linear momentum and the
    angular momentum about the system CoM (both NED) stay constant while flapping."""
    sys = orn.MultibodySystem(veh, gravity=0.0)
    rng = np.random.default_rng(29)
    p0, v0 = random_state(sys, rng)
    fn = _flapping(veh)
    ps, vs = _prescribed_rk4(sys, p0, v0[0:6], fn, dt=1e-3, n_steps=250)
    L0, H0 = sys.momentum(ps[0], vs[0])
    drift_L = drift_H = 0.0
    for p, v in zip(ps[::10], vs[::10], strict=True):
        L, H = sys.momentum(p, v)
        drift_L = max(drift_L, np.abs(L - L0).max())
        drift_H = max(drift_H, np.abs(H - H0).max())
    assert drift_L < 1e-9 * np.abs(L0).max()
    assert drift_H < 1e-7 * np.abs(H0).max()
    # and the motion really was violent: the fuselage attitude moved
    assert np.abs(ps[-1, 3:7] - ps[0, 3:7]).max() > 1e-3


def _with_springs(veh, k=0.05, *, graded=True):
    bodies = [veh.bodies[0]] + [dataclasses.replace(b, joint=dataclasses.replace(
        b.joint, stiffness=k * (1 + 0.3 * i * graded), damping=0.0))
        for i, b in enumerate(veh.bodies[1:])]
    return dataclasses.replace(veh, bodies=tuple(bodies))


def test_energy_conserved_at_rk4_order():
    """Free undamped joints with springs and gravity: the largest total-energy error over
    1 s falls by ~2^4 = 16 each time dt is halved (classical RK4, global order 4)."""
    sys = orn.MultibodySystem(_with_springs(orn.load_vehicle()))
    rng = np.random.default_rng(30)
    p0, v0 = random_state(sys, rng, vscale=2.0)

    def energy(p, v):
        return sys.kinetic_energy(p, v) + sys.potential_energy(p)

    E0 = energy(p0, v0)
    errs = []
    for dt in (2e-3, 1e-3, 5e-4):
        tr = rollout(sys, p0, v0, dt=dt, n_steps=round(1.0 / dt))
        every = round(4e-3 / dt)
        E = [energy(a, b) for a, b in zip(tr.p[::every], tr.v[::every], strict=True)]
        errs.append(np.abs(np.array(E) - E0).max())
    r1, r2 = errs[0] / errs[1], errs[1] / errs[2]
    assert 13 < r1 < 21 and 13 < r2 < 21, (errs, r1, r2)
    assert errs[2] < 1e-9 * abs(E0)


def test_rollout_matches_python_rk4_and_damping_dissipates():
    veh = chain_vehicle(11, stiffness=0.3, damping=0.002)
    sys = orn.MultibodySystem(veh)
    rng = np.random.default_rng(31)
    p0, v0 = random_state(sys, rng)
    tau = rng.normal(size=(20, sys.n_j)) * 0.01
    tr = rollout(sys, p0, v0, dt=2e-3, n_steps=20, tau=tau)
    p, v = p0.copy(), v0.copy()
    for n in range(20):
        def f(p, v, tn=tau[n]):
            return sys.kinematics(p, v), sys.forward_dynamics(p, v, tn)
        k1 = f(p, v)
        k2 = f(p + 1e-3 * k1[0], v + 1e-3 * k1[1])
        k3 = f(p + 1e-3 * k2[0], v + 1e-3 * k2[1])
        k4 = f(p + 2e-3 * k3[0], v + 2e-3 * k3[1])
        p = p + 2e-3 / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + 2e-3 / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        p[3:7] /= np.linalg.norm(p[3:7])
    np.testing.assert_allclose(tr.p[-1], p, atol=1e-12)
    np.testing.assert_allclose(tr.v[-1], v, atol=1e-11)
    assert tr.t.shape == (21,) and tr.t[-1] == pytest.approx(0.04)
    # damping only (no torques, no gravity): energy decreases monotonically
    s0 = orn.MultibodySystem(veh, gravity=0.0)
    tr = rollout(s0, p0, v0, dt=2e-3, n_steps=200)
    E = [s0.kinetic_energy(a, b) + s0.potential_energy(a) for a, b in zip(tr.p, tr.v,
                                                                          strict=True)]
    assert np.all(np.diff(E) < 1e-12)


def mirrored_vehicle():
    """A vehicle symmetric about the fuselage x-z plane (wings mirrored, tail on the
    plane), built by mirroring y."""
    rng = np.random.default_rng(12)
    Mi = np.diag([1.0, -1.0, 1.0])

    def inertia_xz_symmetric(scale):
        A = rng.normal(size=(3, 3))
        A = A @ A.T + 3 * np.eye(3)
        A[0, 1] = A[1, 0] = A[1, 2] = A[2, 1] = 0.0  # symmetric about x-z
        return scale * A

    Iw = rng.normal(size=(3, 3))
    Iw = 1e-4 * (Iw @ Iw.T + 3 * np.eye(3))
    cw = np.array([-0.05, 0.2, 0.01])
    jr = Joint(axis=[-1.0, 0.1, 0.05], origin=[0.02, 0.01, -0.03], rotation=np.eye(3))
    jl = Joint(axis=Mi @ jr.axis * -1, origin=Mi @ jr.origin, rotation=np.eye(3))
    bodies = (
        Body("fuselage", -1, 0.4, [0.0, 0.0, 0.01], inertia_xz_symmetric(1e-3)),
        Body("wing_right", 0, 0.03, cw, Iw, jr),
        Body("wing_left", 0, 0.03, Mi @ cw, Mi @ Iw @ Mi, jl),
        Body("tail_link", 0, 0.0, np.zeros(3), np.zeros((3, 3)),
             Joint(axis=[1.0, 0, 0], origin=[-0.35, 0, 0])),
        Body("tail", 3, 0.02, [-0.1, 0.0, 0.003], inertia_xz_symmetric(5e-5),
             Joint(axis=[0, 1.0, 0], origin=[0, 0, 0])),
    )
    return Vehicle("mirrored", bodies, Stroke(frequency=4.0, amplitude=0.6))


LATERAL_V = [1, 3, 5]  # v, p, r


@pytest.mark.parametrize("veh", [mirrored_vehicle(), orn.load_vehicle()],
                         ids=["mirrored", "default"])
def test_symmetric_flapping_keeps_lateral_states_zero(veh):
    """Wings flapped alike, tail roll 0, from a symmetric state (no sideslip, roll, yaw,
    level wings): the lateral states stay zero (SPEC.md section 3)."""
    sys = orn.MultibodySystem(veh)
    ir, il = veh.joint_index("wing_right") if veh.name != "mirrored" else 0, \
        veh.joint_index("wing_left") if veh.name != "mirrored" else 1
    w = 2 * np.pi * 4.0

    def fn(t):
        th = np.zeros(sys.n_j)
        thd = np.zeros(sys.n_j)
        thdd = np.zeros(sys.n_j)
        for i in (ir, il):
            th[i] = 0.1 + 0.6 * np.cos(w * t)
            thd[i] = -0.6 * w * np.sin(w * t)
            thdd[i] = -0.6 * w * w * np.cos(w * t)
        th[-1] = 0.2 * np.sin(w * t)  # tail pitch (the last joint in both vehicles)
        thd[-1] = 0.2 * w * np.cos(w * t)
        thdd[-1] = -0.2 * w * w * np.sin(w * t)
        return th, thd, thdd

    q0 = np.array([np.cos(0.1), 0, np.sin(0.1), 0])  # nose up, no bank or heading
    p0 = np.r_[0, 0, -10, q0, fn(0)[0]]
    ps, vs = _prescribed_rk4(sys, p0, np.array([8.0, 0, 0.5, 0, 0.3, 0]), fn, dt=2e-3,
                             n_steps=100)
    lateral = np.r_[np.abs(vs[:, LATERAL_V]).max(), np.abs(ps[:, [1, 4, 6]]).max()]
    assert lateral.max() < 1e-13, lateral
    assert np.abs(vs[:, 4] - vs[0, 4]).max() > 0.1  # the pitch rate did respond
    # free joints (springs) from a symmetric state, compiled rollout
    s2 = orn.MultibodySystem(_with_springs(veh, graded=False))
    v0 = np.zeros(s2.n_v)
    v0[[0, 2, 4]] = [8.0, 0.5, 0.3]
    v0[6 + ir] = v0[6 + il] = 3.0
    tr = rollout(s2, p0, v0, dt=1e-3, n_steps=300)
    assert np.abs(tr.v[:, LATERAL_V]).max() < 1e-12
    assert np.abs(tr.p[:, [1, 4, 6]]).max() < 1e-12
    np.testing.assert_allclose(tr.p[:, 7 + ir], tr.p[:, 7 + il], atol=1e-12)


def test_rollout_and_tree_validation():
    from ornithopter.errors import ModelError

    sys = orn.MultibodySystem(chain_vehicle(13))
    p0 = np.r_[0, 0, 0, 2.0, 0, 0, 0, np.zeros(sys.n_j)]  # non-unit q is normalised
    v0 = np.zeros(sys.n_v)
    tr = rollout(sys, p0, v0, dt=1e-3, n_steps=3)
    assert np.linalg.norm(tr.p[:, 3:7], axis=1) == pytest.approx(1.0, abs=1e-15)
    for kw in ({"dt": 0.0, "n_steps": 3}, {"dt": 1e-3, "n_steps": -1},
               {"dt": 1e-3, "n_steps": 3, "tau": np.zeros((2, sys.n_j))},
               {"dt": 1e-3, "n_steps": 3, "external": np.full(sys.n_v, np.inf)}):
        with pytest.raises(ModelError):
            rollout(sys, p0, v0, **kw)
    with pytest.raises(TypeError):
        rollout(sys, p0, v0, dt=1e-3, n_steps=3, tua=None)
    veh = chain_vehicle(14)
    leaf = dataclasses.replace(veh.bodies[4], mass=0.0, inertia=np.zeros((3, 3)))
    with pytest.raises(ModelError, match="massless"):
        orn.MultibodySystem(dataclasses.replace(veh, bodies=(*veh.bodies[:4], leaf)))
    skewed = dataclasses.replace(veh.bodies[3], joint=dataclasses.replace(
        veh.bodies[3].joint, rotation=np.diag([1.0, 1.0, -1.0])))
    with pytest.raises(ModelError, match="rotation"):
        orn.MultibodySystem(dataclasses.replace(veh, bodies=(*veh.bodies[:3], skewed,
                                                                *veh.bodies[4:])))
    no_joint = dataclasses.replace(veh.bodies[3], joint=None)
    with pytest.raises(ModelError, match="joint"):
        orn.MultibodySystem(dataclasses.replace(veh, bodies=(*veh.bodies[:3], no_joint,
                                                                *veh.bodies[4:])))


def test_hamel_coefficients_with_non_unit_quaternion():
    sys = orn.MultibodySystem(chain_vehicle(15))
    rng = np.random.default_rng(32)
    p, _ = random_state(sys, rng)
    p[3:7] *= 3.0
    np.testing.assert_allclose(sys.hamel_coefficients(p), se3_structure_constants(sys.n_v),
                               atol=1e-12)
