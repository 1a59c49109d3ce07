"""The embedded default vehicle meets the book's figures (SPEC.md section 2).

The targets are recomputed here from the loaded vehicle, with the library's multibody mass
properties and with an independent forward-kinematics sum written in this test, not taken
from the calibration script.
"""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import numpy as np
import pytest

import ornithopter as orn

ROOT = Path(__file__).resolve().parents[2]
TOML = ROOT / "src" / "ornithopter" / "vehicle" / "data" / "slowhawk2.toml"
N = 120  # stroke samples (even, so a cosine stroke's extremes are included)


@pytest.fixture(scope="module")
def veh():
    return orn.load_vehicle()


def _rot(axis, angle):
    """Rodrigues' formula (independent of ornithopter.rotations)."""
    n = np.asarray(axis) / np.linalg.norm(axis)
    K = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def composite(veh, theta):
    """Composite mass, CoM and inertia about it (fuselage axes) by direct summation."""
    R, o = [np.eye(3)], [np.zeros(3)]
    for i, b in enumerate(veh.bodies[1:]):
        j = b.joint
        Rp, op = R[b.parent], o[b.parent]
        R.append(Rp @ _rot(j.axis, theta[i]) @ j.rotation)
        o.append(op + Rp @ j.origin)
    m = np.array([b.mass for b in veh.bodies])
    x = np.array([o[i] + R[i] @ b.com for i, b in enumerate(veh.bodies)])
    c = m @ x / m.sum()
    inertia = np.zeros((3, 3))
    for i, b in enumerate(veh.bodies):
        d = x[i] - c
        inertia += R[i] @ b.inertia @ R[i].T + m[i] * (d @ d * np.eye(3) - np.outer(d, d))
    return m.sum(), c, inertia


def theta_at(veh, wing_angle):
    theta = np.zeros(veh.n_joints)
    theta[veh.joint_index("wing_right")] = wing_angle
    theta[veh.joint_index("wing_left")] = wing_angle
    return theta


@pytest.fixture(scope="module")
def stroke(veh):
    """CoM (N, 3) and inertia diagonals (N, 3) over one stroke, both derivations."""
    system = orn.MultibodySystem(veh)
    phases = np.arange(N) / N
    com, diag = [], []
    for s in phases:
        theta = theta_at(veh, veh.stroke.angle(s))
        p = np.concatenate([np.zeros(3), [1.0, 0, 0, 0], theta])
        mp = system.mass_properties(p)
        m, c, inertia = composite(veh, theta)
        # the two derivations agree
        np.testing.assert_allclose(mp.mass, m, rtol=1e-14)
        np.testing.assert_allclose(mp.com, c, atol=1e-14)
        np.testing.assert_allclose(mp.inertia, inertia, atol=1e-15)
        com.append(c)
        diag.append(np.diag(inertia))
    return np.array(com), np.array(diag)


def test_com_excursion_is_book_figure(stroke):
    com, _ = stroke
    excursion = np.linalg.norm(com[:, None] - com[None], axis=-1).max()
    assert 0.03 * 0.8 <= excursion <= 0.03 * 1.2, excursion


def test_inertia_change_is_book_figure(stroke):
    _, diag = stroke
    change = ((diag.max(0) - diag.min(0)) / diag.min(0)).max()
    assert 0.536 * 0.8 <= change <= 0.536 * 1.2, change


def test_reference_point_is_com_at_mean_stroke(veh):
    m, c, _ = composite(veh, theta_at(veh, veh.stroke.mean))
    np.testing.assert_allclose(c, 0.0, atol=1e-6)
    np.testing.assert_allclose(m, 0.45, rtol=1e-9)
    # the reference point in the file is that origin
    np.testing.assert_array_equal(veh.reference.get("point", (0, 0, 0)), [0, 0, 0])


def test_book_and_transcription_figures(veh):
    assert veh.total_mass == pytest.approx(0.45, rel=1e-9)
    ref = veh.reference
    assert ref["span"] == 1.22 and ref["area"] == 0.30 and ref["tail_area"] == 0.04
    assert ref["tail_span"] * ref["tail_chord"] == pytest.approx(ref["tail_area"])
    assert 3.0 <= veh.stroke.frequency <= 6.0


