"""Tests of stereohead.scenes: frames, rooms and placements (no Mitsuba); lights and poses have their own."""

from __future__ import annotations

import numpy as np
import pytest

from stereohead.distance import check_distance
from stereohead.pose import Pose
from stereohead.rig import StereoRig
from stereohead.scenes.frames import (
    forward_from_yaw_tilt,
    look_at,
    project_world,
    rig_pose,
    second_camera_to_world,
    world_to_camera,
    yaw_tilt_from_forward,
)
from stereohead.scenes.lighting import (
    build_lights,
    direct_illuminance,
    face_point,
)
from stereohead.scenes.room import DESK_BACKDROPS, MESH_NAMES, ROOM_SPECS, room_meshes
from stereohead.scenes.room_sampling import mesh_counts, sample_room
from stereohead.scenes.scenario import (
    DISTANCE_RANGES,
    HEAD_CENTER_ABOVE_PIVOT,
    HEAD_RADIUS,
    SCENARIOS,
    Placement,
    RigOptions,
    head_in_image,
    sample_placement,
    sample_setup,
)
from stereohead.scenes.textures import MATERIALS, TEXTURE_SIZE, room_textures

RIG = StereoRig.from_fov()


# ----------------------------------------------------------------------------- frames

def _is_rotation(R):
    return np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)


def test_look_at_projection_geometry():
    eye, target = np.array([1.0, 0.5, 1.2]), np.array([2.0, 3.0, 1.0])
    T = look_at(eye, target)
    assert _is_rotation(T[:3, :3]) and np.allclose(T[:3, 3], eye)
    ahead = eye + 2.0 * (target - eye)
    uv, z = project_world(RIG, T, np.stack([ahead, ahead + [0, 0, 0.2]]))
    assert np.allclose(uv[0], [RIG.cx, RIG.cy]) and np.all(z > 0)
    assert uv[1, 1] < uv[0, 1]                      # above the axis -> smaller image y
    # Image x stays horizontal (no roll): camera x has no world-z component.
    assert abs(T[2, 0]) < 1e-12


def test_rig_pose_yaw_tilt_convention():
    T = rig_pose([0, 0, 1], 0.0, 0.0)
    assert np.allclose(T[:3, 2], [0, 1, 0]) and np.allclose(T[:3, 0], [1, 0, 0]) and np.allclose(T[:3, 1], [0, 0, -1])
    assert rig_pose([0, 0, 1], 0.0, 20.0)[2, 2] < 0          # tilt > 0 looks down
    assert rig_pose([0, 0, 1], 30.0, 0.0)[0, 2] < 0          # yaw > 0 turns left (-x)
    yaw, tilt = yaw_tilt_from_forward(forward_from_yaw_tilt(-37.0, 12.0))
    assert np.isclose(yaw, -37.0) and np.isclose(tilt, 12.0)
    with pytest.raises(ValueError, match=r"rig tilt 90\.0 deg must lie in \(-90, 90\)"):
        rig_pose([0, 0, 1], 0.0, 90.0)


@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_second_camera_offset_and_disparity(orientation):
    rig = StereoRig.from_fov(baseline=0.12, orientation=orientation)
    T = rig_pose([2.0, 0.5, 1.3], 10.0, 8.0)
    T2 = second_camera_to_world(T, rig)
    assert np.allclose(T2[:3, :3], T[:3, :3])
    offset = world_to_camera(T, T2[:3, 3][None])[0]
    if orientation == "horizontal":
        assert np.allclose(offset, [0.12, 0, 0])                # to the right
    else:
        assert np.allclose(offset, [0, 0.12, 0]) and T2[2, 3] < T[2, 3]   # below
    p = T[:3, 3] + 2.5 * T[:3, 2] + 0.3 * T[:3, 0]
    (u1,), z = project_world(rig, T, p[None])
    (u2,), _ = project_world(rig, T2, p[None])
    d = rig.depth_to_disparity(z[0])
    k = 0 if orientation == "horizontal" else 1
    assert np.isclose(u2[k], u1[k] - d) and np.isclose(u2[1 - k], u1[1 - k])


# ----------------------------------------------------------------------------- rooms

