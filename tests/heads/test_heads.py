"""Tests of stereohead.heads: identities, head assets, landmarks, posing, textures.

Fast (detail='test'); one Mitsuba check of the texture-coordinate convention is
marked ``mitsuba``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time

import numpy as np
import pytest

from stereohead.heads.assemble import LANDMARK_NAMES, PART_NAMES, build_head, pose_head
from stereohead.heads.identity import HAIR_STYLES, HeadIdentity, sample_identity
from stereohead.pose import pose_to_matrix

# Identities chosen to cover styles: long hair, ponytail + glasses, bald, buzz + stubble.
IDS = (0, 1, 3, 5)


@pytest.fixture(scope="module")
def assets():
    return {i: build_head(sample_identity(i), "test") for i in IDS}


def _luminance(rgb: np.ndarray) -> np.ndarray:
    return rgb @ np.array([0.2126, 0.7152, 0.0722])


def _sample(albedo: np.ndarray, uv: np.ndarray) -> np.ndarray:
    # Nearest-texel lookup in the documented convention: row = (1 - v) * H.
    h, w = albedo.shape[:2]
    col = np.clip((uv[:, 0] * w).astype(int), 0, w - 1)
    row = np.clip(((1.0 - uv[:, 1]) * h).astype(int), 0, h - 1)
    return albedo[row, col]


# ---------------------------------------------------------------- identities


def test_identity_is_deterministic_and_json_able():
    a, b = sample_identity(42), sample_identity(42)
    assert a == b
    d = dataclasses.asdict(a)
    assert json.loads(json.dumps(d))["identity_id"] == 42
    assert a.hair_style in HAIR_STYLES
    assert 0.0 <= a.skin_tone <= 1.0


def test_identities_differ_and_cover_the_ranges():
    ids = [sample_identity(i) for i in range(60)]
    assert len({i.skin_tone for i in ids}) == 60
    tones = np.array([i.skin_tone for i in ids])
    assert tones.min() < 0.15 and tones.max() > 0.85  # dark to light continuum
    assert {i.hair_style for i in ids} >= {"short", "long", "medium"}
    assert any(i.glasses for i in ids) and not all(i.glasses for i in ids)
    assert ids[0].shape != ids[1].shape
    # Shape weights come from several face regions, not just the macros.
    regions = {k.split("/")[0] for k in ids[0].shape}
    assert {"nose", "chin", "ears", "eyes", "mouth", "macrodetails"} <= regions
    with pytest.raises(ValueError, match="identity_id must be >= 0, got -1"):
        sample_identity(-1)


# ---------------------------------------------------------------- assets


def test_build_is_deterministic(assets):
    again = build_head(sample_identity(1), "test")
    for p, q in zip(assets[1].parts, again.parts):
        for field in ("vertices", "faces", "uv", "albedo", "head_weight", "head_faces"):
            np.testing.assert_array_equal(getattr(p, field), getattr(q, field))
    for k in LANDMARK_NAMES:
        np.testing.assert_array_equal(assets[1].landmarks[k], again.landmarks[k])


def test_topology_is_constant_across_identities(assets):
    ref = assets[IDS[0]]
    assert [p.name for p in ref.parts] == list(PART_NAMES)
    for a in assets.values():
        assert [p.name for p in a.parts] == list(PART_NAMES)
        for p, q in zip(ref.parts, a.parts):
            assert p.vertices.shape == q.vertices.shape and p.faces.shape == q.faces.shape
            assert p.albedo.shape == q.albedo.shape
            np.testing.assert_array_equal(p.faces, q.faces)
            np.testing.assert_array_equal(p.uv, q.uv)


def test_part_arrays_are_well_formed(assets):
    for a in assets.values():
        for p in a.parts:
            n = len(p.vertices)
            assert p.vertices.dtype == np.float32 and p.vertices.shape == (n, 3)
            assert p.faces.dtype == np.int32 and p.faces.min() >= 0 and p.faces.max() < n
            assert p.uv.dtype == np.float32 and p.uv.shape == (n, 2)
            assert p.uv.min() >= 0.0 and p.uv.max() <= 1.0
            assert p.albedo.dtype == np.float32 and p.albedo.ndim == 3 and p.albedo.shape[2] == 3
            assert p.albedo.min() >= 0.0 and p.albedo.max() <= 1.0
            assert p.head_weight.shape == (n,) and p.head_faces.shape == (len(p.faces),)
            assert np.all(np.isfinite(p.vertices))


def test_identities_differ_in_shape_and_tone(assets):
    s0, s3 = assets[0].part("skin"), assets[3].part("skin")
    assert np.abs(s0.vertices - s3.vertices).max() > 0.005
    m0, m3 = _luminance(s0.albedo).mean(), _luminance(s3.albedo).mean()
    assert abs(m0 - m3) > 0.02


def test_absent_parts_collapse_inside_the_neck(assets):
    bald = assets[3]  # bald, no glasses
    assert bald.identity.hair_style in ("bald", "buzz") and not bald.identity.glasses
    for name in ("hair", "glasses"):
        v = bald.part(name).vertices
        assert np.allclose(v, v[0]) and np.allclose(v[0], bald.landmarks["neck_pivot"])
    assert np.ptp(assets[1].part("glasses").vertices, axis=0).max() > 0.1  # worn: a real frame


def test_faces_point_outwards(assets):
    # Eyeballs and the head skin: normals point away from their centres.
    a = assets[1]
    eyes = a.part("eyes")
    half = len(eyes.faces) // 2
    v = eyes.vertices.astype(np.float64)
    f = eyes.faces[:half]
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    c = v[: len(v) // 2].mean(axis=0)
    ok = np.linalg.norm(n, axis=1) > 1e-14
    assert np.mean(((v[f].mean(axis=1) - c) * n).sum(axis=1)[ok] > 0) > 0.99
    skin = a.part("skin")
    v, f = skin.vertices.astype(np.float64), skin.faces
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    cen = v[f].mean(axis=1)
    eye = a.landmarks["left_eye_centre"]
    forehead = (np.abs(cen[:, 0]) < 0.03) & (cen[:, 1] > eye[1] - 0.05) & (cen[:, 1] < eye[1] - 0.015) & (
        cen[:, 2] < eye[2])
    assert forehead.sum() > 10
    assert n[forehead, 2].sum() / np.linalg.norm(n[forehead], axis=1).sum() < -0.7  # looks along -z


# ---------------------------------------------------------------- geometry


def test_landmarks_at_zero_pose(assets):
    for a in assets.values():
        L = a.landmarks
        assert set(LANDMARK_NAMES) <= set(L)
        skin = a.part("skin")
        head = skin.vertices[skin.head_weight > 0.99]
        # Nose tip: the most forward (-z) head point.
        assert L["nose_tip"][2] <= head[:, 2].min() + 0.002
        # The person's left eye at +x, right at -x, mirror-symmetric, outer corners outside.
        assert L["left_eye_outer"][0] > L["left_eye_inner"][0] > 0 > L["right_eye_inner"][0] > L["right_eye_outer"][0]
        assert abs(L["left_eye_outer"][0] + L["right_eye_outer"][0]) < 0.006
        assert abs(L["left_eye_outer"][1] - L["right_eye_outer"][1]) < 0.006
        assert 0.05 < L["left_eye_centre"][0] - L["right_eye_centre"][0] < 0.075  # interpupillary
        # Eyes above the nose tip, nose above the mouth, mouth above the chin (y is down).
        assert L["left_eye_centre"][1] < L["nose_tip"][1] < L["mouth_left"][1] < L["chin"][1]
        assert L["crown"][1] < L["left_eye_centre"][1]
        assert abs(L["nose_tip"][0]) < 0.006 and abs(L["chin"][0]) < 0.006
        # The face looks along -z: nose ahead of the eyes, eyes ahead of the ears.
        assert L["nose_tip"][2] < L["left_eye_centre"][2] - 0.02 < L["left_ear"][2]


def test_head_dimensions_are_adult(assets):
    for a in assets.values():
        L = a.landmarks
        height = L["chin"][1] - L["crown"][1]
        assert 0.20 <= height <= 0.26
        assert np.isclose(height, a.identity.head_height, atol=1e-6)
        skin = a.part("skin")
        head = skin.vertices[skin.head_weight > 0.99]
        assert 0.13 < np.ptp(head[:, 0]) < 0.22  # width including the ears
        assert 0.17 < np.ptp(head[:, 2]) < 0.25  # nose tip to back of the head
        shoulders = np.ptp(a.part("shirt").vertices[:, 0])
        assert shoulders > 0.3  # the crop keeps the upper shoulders (in the shirt)


def test_neck_pivot_is_anatomical(assets):
    # Origin = MakeHuman's joint-head (head-neck joint): below the ears and well
    # behind and below the eyes, inside the neck.
    for a in assets.values():
        L = a.landmarks
        eye = 0.5 * (L["left_eye_centre"] + L["right_eye_centre"])
        assert 0.025 < eye[1] * -1 < 0.07  # pivot 2.5-7 cm below eye level
        assert 0.05 < -eye[2] < 0.11  # and 5-11 cm behind the eyes
        ear = 0.5 * (L["left_ear"] + L["right_ear"])
        assert ear[1] < 0 and abs(ear[2]) < 0.03
        np.testing.assert_array_equal(L["neck_pivot"], np.zeros(3))


def test_head_mask(assets):
    a = assets[0]
    skin = a.part("skin")
    cen = skin.vertices[skin.faces].mean(axis=1)
    nose = np.linalg.norm(cen - a.landmarks["nose_tip"], axis=1).argmin()
    assert skin.head_faces[nose]
    assert not skin.head_faces[cen[:, 1].argmax()]  # lowest triangle: chest
    assert not a.part("shirt").head_faces.any()
    assert a.part("eyes").head_faces.all() and a.part("hair").head_faces.all()
    # Weights: the face is rigid, the shirt is torso, the neck blends.
    assert skin.head_weight[skin.vertices[:, 1] < 0.0].min() == 1.0
    assert np.all(a.part("shirt").head_weight == 0.0)
    assert np.any((skin.head_weight > 0.1) & (skin.head_weight < 0.9))


def test_long_hair_hangs_and_short_hair_does_not(assets):
    long_hair = assets[0]
    assert long_hair.identity.hair_style == "long"
    assert long_hair.part("hair").vertices[:, 1].max() > long_hair.landmarks["chin"][1]
    short = build_head(dataclasses.replace(sample_identity(0), hair_style="short"), "test")
    assert short.part("hair").vertices[:, 1].max() < short.landmarks["chin"][1] - 0.02


# ---------------------------------------------------------------- posing


def test_pose_identity_is_noop(assets):
    a = assets[1]
    posed = pose_head(a, np.eye(3))
    for p, v in zip(a.parts, posed.vertices):
        np.testing.assert_allclose(v, p.vertices, atol=1e-7)


def test_pose_rotates_head_rigidly_and_keeps_shoulders(assets):
    a = assets[1]
    R = pose_to_matrix(30.0, 15.0, -10.0)
    posed = pose_head(a, R)
    for p, v in zip(a.parts, posed.vertices):
        assert v.shape == p.vertices.shape and v.dtype == np.float32
        w = p.head_weight
        # Torso vertices stay, head vertices move rigidly with R about the pivot.
        np.testing.assert_array_equal(v[w == 0.0], p.vertices[w == 0.0])
        np.testing.assert_allclose(v[w == 1.0], p.vertices[w == 1.0] @ R.T.astype(np.float32), atol=1e-6)
        # Every vertex turns about the pivot: distances to it are preserved.
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), np.linalg.norm(p.vertices, axis=1), atol=1e-6)
    for k, q in a.landmarks.items():
        np.testing.assert_allclose(posed.landmarks[k], R @ q, atol=1e-12)


def test_partial_weights_turn_by_a_fraction(assets):
    skin = assets[1].part("skin")
    R = pose_to_matrix(40.0, 0.0, 0.0)  # pan: rotation about the vertical axis
    v1 = pose_head(assets[1], R).vertices[0]
    mid = (skin.head_weight > 0.3) & (skin.head_weight < 0.7)
    a0 = np.arctan2(skin.vertices[mid, 0], skin.vertices[mid, 2])
    a1 = np.arctan2(v1[mid, 0], v1[mid, 2])
    turned = np.degrees(np.angle(np.exp(1j * (a0 - a1))))
    np.testing.assert_allclose(np.abs(turned), 40.0 * skin.head_weight[mid], atol=0.05)


def test_pan_moves_nose_to_image_right(assets):
    a = assets[0]
    nose0 = a.landmarks["nose_tip"]
    posed = pose_head(a, pose_to_matrix(30.0, 0.0, 0.0))
    assert posed.landmarks["nose_tip"][0] > nose0[0] + 0.03
    skin = posed.vertices[0]
    for name in ("nose_tip", "chin", "left_eye_outer", "right_eye_inner", "crown"):
        # Single-vertex landmarks: the posed landmark is the posed mesh vertex.
        i = np.linalg.norm(a.part("skin").vertices - a.landmarks[name], axis=1).argmin()
        np.testing.assert_allclose(skin[i], posed.landmarks[name], atol=1e-6)
    up = pose_head(a, pose_to_matrix(0.0, 20.0, 0.0))
    assert up.landmarks["nose_tip"][1] < nose0[1] - 0.02  # tilt up: nose goes up (-y)


def test_pose_head_is_fast():
    asset = build_head(sample_identity(2), "full")
    R = pose_to_matrix(20.0, -10.0, 5.0)
    pose_head(asset, R)
    times = []
    for _ in range(15):
        t0 = time.perf_counter()
        pose_head(asset, R)
        times.append(time.perf_counter() - t0)
    assert np.median(times) < 0.005  # 5 ms per frame budget (shared CPU: median)


# ---------------------------------------------------------------- textures


def test_skin_texture_has_real_contrast(assets):
    for a in assets.values():
        skin = a.part("skin")
        # Texels under the face: sample at the UVs of frontal head vertices.
        front = (skin.head_weight > 0.99) & (skin.vertices[:, 2] < a.landmarks["left_eye_centre"][2] + 0.01)
        lum = _luminance(_sample(skin.albedo, skin.uv[front]))
        assert lum.std() / lum.mean() > 0.12
        # Skin, not paint: mean albedo in the measured-skin range.
        assert 0.03 < lum.mean() < 0.6


def test_skin_tone_orders_albedo():
    dark = sample_identity(4)
    base = dataclasses.replace(dark, hair_style="bald", facial_hair="none", freckles=0.0)
    lum = []
    for tone in (0.0, 0.5, 1.0):
        skin = build_head(dataclasses.replace(base, skin_tone=tone), "test").part("skin")
        front = skin.vertices[:, 2] < -0.06
        lum.append(_luminance(_sample(skin.albedo, skin.uv[front])).mean())
    assert lum[0] < lum[1] < lum[2] and lum[2] > 4 * lum[0]


def test_hair_texture_is_streaked_along_strands(assets):
    alb = _luminance(assets[0].part("hair").albedo)
    across = np.abs(np.diff(alb, axis=1)).mean()  # neighbouring strands (columns)
    along = np.abs(np.diff(alb, axis=0)).mean()  # along a strand (rows)
    assert across > 2.0 * along
    assert alb.std() / alb.mean() > 0.25


def test_iris_and_pupil_face_forward(assets):
    eyes = assets[1].part("eyes")
    half = len(eyes.vertices) // 2
    for sl in (slice(0, half), slice(half, None)):
        v, uv = eyes.vertices[sl], eyes.uv[sl]
        front, back = v[:, 2].argmin(), v[:, 2].argmax()
        assert _luminance(_sample(eyes.albedo, uv[[front]]))[0] < 0.03  # pupil
        assert _luminance(_sample(eyes.albedo, uv[[back]]))[0] > 0.3  # sclera


def test_vertex_normals_are_smooth_across_uv_seams(assets):
    a = assets[3]
    skin = a.part("skin")
    posed = pose_head(a, pose_to_matrix(25.0, 10.0, 0.0)).vertices[0]
    n = skin.vertex_normals(posed)
    assert n.shape == skin.vertices.shape and np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)
    # Seam copies (same position) get the same normal.
    _, inv, counts = np.unique(skin.vertices, axis=0, return_inverse=True, return_counts=True)
    dup = counts[inv.ravel()] > 1
    assert dup.sum() > 50
    first = {}
    for i in np.flatnonzero(dup):
        j = first.setdefault(int(inv.ravel()[i]), i)
        np.testing.assert_allclose(n[i], n[j], atol=1e-6)
    # Collapsed parts give zero normals, not NaNs.
    g = a.part("glasses").vertex_normals()
    assert np.all(np.isfinite(g)) and np.all(g == 0)


def test_unknown_detail_rejected():
    with pytest.raises(ValueError, match=r"detail must be one of \['full', 'test'\], not 'huge'"):
        build_head(HeadIdentity(identity_id=0), "huge")


# ---------------------------------------------------------------- renderer contract


@pytest.mark.mitsuba
def test_mitsuba_texcoords_match_albedo_rows():
    """A quad textured through MeshPart.mitsuba_texcoords shows the albedo upright in Mitsuba."""
    os.environ.setdefault("DRJIT_LIBLLVM_PATH", "/usr/lib/x86_64-linux-gnu/libLLVM-19.so")
    mi = pytest.importorskip("mitsuba")
    try:
        mi.set_variant("llvm_ad_rgb")
    except Exception as exc:  # pragma: no cover - depends on the machine
        pytest.skip(f"no llvm variant: {exc}")
    from stereohead.heads.assemble import MeshPart

    tex = np.zeros((8, 8, 3), np.float32)
    tex[:4, :, 0] = 1.0  # top rows of the array red, bottom rows blue
    tex[4:, :, 2] = 1.0
    # Quad facing the camera; +y up in the image; OBJ-convention uv: v = 1 at the top.
    verts = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    part = MeshPart("q", verts, np.array([[0, 2, 1], [0, 3, 2]], np.int32),
                    np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32), tex, 0.5, 0.5,
                    np.zeros(4, np.float32), np.zeros(2, bool))
    props = mi.Properties()
    props["bsdf"] = mi.load_dict({"type": "diffuse", "reflectance": {
        "type": "bitmap", "bitmap": mi.Bitmap(part.albedo), "filter_type": "nearest"}})
    mesh = mi.Mesh("q", 4, 2, has_vertex_normals=False, has_vertex_texcoords=True, props=props)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(part.vertices.ravel())
    params["faces"] = mi.UInt32(part.faces.astype(np.uint32).ravel())
    params["vertex_texcoords"] = mi.Float(part.mitsuba_texcoords().ravel())
    params.update()
    scene = mi.load_dict({
        "type": "scene", "q": mesh, "e": {"type": "constant"}, "integrator": {"type": "direct"},
        "sensor": {"type": "perspective", "fov": 60,
                   "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, -2], target=[0, 0, 0], up=[0, 1, 0]),
                   "film": {"type": "hdrfilm", "width": 16, "height": 16}},
    })
    img = np.array(mi.render(scene, spp=4))
    assert img[3, 8, 0] > 0.5 and img[3, 8, 2] < 0.1  # image top shows the array's top rows
    assert img[12, 8, 2] > 0.5 and img[12, 8, 0] < 0.1
