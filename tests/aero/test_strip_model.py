"""Strip wing, flat-plate tail and regression models against closed forms and invariants."""

import math

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.aero.model import build_aero, validate_surfaces, wind_in_bodies_k
from ornithopter.aero.regression import REGRESSORS
from ornithopter.aero.sections import helmbold_slope, section_coefficients
from ornithopter.errors import VehicleError
from ornithopter.vehicle.model import Body, Stroke, Surface, Vehicle

from .kin import body_velocities, jacobians, poses, to_fuselage

RHO = 1.225


def one_body(*surfaces, source="test.toml"):
    body = Body("plate", -1, 1.0, np.zeros(3), np.eye(3))
    return Vehicle("t", (body,), Stroke(4.0, 0.5), surfaces=surfaces, source=source)


def wing(span=1.0, chord=0.1, **kw):
    p = dict(root=[0.0, 0.0, 0.0], tip=[0.0, span, 0.0], chord_root=chord, chord_tip=chord)
    p.update(kw)
    return Surface("w", 0, "strip_wing", p)


@pytest.fixture(scope="module")
def veh():
    return orn.load_vehicle()


def test_high_aspect_ratio_lift_slope_is_thin_airfoil(veh):
    # a rectangular wing of AR 1000 (for the mirrored pair) at small alpha: the strip
    # model must give C_L = a alpha with Helmbold's slope -> 2 pi (thin airfoil theory)
    for ar in (1000.0, 6.0):
        span = ar * 0.1 / 2
        m = build_aero(one_body(wing(span=span)))
        alpha, v = 0.02, 10.0
        bv = np.array([[v * np.cos(alpha), 0.0, v * np.sin(alpha), 0, 0, 0]])
        w = m.wrenches(bv, rho=RHO)
        q_s = 0.5 * RHO * v**2 * span * 0.1
        cl = -(w[0, 2] * np.cos(alpha) - w[0, 0] * np.sin(alpha)) / q_s  # lift: up, normal to V
        a0 = 2 * np.pi
        x = a0 / (np.pi * ar)
        slope = a0 / (np.sqrt(1 + x * x) + x)  # Helmbold, Anderson eq. 5.81
        assert cl / alpha == pytest.approx(slope, rel=2e-3)  # sin 2a / 2 ~ a (1 - 2a^2/3)
        if ar > 100:
            assert cl / alpha == pytest.approx(2 * np.pi, rel=5e-3)


def test_flat_plate_broadside_and_reversed_flow():
    m = build_aero(one_body(wing(span=2.0, chord=0.2, cd0=0.02, cd90=1.98)))
    v = 7.0
    q_s = 0.5 * RHO * v**2 * 0.4
    # plate moving down (air from below, alpha = 90 deg): drag C_D0 + C_D90 straight up
    w = m.wrenches(np.array([[0.0, 0, v, 0, 0, 0]]), rho=RHO)
    assert w[0, :3] == pytest.approx([0.0, 0.0, -q_s * 2.0], abs=1e-9)
    # broadside the normal force acts at mid-chord x = -c/2 = -0.1 aft of the leading-edge
    # origin: M_y = z F_x - x F_z = 0.1 F_z
    assert w[0, 4] == pytest.approx(0.1 * (-q_s * 2.0), rel=1e-9)
    # reversed flow at small incidence: lift equal to forward flow's, same direction
    al = 0.03
    fwd = m.wrenches(np.array([[v * np.cos(al), 0, v * np.sin(al), 0, 0, 0]]), rho=RHO)
    rev = m.wrenches(np.array([[-v * np.cos(al), 0, v * np.sin(al), 0, 0, 0]]), rho=RHO)
    assert rev[0, 2] == pytest.approx(fwd[0, 2], rel=1e-3)
    assert rev[0, 0] == pytest.approx(-fwd[0, 0], rel=1e-3, abs=1e-6)


def test_strip_force_is_continuous_through_180_degrees():
    m = build_aero(one_body(wing(span=1.0)))
    v = 5.0
    angles = np.linspace(-np.pi, np.pi, 4001)
    fz = []
    for a in angles:
        # air at angle a to the chord (chord points aft, -x): vehicle velocity reversed
        bv = np.array([[v * np.cos(a), 0.0, v * np.sin(a), 0, 0, 0]])
        fz.append(m.wrenches(bv, rho=RHO)[0, :3])
    fz = np.array(fz)
    assert np.max(np.abs(np.diff(fz, axis=0))) < 0.02 * np.max(np.abs(fz))
    assert fz[0] == pytest.approx(fz[-1], abs=1e-9)
    # against the section curves directly (a second evaluation path)
    c = section_coefficients(angles, lift_slope=helmbold_slope(20.0), cd0=0.02,
                             k_drag=1 / (np.pi * 0.9 * 20.0))
    q_s = 0.5 * RHO * v**2 * 0.1
    drag_dir = -np.stack([np.cos(angles), np.zeros_like(angles), np.sin(angles)], 1)
    lift_dir = np.stack([np.sin(angles), np.zeros_like(angles), -np.cos(angles)], 1)
    expect = q_s * (c.lift[:, None] * lift_dir + c.drag[:, None] * drag_dir)
    assert fz == pytest.approx(expect, abs=1e-9)