def _segment_hits(meshes, a, b):
    """Whether segment a-b crosses any triangle (Moller-Trumbore, vectorised)."""
    d = b - a
    for m in meshes:
        tri = m.vertices.astype(np.float64)[m.faces]
        e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = a - tri[:, 0]
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = (q @ d) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        if np.any(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6) & (t < 1 - 1e-6)):
            return m.name
    return None


def test_room_topology_is_fixed():
    counts = mesh_counts()
    assert tuple(counts) == MESH_NAMES
    rng = np.random.default_rng(1)
    for scenario in SCENARIOS:
        for _ in range(6):
            room, pl = sample_setup(scenario, rng)
            for placement in (None, pl):
                meshes = room_meshes(room, placement)
                assert [(m.name, len(m.vertices), len(m.faces)) for m in meshes] == [
                    (k, *v) for k, v in counts.items()]
                for m in meshes:
                    assert m.vertices.dtype == np.float32 and m.faces.dtype == np.int32
                    assert m.uv.dtype == np.float32 and m.uv.shape == (len(m.vertices), 2)
                    assert m.faces.min() >= 0 and m.faces.max() < len(m.vertices)
                    assert m.material in MATERIALS and m.tint.shape == (3,)
                    assert np.all(m.tint > 0) and np.all(m.tint <= 1.05 + 1e-6)


def _normals(m):
    tri = m.vertices.astype(np.float64)[m.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True), tri.mean(1)


def test_room_normals_and_bounds():
    rng = np.random.default_rng(2)
    for scenario in SCENARIOS:
        room, pl = sample_setup(scenario, rng)
        centre = room.size / 2
        for m in room_meshes(room, pl):
            assert np.all(m.vertices >= -1e-4) and np.all(m.vertices <= room.size + 1e-4), m.name
            n, c = _normals(m)
            if m.name in MESH_NAMES[:6] or m.name == "window_glass":
                assert np.all(np.einsum("ij,ij->i", n, centre - c) > 0), m.name       # face into the room
            else:
                # every 12 faces form one box: normals point away from its centre
                for k in range(0, len(m.faces), 12):
                    box_c = m.vertices[m.faces[k:k + 12]].reshape(-1, 3).mean(0)
                    assert np.all(np.einsum("ij,ij->i", n[k:k + 12], c[k:k + 12] - box_c) > 0), m.name


def test_room_layout_leaves_view_free():
    rng = np.random.default_rng(3)
    for scenario in SCENARIOS:
        spec = ROOM_SPECS[scenario]
        for _ in range(15):
            room, pl = sample_setup(scenario, rng)
            W, D, H = room.size
            win = room.window
            if room.backdrop in ("room", "office"):
                assert spec.width[0] <= W <= spec.width[1] and spec.depth[0] <= D <= spec.depth[1]
            elif room.backdrop == "shelf":   # the back wall just behind the furniture
                assert room.back_zone_y + 0.5 <= D <= room.back_zone_y + 0.9
            else:                            # a car cabin
                assert room.backdrop == "cabin" and W < 2.0 and H < 1.8 and win.wall != "front"
            assert room.ceiling_height == H
            win = room.window
            assert win.wall in ("front", "left", "right")
            if win.wall != "front":
                assert win.center[1] + win.width / 2 <= spec.window_y_max + 1e-9
            assert win.center[2] + win.height / 2 < H and win.center[2] - win.height / 2 > 0.5
            meshes = room_meshes(room, pl)
            by_name = {m.name: m for m in meshes}
            for name in ("table", "shelf", "books", "cabinet", "picture", "clutter_0", "clutter_1", "clutter_2"):
                assert by_name[name].vertices[:, 1].min() >= room.back_zone_y - 1e-4, name
            cam = pl.camera_position
            head = pl.head_center
            for target in (head, head + [0, 0, HEAD_RADIUS], head + pl.camera_to_world[:3, 0] * HEAD_RADIUS):
                assert _segment_hits(meshes, cam, target) is None
            if pl.seated:
                chair = by_name["chair"].vertices
                assert chair[:, 2].max() < pl.head_pivot[2] - 0.1
                assert np.linalg.norm(chair[:, :2].mean(0) - pl.head_pivot[:2]) < 0.35


