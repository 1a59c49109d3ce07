"""Tests of ornithopter.rotations: closed forms, property tests and scipy as a peer."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from ornithopter import rotations as R
from ornithopter.errors import ModelError

# per-test settings (a profile would leak into other modules' hypothesis tests)
SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
quats = arrays(float, (4,), elements=finite).filter(lambda q: np.linalg.norm(q) > 1e-3)
vecs = arrays(float, (3,), elements=st.floats(-10, 10, allow_nan=False))
angles_pi = st.floats(-np.pi, np.pi, allow_nan=False)
eulers = st.tuples(st.floats(-3.1, 3.1), st.floats(-1.55, 1.55), st.floats(-3.1, 3.1)).map(
    np.array)


def design_formula(q):
    """DESIGN.md's R(q), typed in literally (independent of the module)."""
    q0, q1, q2, q3 = np.asarray(q) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (q2**2 + q3**2), 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)],
        [2 * (q1 * q2 + q0 * q3), 1 - 2 * (q1**2 + q3**2), 2 * (q2 * q3 - q0 * q1)],
        [2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1**2 + q2**2)],
    ])


def same_attitude(p, q, atol=1e-12):
    p = np.asarray(p) / np.linalg.norm(p, axis=-1, keepdims=True)
    q = np.asarray(q) / np.linalg.norm(q, axis=-1, keepdims=True)
    d = np.minimum(np.abs(p - q).max(axis=-1), np.abs(p + q).max(axis=-1))
    return np.all(d < atol)