def test_symmetric_and_plausible(veh):
    b = {x.name: x for x in veh.bodies}
    right, left = b["wing_right"], b["wing_left"]
    M = np.diag([1.0, -1.0, 1.0])
    assert right.mass == left.mass
    np.testing.assert_allclose(left.com, M @ right.com, atol=1e-15)
    np.testing.assert_allclose(left.inertia, M @ right.inertia @ M, atol=1e-15)
    np.testing.assert_allclose(left.joint.origin, M @ right.joint.origin, atol=1e-15)
    # wing: the span is tip to tip, so the wing reaches span/2 - |hinge y| from its hinge;
    # a mass inside that reach has principal moments below m * reach^2, and a tapered
    # wing with spars has its CoM between 30 % and 50 % of the reach
    reach = veh.reference["span"] / 2 - abs(right.joint.origin[1])
    assert np.linalg.eigvalsh(right.inertia).max() < right.mass * reach**2
    assert 0.3 * reach < right.com[1] < 0.5 * reach
    assert 0.015 <= right.mass <= 0.045  # carbon spars + sail, Slow-Hawk class
    assert b["fuselage"].mass > 0.5 * veh.total_mass
    # the tail plate: its CoM is on the plate, its inertia within the plate's reach
    tail = b["tail"]
    assert -veh.reference["tail_chord"] <= tail.com[0] <= 0
    assert np.linalg.eigvalsh(tail.inertia).max() < tail.mass * veh.reference["tail_chord"]**2
    # the stroke stays within the wing joints' limits
    lo, hi = right.joint.limits
    s = np.linspace(0, 1, 101)
    assert lo < veh.stroke.angle(s).min() and veh.stroke.angle(s).max() < hi


def test_strip_wing_surfaces_span_the_book_span(veh):
    """When the aero surfaces are present, their tips are the 1.22 m span and areas match."""
    wings = [s for s in veh.surfaces if s.kind == "strip_wing"]
    if not wings:
        pytest.skip("no strip-wing surfaces in the default vehicle yet")
    tips_y = []
    area = 0.0
    for s in wings:
        j = veh.bodies[s.body].joint
        tip = np.asarray(s.params["tip"], float)
        root = np.asarray(s.params["root"], float)
        tips_y.append(abs(j.origin[1] + tip[1]))
        area += 0.5 * (s.params["chord_root"] + s.params["chord_tip"]) * abs(tip[1] - root[1])
        # the wing's mass (spars + sail) lies on its planform: the CoM is inside it
        com = veh.bodies[s.body].com
        f = (com[1] - root[1]) / (tip[1] - root[1])
        assert 0.0 < f < 1.0
        le = root[0] + f * (tip[0] - root[0])
        chord = s.params["chord_root"] + f * (s.params["chord_tip"] - s.params["chord_root"])
        assert le - chord <= com[0] <= le + 0.02  # + the hinge fitting ahead of the spar
    assert sum(tips_y) == pytest.approx(veh.reference["span"], rel=0.02)
    assert area == pytest.approx(veh.reference["area"], rel=0.05)


def test_every_number_has_provenance():
    """Each numeric key line of the file carries a [book]/[trans]/[est]/[cal] tag."""
    tags = ("[book]", "[trans]", "[est", "[cal]")
    section = None
    for line in TOML.read_text(encoding="utf-8").splitlines():
        if line.startswith("["):
            section = line.strip()
            continue
        if section and section.strip("[]").split(".")[0] in ("surfaces", "actuators",
                                                             "sensors"):
            continue  # owned by other issues
        m = re.match(r"^\s*([A-Za-z_]+)\s*=\s*([-\[0-9].*)$", line)
        if m and m.group(1) not in ("schema_version", "harmonics"):
            assert any(t in line for t in tags), line