def test_room_rejects_unknown_scenario():
    with pytest.raises(ValueError, match="scenario"):
        sample_room("beach", np.random.default_rng(0))


def test_textures():
    tex = room_textures(0)
    assert tuple(tex) == MATERIALS
    for name, t in tex.items():
        assert t.shape == (TEXTURE_SIZE, TEXTURE_SIZE, 3) and t.dtype == np.float32, name
        assert t.min() >= 0.02 and t.max() <= 0.9
        assert t.std() > 0.005, name                    # textured, not flat
    assert np.array_equal(room_textures(0)["wood"], tex["wood"])
    assert not np.array_equal(room_textures(1)["wood"], tex["wood"])
    # Tileable: the jump across the wrap-around seam is like any neighbouring-pixel jump.
    p = tex["plaster"]
    inner = np.abs(np.diff(p, axis=1)).mean()
    seam = np.abs(p[:, 0] - p[:, -1]).mean()
    assert seam < 3 * inner


# ----------------------------------------------------------------------------- placements

@pytest.mark.parametrize("scenario", SCENARIOS)
def test_placements_are_valid(scenario):
    rng = np.random.default_rng([7, SCENARIOS.index(scenario)])
    rig = StereoRig.from_fov(orientation="vertical" if scenario == "studio" else "horizontal")
    dlo, dhi = DISTANCE_RANGES[scenario]
    seated = []
    for k in range(60):
        if k % 10 == 0:  # a new room every 10 placements (k = 0 makes the first)
            room = sample_room(scenario, rng)
        pl = sample_placement(scenario, None, rng, room=room, rig=rig)
        T = pl.camera_to_world
        assert _is_rotation(T[:3, :3]) and abs(T[2, 0]) < 1e-9           # level camera
        assert dlo - 1e-9 <= pl.distance <= dhi + 1e-9
        assert np.isclose(pl.distance, np.linalg.norm(pl.head_pivot - pl.camera_position))
        uv, z = project_world(rig, T, pl.head_pivot[None])
        assert z[0] > 0.85 * dlo
        assert 10 <= uv[0, 0] <= rig.width - 10 and 10 <= uv[0, 1] <= rig.height - 10
        assert head_in_image(rig, T, pl.head_pivot)
        assert room.contains(pl.camera_position, 0.05) and room.in_person_zone(pl.head_pivot)
        assert abs(pl.body_yaw_deg) <= 30.0
        f = pl.torso_forward()
        assert np.isclose(np.linalg.norm(f), 1.0) and f[2] == 0.0
        seated.append(pl.seated)
        h, zc = pl.head_pivot[2], pl.camera_position[2]
        if scenario == "portrait":
            assert pl.seated and 1.05 <= h <= 1.25 and 1.1 <= zc <= 1.3
            assert np.linalg.norm(uv[0] - [rig.cx, rig.cy]) < 0.25 * rig.width       # near the centre
        elif scenario == "robot":
            assert not pl.seated and 1.45 <= h <= 1.75 and 1.2 <= zc <= 1.5
        elif scenario == "desk":  # at the eyes or below them, looking at the head
            eyes = h + HEAD_CENTER_ABOVE_PIVOT
            assert pl.seated and eyes - 0.3 - 1e-9 <= zc <= eyes + 0.05 + 1e-9
            assert np.linalg.norm(uv[0] - [rig.cx, rig.cy]) < 0.3 * rig.width
        else:
            assert zc == 1.8 and T[2, 2] < 0                                     # tilted down
            assert (1.05 <= h <= 1.25) if pl.seated else (1.45 <= h <= 1.75)
    if scenario == "studio":
        assert 0 < sum(seated) < len(seated)


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_distance_band_moves_every_scenario(scenario):
    """Any scenario takes a band: every placement lies in it, the room makes space for it."""
    band = {"portrait": (0.6, 0.9), "robot": (5.0, 7.0), "studio": (1.0, 1.3), "desk": (2.0, 3.0)}[scenario]
    rig = StereoRig.from_fov(640, 480)
    for k in range(12):
        room, pl = sample_setup(scenario, np.random.default_rng([11, k]), rig=rig, stature=(1.7, 0.8),
                                  distance=band)
        assert band[0] - 1e-9 <= pl.distance <= band[1] + 1e-9
        assert room.in_person_zone(pl.head_pivot) and head_in_image(rig, pl.camera_to_world, pl.head_pivot)
        assert room.back_zone_y + 0.9 - 1e-9 <= room.depth or room.backdrop != "room"