def _symmetric_state(veh, s, u=4.0, w=0.5, q=0.7):
    th = np.zeros(veh.n_joints)
    thd = np.zeros(veh.n_joints)
    ang, rate, _ = veh.stroke.derivatives(s)
    for role in ("wing_right", "wing_left"):
        th[veh.joint_index(role)] = ang
        thd[veh.joint_index(role)] = rate
    th[veh.joint_index("tail_pitch")] = 0.1
    v6 = np.array([u, 0.0, w, 0.0, q, 0.0])
    return th, thd, v6


def test_mirror_symmetric_flight_has_no_lateral_loads(veh):
    m = build_aero(veh)
    for s in np.linspace(0, 1, 13):
        th, thd, v6 = _symmetric_state(veh, s)
        bv = body_velocities(veh, th, thd, v6)
        wr = m.wrenches(bv, rho=RHO, phase=s)
        F, M = to_fuselage(veh, th, wr)
        scale = np.abs(F).max() + 1e-3
        assert abs(F[1]) < 1e-12 * scale + 1e-12
        assert abs(M[0]) < 1e-12 * scale + 1e-12 and abs(M[2]) < 1e-12 * scale + 1e-12


def test_power_consistency(veh):
    # a^T v (generalized forces from J^T [F; M]) equals sum_strips F.v_point + M.omega
    m = build_aero(veh)
    rng = np.random.default_rng(1)
    for _ in range(5):
        th = rng.uniform(-0.5, 0.5, veh.n_joints)
        thd = rng.uniform(-20, 20, veh.n_joints)
        v6 = rng.normal(0, 3, 6)
        v_gen = np.concatenate([v6, thd])
        bv = body_velocities(veh, th, thd, v6)
        R, _ = poses(veh, th)
        wind_b = wind_in_bodies_k(R, np.eye(3), np.array([1.0, -2.0, 0.5]))
        loads = m.loads(bv, rho=RHO, wind_b=wind_b, phase=0.3)
        J = jacobians(veh, th)
        a = np.einsum("bij,bi->j", J, loads.wrenches)
        # strip by strip, with each point's (ground) velocity
        t = m.tables
        p_strips = 0.0
        for k in range(t.s_tab.shape[0]):
            b = t.s_body[k]
            r = t.s_tab[k, :3]
            v_pt = bv[b, :3] + np.cross(bv[b, 3:], r)
            p_strips += loads.strip_force[k] @ v_pt + loads.strip_moment[k] @ bv[b, 3:]
        # the tail plate: its wrench about the tail origin with the tail's velocities
        assert m.kinds[2] == "flat_plate"
        p_strips += loads.surface_wrenches[2] @ bv[t.p_body[0]]
        assert a @ v_gen == pytest.approx(p_strips, rel=1e-10, abs=1e-10)


def test_power_consistency_with_multibody_kernels(veh):
    kernels = pytest.importorskip("ornithopter.multibody.kernels")
    sys = orn.MultibodySystem(veh)
    m = build_aero(veh)
    rng = np.random.default_rng(2)
    th = rng.uniform(-0.5, 0.5, veh.n_joints)
    v = rng.normal(0, 2, 6 + veh.n_joints)
    bv = kernels.body_velocities_k(sys.tree, th, v)
    assert bv == pytest.approx(body_velocities(veh, th, v[6:], v[:6]), abs=1e-12)
    wr = m.wrenches(bv, rho=RHO, phase=0.1)
    a = kernels.generalized_force_k(sys.tree, th, wr)
    assert a @ v == pytest.approx(np.sum(wr * bv), rel=1e-12)


def test_flapping_forward_flight_gives_net_thrust(veh):
    m = build_aero(veh, surfaces=["wing_right", "wing_left"])
    for speed in (3.0, 5.0):
        n = 120
        fx = 0.0
        for s in np.arange(n) / n:
            th, thd, v6 = _symmetric_state(veh, s, u=speed, w=0.0, q=0.0)
            bv = body_velocities(veh, th, thd, v6)
            F, _ = to_fuselage(veh, th, m.wrenches(bv, rho=RHO, phase=s))
            fx += F[0] / n
        assert fx > 0.05  # [N] cycle-mean thrust of the wings alone
    # gliding (no flapping) the same wings only make drag
    th, thd, v6 = _symmetric_state(veh, 0.25, u=4.0, w=0.0, q=0.0)
    bv = body_velocities(veh, th, 0 * thd, v6)
    F, _ = to_fuselage(veh, th, m.wrenches(bv, rho=RHO, phase=0.0))
    assert F[0] < 0


