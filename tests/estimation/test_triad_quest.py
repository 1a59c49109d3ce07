"""TRIAD, QUEST and Davenport against known rotations, each other and the ahrs package."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ornithopter.errors import EstimationError
from ornithopter.estimation import davenport, quest, triad


def _truth(n, seed):
    rot = Rotation.random(n, random_state=seed)
    q = rot.as_quat()[:, [3, 0, 1, 2]]
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return rot, q


def _angle(q1, q2):
    """Angle of q1* ⊗ q2 [rad], accurate near zero (atan2 of vector and scalar parts)."""
    q1, q2 = np.atleast_2d(q1), np.atleast_2d(q2)
    s = np.sum(q1 * q2, axis=-1)
    v = (q1[:, :1] * q2[:, 1:] - q2[:, :1] * q1[:, 1:]
         - np.cross(q1[:, 1:], q2[:, 1:]))
    return 2 * np.arctan2(np.linalg.norm(v, axis=-1), np.abs(s))


def test_triad_noise_free_is_exact_and_first_pair_is_matched():
    rot, q = _truth(500, 1)
    rng = np.random.default_rng(2)
    r1, r2 = rng.standard_normal((500, 3)), rng.standard_normal((500, 3))
    b1, b2 = rot.inv().apply(r1), rot.inv().apply(r2)
    np.testing.assert_allclose(triad(b1, b2, r1, r2), q, atol=1e-12)
    # a perturbed second vector: the first pair is still matched exactly
    qn = triad(b1, b2 + 0.1 * rng.standard_normal((500, 3)), r1, r2)
    back = Rotation.from_quat(qn[:, [1, 2, 3, 0]]).apply(b1)
    np.testing.assert_allclose(back / np.linalg.norm(back, axis=1, keepdims=True),
                               r1 / np.linalg.norm(r1, axis=1, keepdims=True), atol=1e-12)
    assert triad(b1[0], b2[0], r1[0], r2[0]).shape == (4,)


def test_design_example_nose_up_30_degrees():
    # DESIGN.md: nose up 30 deg -> q = (cos 15, 0, sin 15, 0); gravity then appears in the
    # body as C_bn (0, 0, g), north as C_bn (1, 0, 0)
    th = np.deg2rad(30)
    C_bn = np.array([[np.cos(th), 0, -np.sin(th)], [0, 1, 0], [np.sin(th), 0, np.cos(th)]])
    q = triad(C_bn @ [0, 0, 1.0], C_bn @ [1.0, 0, 0], [0, 0, 1.0], [1.0, 0, 0])
    np.testing.assert_allclose(q, [np.cos(th / 2), 0, np.sin(th / 2), 0], atol=1e-15)
    b = np.array([C_bn @ [0, 0, 1.0], C_bn @ [1.0, 0, 0]])
    np.testing.assert_allclose(quest(b, np.array([[0, 0, 1.0], [1.0, 0, 0]])), q, atol=1e-14)


def test_triad_rejects_parallel_vectors():
    with pytest.raises(EstimationError, match="parallel"):
        triad([0, 0, 1.0], [0, 0, 2.0], [0, 0, 1.0], [1.0, 0, 0])


@pytest.mark.parametrize("angle", [0.0, 1.0, np.pi - 1e-3, np.pi - 1e-9, np.pi])
def test_quest_noise_free_exact_at_any_angle_including_180(angle):
    rng = np.random.default_rng(3)
    axis = rng.standard_normal((300, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    rot = Rotation.from_rotvec(angle * axis)
    qt = rot.as_quat()[:, [3, 0, 1, 2]]
    r = rng.standard_normal((300, 3, 3))
    b = np.stack([rot.inv().apply(r[:, i]) for i in range(3)], axis=1)
    assert np.max(_angle(quest(b, r), qt)) < 1e-12
    assert np.max(_angle(davenport(b, r), qt)) < 1e-12


def test_quest_agrees_with_davenport_on_noisy_weighted_data():
    rot, _ = _truth(400, 5)
    rng = np.random.default_rng(6)
    r = rng.standard_normal((400, 4, 3))
    b = np.stack([rot.inv().apply(r[:, i]) for i in range(4)], axis=1)
    b = b + 0.05 * rng.standard_normal(b.shape)
    w = rng.uniform(0.1, 2.0, (400, 4))
    np.testing.assert_allclose(_angle(quest(b, r, w), davenport(b, r, w)), 0.0, atol=1e-9)


def test_quest_is_the_wahba_optimum():
    # the loss at QUEST's answer is below the loss at random nearby attitudes
    rng = np.random.default_rng(7)
    r = rng.standard_normal((5, 3))
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    b = Rotation.from_rotvec([0.3, -0.2, 1.0]).inv().apply(r) + 0.05 * rng.standard_normal((5, 3))
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    w = rng.uniform(0.5, 1.5, 5)
    q = quest(b, r, w)

    def loss(qq):
        C_bn = Rotation.from_quat(qq[[1, 2, 3, 0]]).inv().as_matrix()
        return 0.5 * np.sum(w * np.sum((b - r @ C_bn.T) ** 2, axis=1))

    best = loss(q)
    for _ in range(200):
        dq = Rotation.from_rotvec(1e-3 * rng.standard_normal(3))
        other = (Rotation.from_quat(q[[1, 2, 3, 0]]) * dq).as_quat()[[3, 0, 1, 2]]
        assert loss(other) >= best - 1e-15


def test_quest_validates():
    with pytest.raises(EstimationError):
        quest(np.ones((1, 3)), np.ones((1, 3)))
    with pytest.raises(EstimationError):
        quest(np.eye(3)[:2], np.eye(3)[:2], [1.0, -1.0])
    with pytest.raises(EstimationError, match="do not determine"):
        quest(np.array([[0, 0, 1.0], [0, 0, 1.0]]), np.array([[0, 0, 1.0], [0, 0, 1.0]]))


def test_ahrs_triad_and_quest_agree_to_1e_9_rad():
    ahrs = pytest.importorskip("ahrs")
    rot, _ = _truth(200, 8)
    rng = np.random.default_rng(9)
    g_ref = np.array([0.0, 0.0, 1.0])
    m_ref = np.array([0.43, 0.03, 0.90])
    m_ref /= np.linalg.norm(m_ref)
    acc = rot.inv().apply(g_ref) + 0.02 * rng.standard_normal((200, 3))
    mag = rot.inv().apply(m_ref) + 0.02 * rng.standard_normal((200, 3))
    # TRIAD: ahrs returns A = C_bn (reference -> body)
    peer = ahrs.filters.TRIAD(w1=acc, w2=mag, v1=g_ref, v2=m_ref).A
    mine = triad(acc, mag, g_ref, m_ref)
    C_nb = Rotation.from_quat(mine[:, [1, 2, 3, 0]]).as_matrix()
    rel = Rotation.from_matrix(np.einsum("nij,njk->nik", C_nb, peer))  # C_nb C_bn^peer
    assert np.max(rel.magnitude()) < 1e-9
    # QUEST: ahrs's quaternion (scalar first) of the same Wahba problem
    peer_q = ahrs.filters.QUEST(acc=acc, mag=mag, weights=np.array([0.7, 0.3]),
                                magnetic_dip=m_ref).Q
    mine_q = quest(np.stack([acc, mag], axis=1), np.stack([g_ref, m_ref]), [0.7, 0.3])
    assert np.max(_angle(mine_q, peer_q)) < 1e-9