# ------------------------------------------------------------------ closed forms, examples
def test_design_example_nose_up_30deg():
    th = np.radians(30.0)
    q = R.euler_to_quat([0.0, th, 0.0])
    np.testing.assert_allclose(q, [np.cos(th / 2), 0, np.sin(th / 2), 0], atol=1e-15)
    # nose up: the body x axis points forward and up (negative down component in NED)
    nose = R.quat_rotate(q, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(nose, [np.cos(th), 0.0, -np.sin(th)], atol=1e-15)
    np.testing.assert_allclose(R.quat_to_euler(q), [0.0, th, 0.0], atol=1e-15)


@SETTINGS
@given(quats)
def test_dcm_is_design_formula(q):
    np.testing.assert_allclose(R.quat_to_dcm(q), design_formula(q), atol=1e-14)


@SETTINGS
@given(quats)
def test_dcm_matches_scipy_peer(q):
    qs = np.array([q[1], q[2], q[3], q[0]])
    np.testing.assert_allclose(R.quat_to_dcm(q), Rotation.from_quat(qs).as_matrix(), atol=1e-13)


@SETTINGS
@given(eulers)
def test_euler_matches_scipy_peer(e):
    phi, th, psi = e
    ref = Rotation.from_euler("ZYX", [psi, th, phi]).as_matrix()
    np.testing.assert_allclose(R.euler_to_dcm(e), ref, atol=1e-13)
    np.testing.assert_allclose(R.quat_to_dcm(R.euler_to_quat(e)), ref, atol=1e-13)


@SETTINGS
@given(quats, vecs)
def test_rotate_is_sandwich_product_and_dcm(q, v):
    qn = q / np.linalg.norm(q)
    sandwich = R.quat_multiply(R.quat_multiply(qn, np.r_[0.0, v]), R.quat_conjugate(qn))
    out = R.quat_rotate(q, v)
    np.testing.assert_allclose(sandwich[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(out, sandwich[1:], atol=1e-12)
    np.testing.assert_allclose(out, design_formula(q) @ v, atol=1e-12)


def test_elementary_rotations():
    a = 0.7
    # 3-2-1 single-axis rotations against hand-written matrices
    c, s = np.cos(a), np.sin(a)
    np.testing.assert_allclose(R.euler_to_dcm([a, 0, 0]), [[1, 0, 0], [0, c, -s], [0, s, c]],
                               atol=1e-15)
    np.testing.assert_allclose(R.euler_to_dcm([0, a, 0]), [[c, 0, s], [0, 1, 0], [-s, 0, c]],
                               atol=1e-15)
    np.testing.assert_allclose(R.euler_to_dcm([0, 0, a]), [[c, -s, 0], [s, c, 0], [0, 0, 1]],
                               atol=1e-15)
    # quaternion of an axis-angle, closed form
    np.testing.assert_allclose(R.quat_from_axis_angle([0, 0, 2.0], a),
                               [np.cos(a / 2), 0, 0, np.sin(a / 2)], atol=1e-15)


# ------------------------------------------------------------------ round trips
@SETTINGS
@given(quats)
def test_quat_dcm_quat_round_trip(q):
    q2 = R.dcm_to_quat(R.quat_to_dcm(q))
    assert same_attitude(q, q2, atol=1e-12)
    assert q2[0] >= 0.0
    np.testing.assert_allclose(np.linalg.norm(q2), 1.0, atol=1e-14)


def test_dcm_to_quat_half_turns():
    # 180-degree rotations: q0 = 0, where the naive trace formula divides by zero
    for axis in ([1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -2, 3]):
        n = np.asarray(axis, float) / np.linalg.norm(axis)
        C = 2.0 * np.outer(n, n) - np.eye(3)  # Rodrigues at pi
        q = R.dcm_to_quat(C)
        np.testing.assert_allclose(abs(q[0]), 0.0, atol=1e-15)
        assert same_attitude(q, np.r_[0.0, n])


@SETTINGS
@given(eulers)
def test_euler_quat_euler_round_trip(e):
    np.testing.assert_allclose(R.quat_to_euler(R.euler_to_quat(e)), e, atol=1e-10)
    np.testing.assert_allclose(R.dcm_to_euler(R.euler_to_dcm(e)), e, atol=1e-10)


@SETTINGS
@given(st.floats(-3.1, 3.1), st.sampled_from([1.0, -1.0]),
       st.floats(0.0, 1e-3) | st.sampled_from([0.0, 1e-12, 1e-9, 1e-8, 1e-6]),
       st.floats(-3.1, 3.1))
def test_near_gimbal_lock(phi, sign, delta, psi):
    """theta -> +-pi/2: theta stays accurate and the angles reproduce the attitude."""
    th = sign * (np.pi / 2 - delta)
    e = np.array([phi, th, psi])
    q = R.euler_to_quat(e)
    for out in (R.quat_to_euler(q), R.dcm_to_euler(R.quat_to_dcm(q))):
        assert abs(out[1] - th) < 1e-12
        np.testing.assert_allclose(R.euler_to_dcm(out), R.euler_to_dcm(e), atol=1e-13)
        assert same_attitude(R.euler_to_quat(out), q, atol=1e-13)


def test_exact_gimbal_lock_convention():
    # at theta = pi/2 only phi - psi is defined; the module returns phi = 0
    out = R.quat_to_euler(R.euler_to_quat([0.4, np.pi / 2, 0.1]))
    np.testing.assert_allclose(out, [0.0, np.pi / 2, 0.1 - 0.4], atol=1e-7)
    out = R.quat_to_euler(R.euler_to_quat([0.4, -np.pi / 2, 0.1]))
    np.testing.assert_allclose(out, [0.0, -np.pi / 2, 0.1 + 0.4], atol=1e-7)


@SETTINGS
@given(vecs)
def test_rotvec_round_trip_and_axis_angle(rv):
    a = np.linalg.norm(rv)
    q = R.quat_from_rotvec(rv)
    back = R.quat_to_rotvec(q)
    if a < np.pi - 1e-9:
        # a wrap-free vector comes back exactly
        a_mod = a
        np.testing.assert_allclose(back, rv, atol=1e-10)
    else:
        a_mod = np.linalg.norm(back)
        assert a_mod <= np.pi + 1e-12
        assert same_attitude(R.quat_from_rotvec(back), q, atol=1e-10)
    if a > 1e-9:
        assert same_attitude(q, R.quat_from_axis_angle(rv, a), atol=1e-12)
    np.testing.assert_allclose(R.quat_angle([1, 0, 0, 0], q), a_mod if a_mod <= np.pi else 0,
                               atol=1e-9)


def test_rotvec_small_angles_series():
    rv = np.array([3e-9, -1e-9, 2e-9])
    q = R.quat_from_rotvec(rv)
    np.testing.assert_allclose(q, [1.0, *(rv / 2)], rtol=1e-15, atol=1e-24)
    np.testing.assert_allclose(R.quat_to_rotvec(q), rv, rtol=1e-12)
    # compared with scipy's exponential map
    rv = np.array([1e-7, 2e-7, -3e-7])
    qs = Rotation.from_rotvec(rv).as_quat()
    np.testing.assert_allclose(R.quat_from_rotvec(rv), [qs[3], *qs[:3]], rtol=1e-14)


# ------------------------------------------------------------------ algebraic properties
@SETTINGS
@given(quats)
def test_q_equals_minus_q(q):
    np.testing.assert_allclose(R.quat_to_dcm(q), R.quat_to_dcm(-q), atol=1e-15)
    np.testing.assert_allclose(R.quat_to_euler(q), R.quat_to_euler(-q), atol=1e-12)
    np.testing.assert_allclose(R.quat_normalize(q), R.quat_normalize(-q), atol=1e-15)
    assert R.quat_angle(q, -q) < 1e-7
    np.testing.assert_allclose(R.quat_to_rotvec(q), R.quat_to_rotvec(-q), atol=1e-12)


@SETTINGS
@given(quats)
def test_orthonormal_proper(q):
    C = R.quat_to_dcm(q)
    np.testing.assert_allclose(C.T @ C, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(C), 1.0, atol=1e-14)


@SETTINGS
@given(quats, quats)
def test_composition_is_dcm_product(p, q):
    pq = R.quat_multiply(p / np.linalg.norm(p), q / np.linalg.norm(q))
    np.testing.assert_allclose(R.quat_to_dcm(pq), R.quat_to_dcm(p) @ R.quat_to_dcm(q),
                               atol=1e-13)


@SETTINGS
@given(quats, quats)
def test_quat_angle_matches_dcm_angle(p, q):
    Cp, Cq = R.quat_to_dcm(p), R.quat_to_dcm(q)
    rel = Rotation.from_matrix(Cp.T @ Cq).magnitude()
    np.testing.assert_allclose(R.quat_angle(p, q), rel, atol=1e-7)


def test_quat_angle_small():
    q = R.quat_from_rotvec([1e-10, 0, 0])
    np.testing.assert_allclose(R.quat_angle([1, 0, 0, 0], q), 1e-10, rtol=1e-6)


@SETTINGS
@given(vecs, vecs)
def test_skew_is_cross(v, w):
    np.testing.assert_allclose(R.skew(v) @ w, np.cross(v, w), atol=1e-12)
    np.testing.assert_allclose(R.skew(v), -R.skew(v).T)


@SETTINGS
@given(quats, vecs)
def test_quat_derivative_gives_dcm_rate(q, w):
    """d/dt R(q) = R(q) skew(omega_b) (Poisson), checked by central differences."""
    q = q / np.linalg.norm(q)
    h = 1e-6
    qd = R.quat_derivative(q, w)
    Cdot = (R.quat_to_dcm(q + h * qd) - R.quat_to_dcm(q - h * qd)) / (2 * h)
    np.testing.assert_allclose(Cdot, R.quat_to_dcm(q) @ R.skew(w), atol=1e-6)
    # the norm is preserved: q . q_dot = 0
    np.testing.assert_allclose(q @ qd, 0.0, atol=1e-12)


def test_quat_derivative_integrates_to_exp_map():
    """Constant body rate: q(t) = q0 (x) exp(omega t) (closed form), RK4 to 1e-10."""
    q0 = R.euler_to_quat([0.3, -0.2, 1.0])
    w = np.array([0.5, -1.0, 2.0])
    t_end, n = 1.0, 400
    dt = t_end / n
    q = q0.copy()
    for _ in range(n):
        k1 = R.quat_derivative(q, w)
        k2 = R.quat_derivative(q + 0.5 * dt * k1, w)
        k3 = R.quat_derivative(q + 0.5 * dt * k2, w)
        k4 = R.quat_derivative(q + dt * k3, w)
        q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    exact = R.quat_multiply(q0, R.quat_from_rotvec(w * t_end))
    assert same_attitude(q, exact, atol=1e-10)


# ------------------------------------------------------------------ batching, validation
def test_batched_shapes_and_broadcasting():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 7, 4))
    v = rng.normal(size=(7, 3))
    C = R.quat_to_dcm(q)
    assert C.shape == (5, 7, 3, 3)
    np.testing.assert_allclose(R.quat_rotate(q, v), np.einsum("...ij,...j->...i", C, v),
                               atol=1e-12)
    assert R.dcm_to_quat(C).shape == (5, 7, 4)
    assert R.quat_to_euler(q).shape == (5, 7, 3)
    assert R.dcm_to_euler(C).shape == (5, 7, 3)
    assert R.euler_to_quat(R.quat_to_euler(q)).shape == (5, 7, 4)
    assert R.quat_multiply(q, q[0]).shape == (5, 7, 4)
    assert R.quat_angle(q, q[0, 0]).shape == (5, 7)
    assert R.skew(v).shape == (7, 3, 3)
    assert R.quat_from_axis_angle(v, np.linspace(0, 1, 7)).shape == (7, 4)
    assert R.quat_from_axis_angle([0, 0, 1], np.zeros((2, 3))).shape == (2, 3, 4)
    assert R.quat_derivative(q, v).shape == (5, 7, 4)
    # a batched call equals the element-wise calls
    for i in range(5):
        for j in range(7):
            np.testing.assert_allclose(C[i, j], design_formula(q[i, j]), atol=1e-14)
    assert np.all(R.dcm_to_quat(C)[..., 0] >= 0)


def test_inputs_not_mutated():
    q = np.array([0.9, 0.1, -0.3, 0.2])
    keep = q.copy()
    for f in (R.quat_normalize, R.quat_to_dcm, R.quat_to_euler, R.quat_to_rotvec,
              R.quat_conjugate):
        f(q)
    R.quat_multiply(q, q)
    np.testing.assert_array_equal(q, keep)
    C = R.quat_to_dcm(q)
    Ck = C.copy()
    R.dcm_to_quat(C)
    R.dcm_to_euler(C)
    np.testing.assert_array_equal(C, Ck)


@pytest.mark.parametrize("call", [
    lambda: R.quat_to_dcm([1.0, 0.0, 0.0]),
    lambda: R.quat_to_dcm([0.0, 0.0, 0.0, 0.0]),
    lambda: R.quat_normalize([np.nan, 0, 0, 1]),
    lambda: R.quat_multiply([1, 0, 0, 0], [[1, 0, 0]]),
    lambda: R.dcm_to_quat(np.eye(3) * 1.1),
    lambda: R.dcm_to_quat(np.diag([1.0, 1.0, -1.0])),
    lambda: R.dcm_to_euler(np.ones((3, 3))),
    lambda: R.dcm_to_quat(np.eye(4)),
    lambda: R.euler_to_quat([0.0, 1.0]),
    lambda: R.quat_from_axis_angle([0, 0, 0], 1.0),
    lambda: R.quat_from_axis_angle([0, 0, 1], np.inf),
    lambda: R.skew("abc"),
    lambda: R.quat_rotate([1, 0, 0, 0], [1, 2]),
    lambda: R.quat_rotate([[1, 0, 0, 0], [0, 0, 0, 0]], [1.0, 0.0, 0.0]),
    lambda: R.quat_to_dcm([[1, 0, 0, 0], [0, 0, 0, 0], [0, 1, 0, 0]]),
    lambda: R.quat_derivative([1, 0, 0, 0], [1, 2, 3, 4]),
])
def test_bad_inputs_raise_model_error(call):
    with pytest.raises(ModelError):
        call()


def test_non_orthonormal_message_has_residual():
    with pytest.raises(ModelError, match=r"max\|C\^T C - I\| = 0\.21"):
        R.dcm_to_quat(np.eye(3) * 1.1)


def test_public_api_documented_and_strict():
    import inspect

    for name in R.__all__:
        fn = getattr(R, name)
        doc = inspect.getdoc(fn) or ""
        assert "Parameters" in doc and "Returns" in doc, name
        for param in inspect.signature(fn).parameters:
            assert param in doc, (name, param)
    with pytest.raises(TypeError):
        R.quat_to_dcm([1, 0, 0, 0], normalize=False)  # unknown options raise