def test_tail_flat_plate_closed_form(veh):
    m = build_aero(veh, surfaces=["tail"])
    u, w, q = 5.0, 0.3, 2.0
    th = np.zeros(veh.n_joints)
    bv = body_velocities(veh, th, np.zeros(veh.n_joints), np.array([u, 0, w, 0, q, 0]))
    loads = m.loads(bv, rho=RHO)
    # tail centroid 0.10 m behind the hinge: w_local = w - q x_c (x_c < 0, fuselage axes)
    _, o = poses(veh, th)
    x_c = o[veh.body_index("tail")][0] - 0.10
    z_c = o[veh.body_index("tail")][2]
    wl = w - q * x_c  # omega x r = (q z_c, 0, -q x_c)
    u = u + q * z_c
    assert loads.plate_alpha[0] == pytest.approx(math.atan2(wl, u), abs=1e-12)
    assert loads.plate_beta[0] == pytest.approx(0.0, abs=1e-12)
    V = math.hypot(u, wl)
    sn = wl / V
    cn = 1.5708 * sn * math.sqrt(1 - sn**2) + 1.17 * sn * abs(sn)
    qs = 0.5 * RHO * V**2 * 0.04
    fz = -qs * cn - qs * 0.02 * wl / V
    assert loads.surface_wrenches[0, 2] == pytest.approx(fz, rel=1e-9)
    # broadside: the whole cross-flow coefficient plus friction
    bv2 = body_velocities(veh, th, np.zeros(veh.n_joints), np.array([0, 0, 3.0, 0, 0, 0]))
    f = m.loads(bv2, rho=RHO).surface_wrenches[0, :3]
    assert f == pytest.approx([0, 0, -0.5 * RHO * 9 * 0.04 * (1.17 + 0.02)], abs=1e-12)


def test_regression_models_match_direct_polynomial(veh):
    m = build_aero(veh, surfaces=["wings_lumped", "tail_poly"])
    th = np.zeros(veh.n_joints)
    u, w, q = 4.0, 0.6, 1.5
    bv = body_velocities(veh, th, np.zeros(veh.n_joints), np.array([u, 0.2, w, 0.1, q, -0.2]))
    wa, wr = 0.3, -4.0
    loads = m.loads(bv, rho=RHO, wing_angle=wa, wing_rate=wr)
    # lumped wing model at the fuselage origin, dimensional rates (vehicle file numbers)
    V = np.linalg.norm([u, 0.2, w])
    qs = 0.5 * RHO * V**2 * 0.30
    cz = -0.92 - 1.88 * q - 0.5 * wa
    cx = 0.10 - 0.004 * wr
    cm = 0.0 - 0.10 * q + 0.05 * wa
    assert loads.surface_wrenches[0] == pytest.approx([qs * cx, 0, qs * cz, 0,
                                                       qs * 0.29 * cm, 0], rel=1e-12, abs=1e-12)
    assert set(REGRESSORS) >= {"alpha", "beta", "V", "q", "wing_angle", "wing_rate"}


def test_added_mass_of_a_heaving_plate():
    m = build_aero(one_body(wing(span=0.8, chord=0.2, added_mass=True)))
    ma = m.added_mass(rho=RHO)[0]
    assert ma == pytest.approx(ma.T)
    assert np.linalg.eigvalsh(ma).min() > -1e-15
    acc = np.array([0, 0, 3.0, 0, 0, 0])  # plate accelerating downwards
    force = -ma @ acc
    assert force[2] == pytest.approx(-RHO * np.pi * 0.2**2 / 4 * 0.8 * 3.0, rel=1e-12)
    # acting at mid-chord (x = -0.1): pitching moment x F_z... M_y = z F_x - x F_z
    assert force[4] == pytest.approx(0.1 * force[2], rel=1e-12)
    # without the flag: none
    assert np.all(build_aero(one_body(wing())).added_mass(rho=RHO) == 0)


def test_twist_changes_the_angle_of_attack_by_eta_times_twist():
    m = build_aero(one_body(wing(twist_mean=0.1, twist_amplitude=0.2, twist_phase=0.0)))
    bv = np.array([[5.0, 0, 0, 0, 0, 0]])
    for phase in (0.0, 0.25, 0.5):
        al = m.loads(bv, rho=RHO, phase=phase).strip_alpha
        eta = (np.arange(8) + 0.5) / 8
        assert al == pytest.approx(eta * (0.1 + 0.2 * np.cos(2 * np.pi * phase)), abs=1e-12)