def _load_script():
    spec = importlib.util.spec_from_file_location(
        "calibrate_default_vehicle", ROOT / "scripts" / "calibrate_default_vehicle.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # dataclasses look their module up
    spec.loader.exec_module(sys.modules[spec.name])
    return sys.modules[spec.name]


def test_calibration_rewrite_keeps_other_sections():
    cal = _load_script()
    text = TOML.read_text(encoding="utf-8")
    extra = ('\n[[surfaces]]  # someone else\'s\nname = "w"\nkind = "strip_wing"\n'
             'body = "wing_right"\nmass = 3.0  # [cal] not ours: must stay\n')
    values = {
        "stroke.amplitude": 0.5, "stroke.mean": 0.2,
        **{f"bodies[{i}].{k}": v for i in (0, 1, 2, 4) for k, v in
           (("mass", 0.01), ("com", [0.0, 0.0, 0.0]), ("inertia", np.eye(3).tolist()))},
        **{f"bodies[{i}].joint.origin": [0.0, 0.0, 0.0] for i in (1, 2, 3)},
    }
    out = cal.rewrite_toml(text + extra, values)
    assert out.endswith(extra)
    old, new = (text + extra).splitlines(), out.splitlines()
    assert len(old) == len(new)
    for a, b in zip(old, new):
        if a != b:  # only [cal] lines change, and their comments stay
            assert "[cal]" in a and a.split("#", 1)[1] == b.split("#", 1)[1]
    assert "amplitude = 0.5" in out
    with pytest.raises(ValueError, match="no value"):
        cal.rewrite_toml(text, {k: v for k, v in values.items() if k != "stroke.mean"})
    with pytest.raises(ValueError, match="no \\[cal\\]-tagged line"):
        cal.rewrite_toml(text, {**values, "stroke.frequency": 5.0})


def test_calibration_elements_closed_forms():
    """The script's rigid-body elements against textbook cases."""
    cal = _load_script()
    # a thin rod (radius -> 0) along y of length L: I = m L^2 / 12 about x and z
    e = cal.rod(2.0, (0, 0, 0), (0, 3.0, 0), 0.0)
    np.testing.assert_allclose(np.diag(e.inertia), [1.5, 0.0, 1.5])
    # a square plate split into two triangles: I = m a^2 / 12 in-plane, m a^2 / 6 normal
    a, rho = 0.2, 5.0
    c = [(0, 0, 0), (a, 0, 0), (a, a, 0), (0, a, 0)]
    plate = cal.combine([cal.plate_triangle(rho, [c[0], c[1], c[2]]),
                         cal.plate_triangle(rho, [c[0], c[2], c[3]])])
    m = rho * a * a
    np.testing.assert_allclose(plate.com, [a / 2, a / 2, 0], atol=1e-15)
    np.testing.assert_allclose(plate.inertia, np.diag([m * a * a / 12, m * a * a / 12,
                                                       m * a * a / 6]), atol=1e-15)
    # parallel axis: two point-like boxes at +-d: I = 2 m d^2 about the normal axes
    pts = cal.combine([cal.box(1.0, (0, -1, 0), (0, 0, 0)), cal.box(1.0, (0, 1, 0), (0, 0, 0))])
    np.testing.assert_allclose(np.diag(pts.inertia), [2.0, 0.0, 2.0])


def test_library_analysis_matches_this_test(veh, stroke):
    from ornithopter.vehicle.analysis import stroke_mass_variation

    com, diag = stroke
    var = stroke_mass_variation(veh, orn.MultibodySystem(veh).mass_properties, n_phase=N)
    np.testing.assert_allclose(var.com, com, atol=1e-14)
    np.testing.assert_allclose(var.inertia_diagonal, diag, atol=1e-15)


def test_calibration_script_meets_targets_from_the_file():
    """The script run on the file meets the targets and agrees with the file to rounding."""
    cal = _load_script()
    text = TOML.read_text(encoding="utf-8")
    result = cal.calibrate(text, flight=False)  # the mass stage (flight: test_flight_calibration)
    assert np.abs(cal.residuals(result.variation)).max() < 1e-3
    assert result.vehicle.total_mass == pytest.approx(0.45, rel=1e-9)
    np.testing.assert_allclose(result.com_at_mean_stroke, 0.0, atol=1e-6)
    committed = orn.load_vehicle()
    for a, b in zip(result.vehicle.bodies, committed.bodies):
        np.testing.assert_allclose(a.mass, b.mass, rtol=1e-5)
        np.testing.assert_allclose(a.inertia, b.inertia, rtol=1e-4, atol=1e-10)
    assert result.vehicle.stroke.amplitude == pytest.approx(committed.stroke.amplitude, rel=1e-4)
