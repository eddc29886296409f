"""Whole bodies: skeleton, skinning, postures and hands at the face, checked geometrically."""

import numpy as np
import pytest

from stereohead.heads.assemble import PART_NAMES, PosedHead, build_head, pose_head
from stereohead.heads.body import (
    GESTURES,
    NECK_YAW_LIMIT_DEG,
    Posture,
    body_turn,
    bone_rotations,
    gesture_target,
    pose_body,
    sample_posture,
)
from stereohead.heads.identity import sample_identity
from stereohead.heads.skeleton import bone_transforms, skin, swing
from stereohead.pose import pose_to_matrix

BODY = PART_NAMES.index("body")


@pytest.fixture(scope="module")
def person():
    return build_head(sample_identity(7), "test")


def _still(asset) -> PosedHead:
    return PosedHead(vertices=[p.vertices for p in asset.parts], landmarks=asset.landmarks)


def _joint(asset, posture, name, R_head=np.eye(3)):
    """Where bone ``name``'s head (joint) goes in ``posture``."""
    sk = asset.skeleton
    posed = pose_head(asset, R_head)
    rot = bone_rotations(sk, asset.joints[0], asset.joints[1], posture, posed.landmarks, R_head)
    R, t = bone_transforms(sk, asset.joints[0], rot)
    p = sk.parents[sk.index(name)]
    return R[p] @ asset.joints[0][sk.index(name)] + t[p]


def test_swing_is_the_rotation_taking_a_onto_b():
    rng = np.random.default_rng(0)
    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        R = swing(a, b)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(R @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-12)
    R = swing([0, 1, 0], [0, -1, 0])
    assert np.allclose(R @ [0, 1, 0], [0, -1, 0]) and np.isclose(np.linalg.det(R), 1.0)


def test_no_rotation_leaves_every_vertex_where_it_was(person):
    sk = person.skeleton
    R, t = bone_transforms(sk, person.joints[0], {})
    v = person.parts[BODY].vertices
    assert np.array_equal(skin(v, sk.weights[person.skin_rows["body"]], R, t), v.astype(np.float64))


def test_a_posture_moves_limbs_not_the_head(person):
    posture = Posture("seated", hip_flexion=(90, 90), knee_flexion=(90, 90), gesture="chin", gesture_side="l")
    R_head = pose_to_matrix(30.0, -10.0, 5.0)
    posed = pose_head(person, R_head)
    out = pose_body(person, posed, posture, R_head)
    for k, part in enumerate(person.parts):
        head = part.head_weight > 0
        assert np.array_equal(out[k][head], posed.vertices[k][head]), part.name
    assert np.abs(out[BODY] - posed.vertices[BODY]).max() > 0.2  # legs and an arm moved


def test_parts_stay_joined_at_their_seams(person):
    # The bust's skin and shirt and the body share template rows along their edges: one row, one place.
    posture = sample_posture(False, np.random.default_rng(3), hands_near_face=1.0)
    R_head = pose_to_matrix(-40.0, 15.0, 0.0)
    out = pose_body(person, pose_head(person, R_head), posture, R_head)
    where: dict = {}
    for name, rows in person.skin_rows.items():
        verts = out[PART_NAMES.index(name)]
        for r, v in zip(rows, verts):
            where.setdefault(int(r), []).append(v)
    shared = [np.ptp(np.array(v), axis=0).max() for v in where.values() if len(v) > 1]
    assert len(shared) > 100 and max(shared) == 0.0


def test_standing_soles_are_lowest_and_stature_is_adult(person):
    standing = pose_body(person, _still(person), Posture(), np.eye(3))[BODY]
    assert np.isclose(person.stature.standing, standing[:, 1].max())
    assert 1.3 < person.stature.standing < 1.9  # head pivot above the floor, m
    ankle = _joint(person, Posture(), "foot_l")
    assert ankle[1] > person.stature.standing - 0.15  # the feet are at the bottom
    assert 0.6 < person.stature.seated < 0.95


def test_seated_thighs_are_level_and_shins_hang():
    person = build_head(sample_identity(2), "test")
    p = Posture("seated", hip_flexion=(90, 90), knee_flexion=(90, 90))
    hip, knee, ankle = (_joint(person, p, n) for n in ("thigh_l", "calf_l", "foot_l"))
    assert knee[2] - hip[2] < -0.3 and abs(knee[1] - hip[1]) < 0.08  # forward (-z), level
    assert ankle[1] - knee[1] > 0.3 and abs(ankle[2] - knee[2]) < 0.08  # straight down (+y)


@pytest.mark.parametrize("gesture", sorted(GESTURES))
def test_a_gesture_brings_the_knuckles_to_the_face(person, gesture):
    R_head = pose_to_matrix(25.0, -10.0, 5.0)
    for side in "lr":
        p = Posture("standing", gesture=gesture, gesture_side=side)
        target = gesture_target(p, pose_head(person, R_head).landmarks, R_head)
        knuckles = _joint(person, p, f"middle_01_{side}", R_head)
        assert np.linalg.norm(knuckles - target) < 0.02, (gesture, side)
        assert np.linalg.norm(target - pose_head(person, R_head).landmarks["head_centre"]) < 0.2


def test_posture_sampler_is_deterministic_and_honours_the_share():
    draws = [sample_posture(False, np.random.default_rng([5, k]), 0.0) for k in range(200)]
    assert all(d.gesture is None for d in draws)
    assert {d.kind for d in draws} == {"standing", "walking"}
    assert sample_posture(True, np.random.default_rng(9), 0.3) == sample_posture(True, np.random.default_rng(9), 0.3)
    every = [sample_posture(True, np.random.default_rng([6, k]), 1.0) for k in range(40)]
    assert all(d.kind == "seated" and d.gesture in GESTURES for d in every)
    share = np.mean([sample_posture(False, np.random.default_rng([7, k]), 0.25).gesture is not None
                     for k in range(400)])
    assert 0.18 < share < 0.32
    with pytest.raises(ValueError, match="hands_near_face"):
        sample_posture(False, np.random.default_rng(0), 1.5)
    with pytest.raises(ValueError, match="gesture"):
        Posture(gesture="wave")


def test_body_turn_respects_the_neck():
    assert body_turn(10.0, 20.0) == 20.0
    assert body_turn(80.0, 0.0) == 80.0 - NECK_YAW_LIMIT_DEG
    assert body_turn(-80.0, 100.0) == -80.0 + NECK_YAW_LIMIT_DEG