@pytest.mark.parametrize("params, field", [
    (dict(chord_root=-0.1), "surfaces[0].chord_root"),
    (dict(n_strips=4), "surfaces[0].n_strips"),
    (dict(chord_tpi=0.1), "surfaces[0].chord_tpi"),
    (dict(tip=[0, 0]), "surfaces[0].tip"),
    (dict(stall_width=0.5), "surfaces[0].stall_width"),
])
def test_validation_names_file_and_field(params, field):
    s = wing(**params)
    with pytest.raises(VehicleError) as err:
        validate_surfaces(one_body(s))
    assert err.value.file == "test.toml" and err.value.field == field
    with pytest.raises(VehicleError):
        build_aero(one_body(Surface("x", 0, "rubber_wing", {})))
    bad = Surface("r", 0, "regression", dict(reference_area=1.0, reference_length=1.0,
                                             rate_scaling="dimensional",
                                             coefficients={"CZ": {"alfa": 1.0}}))
    with pytest.raises(VehicleError, match="alfa"):
        build_aero(one_body(bad))


def test_default_vehicle_surfaces_validate(veh):
    validate_surfaces(veh)
    m = build_aero(veh)
    assert m.surfaces == ("wing_right", "wing_left", "tail")
    assert m.tables.s_tab.shape[0] == 16
    total = m.tables.s_tab[:, 18] @ m.tables.s_tab[:, 19]
    assert total == pytest.approx(0.30, rel=0.03)  # wing area [trans]


def test_added_mass_generalized_terms_against_finite_differences():
    import dataclasses

    from ornithopter.aero.strip import added_mass_terms_k
    veh0 = orn.load_vehicle()
    surfs = tuple(dataclasses.replace(s, params={**s.params, "added_mass": True})
                  if s.kind == "strip_wing" else s for s in veh0.surfaces)
    veh = dataclasses.replace(veh0, surfaces=surfs)
    ma = build_aero(veh).added_mass(rho=RHO)
    rng = np.random.default_rng(4)
    th = rng.uniform(-0.4, 0.4, veh.n_joints)
    v = rng.normal(0, 2, 6 + veh.n_joints)
    J = jacobians(veh, th)
    h = 1e-6
    dJ = np.stack([(jacobians(veh, th + h * e) - jacobians(veh, th - h * e)) / (2 * h)
                   for e in np.eye(veh.n_joints)], axis=1)
    m_add, b_add = added_mass_terms_k(ma, J, dJ, v)
    assert m_add == pytest.approx(m_add.T, abs=1e-15)
    assert np.linalg.eigvalsh(m_add).min() > -1e-12
    # b_add = sum_b J_b^T M_a,b (d/dt J_b) v, d/dt J_b along theta_dot by central differences
    Jdot = (jacobians(veh, th + h * v[6:]) - jacobians(veh, th - h * v[6:])) / (2 * h)
    expect = np.einsum("bki,bkl,blj,j->i", J, ma, Jdot, v)
    assert b_add == pytest.approx(expect, rel=1e-6, abs=1e-9)
    # kinetic energy of the entrained fluid: 1/2 v^T M_add v = 1/2 sum_b y_b^T M_a,b y_b
    y = np.einsum("bij,j->bi", J, v)
    assert v @ m_add @ v == pytest.approx(np.einsum("bi,bij,bj->", y, ma, y), rel=1e-12)


def test_galilean_invariance_of_wind(veh):
    # a vehicle moving through still air feels what a vehicle held in the opposite wind does
    m = build_aero(veh)
    th = np.array([0.3, 0.3, 0.05, -0.1])[: veh.n_joints]
    thd = np.array([-9.0, -9.0, 0.0, 0.0])[: veh.n_joints]
    v6 = np.array([4.0, 0.3, 0.5, 0.0, 0.0, 0.0])
    moving = m.wrenches(body_velocities(veh, th, thd, v6), rho=RHO, phase=0.2)
    R, _ = poses(veh, th)
    from .kin import rot
    c_nb = rot([0.2, 1.0, -0.3], 0.7)  # any attitude: the wind is given in NED
    wind_b = wind_in_bodies_k(R, c_nb, -c_nb @ v6[:3])
    held = m.wrenches(body_velocities(veh, th, thd, np.zeros(6)), rho=RHO, phase=0.2,
                      wind_b=wind_b)
    assert held == pytest.approx(moving, rel=1e-12, abs=1e-12)