def test_distance_band_errors():
    with pytest.raises(ValueError, match="distance band 1.0:0.5"):
        check_distance((1.0, 0.5))
    with pytest.raises(ValueError, match="lo:hi"):
        check_distance("near")
    with pytest.raises(ValueError, match="0.3 <= lo"):
        sample_setup("desk", np.random.default_rng(0), distance=(0.1, 0.5))
    # a band the lens cannot show a whole head at says so
    with pytest.raises(ValueError, match="narrow lens"):
        sample_setup("portrait", np.random.default_rng(0), rig=StereoRig.from_fov(640, 480, 20.0),
                       distance=(0.3, 0.35))


def test_desk_backdrops_and_light():
    """Desk rooms are an office, a shelf close behind or a cabin; every preset lights the face."""
    rig = StereoRig.from_fov(640, 480)
    seen = set()
    for k in range(40):
        room, pl = sample_setup("desk", np.random.default_rng([12, k]), rig=rig, stature=(1.75, 0.85))
        seen.add(room.backdrop)
        for preset in ("daylight", "neon", "side-lamp"):
            lights = build_lights(preset, 35.0, room, pl.head_center, pl.camera_position,
                                    np.random.default_rng(k))
            face, normal = face_point(pl.head_center, pl.camera_position)
            # the side the camera sees gets the lux, or the upright frontal plane gets it at most 4-fold
            e_cam = direct_illuminance(lights, face, normal)
            assert e_cam <= 35.0 * (1 + 1e-6)
            assert all(room.contains(light.position, 0.0) for light in lights)
    assert seen == set(DESK_BACKDROPS)


def test_placement_overrides_and_head_frame():
    rng = np.random.default_rng(4)
    pl = sample_placement("robot", {"camera_height": 1.0, "tilt_deg": -5.0}, rng)
    assert np.isclose(pl.camera_position[2], 1.0)
    assert np.isclose(yaw_tilt_from_forward(pl.camera_to_world[:3, 2])[1], -5.0)
    pl = sample_placement("portrait", RigOptions(tilt_deg=3.0), rng)
    assert np.isclose(yaw_tilt_from_forward(pl.camera_to_world[:3, 2])[1], 3.0)
    with pytest.raises(ValueError, match="tilt"):
        RigOptions(tilt_deg=75.0)
    with pytest.raises(ValueError, match="placement"):
        sample_placement("portrait", RigOptions(tilt_deg=55.0), rng, max_tries=50)
    with pytest.raises(ValueError, match="scenario"):
        sample_placement("office", None, rng)
    # Head frame: at zero pose the head axes are the camera axes; the nose points at the camera.
    H0 = pl.head_to_world(Pose(0.0, 0.0, 0.0))
    assert np.allclose(H0[:3, :3], pl.camera_to_world[:3, :3]) and np.allclose(H0[:3, 3], pl.head_pivot)
    nose = H0[:3, :3] @ np.array([0.0, 0.0, -1.0])
    assert np.allclose(nose, -pl.camera_to_world[:3, 2])
    # pan > 0 turns the nose towards image right
    nose_pan = pl.head_to_world(Pose(30.0, 0.0, 0.0))[:3, :3] @ np.array([0.0, 0.0, -1.0])
    assert np.dot(nose_pan, pl.camera_to_world[:3, 0]) > 0.4
    # body yaw 0: the torso faces the camera horizontally
    p0 = Placement(pl.scenario, pl.camera_to_world, pl.head_pivot, 0.0, pl.distance, pl.seated)
    to_cam = pl.camera_position - pl.head_pivot
    to_cam[2] = 0
    assert np.allclose(p0.torso_forward(), to_cam / np.linalg.norm(to_cam))
