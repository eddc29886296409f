"""Tests of stereohead.scenes: frames, lights, rooms, placements and pose samplers (no Mitsuba)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereohead.distance import check_distance
from stereohead.pose import Pose
from stereohead.rig import StereoRig
from stereohead.scenes import poses as poses_module
from stereohead.scenes.frames import (
    forward_from_yaw_tilt,
    look_at,
    project_world,
    rig_pose,
    second_camera_to_world,
    translation,
    world_to_camera,
    yaw_tilt_from_forward,
)
from stereohead.scenes.lighting import (
    FACE_OFFSET_M,
    Light,
    build_lights,
    direct_illuminance,
    face_point,
    load_presets,
    luminous_integral,
    spectrum_samples,
)
from stereohead.scenes.poses import FPS, PoseRanges, pose_for_index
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


# ----------------------------------------------------------------------------- spectra and illuminance

@pytest.mark.filterwarnings("ignore:Aligning")
@pytest.mark.parametrize("name", ["D65", "D75", "A", "FL2", "FL11"])
def test_spectrum_normalisation(name):
    import colour

    wl, v = spectrum_samples(name)
    assert wl[0] == 360 and wl[-1] == 830 and len(wl) == 95 and np.all(v >= 0)
    assert np.isclose(luminous_integral(wl, v), 1.0)
    # Independent check with colour-science's own integration (5 nm, its CMF alignment).
    sd = colour.SpectralDistribution(dict(zip(wl, v)))
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    Y = colour.sd_to_XYZ(sd, cmfs, k=683.0, method="Integration")[1]
    assert abs(Y - 1.0) < 0.02
    assert spectrum_samples(name) is spectrum_samples(name)        # cached
    with pytest.raises(ValueError, match="read-only"):
        wl[0] = 1.0                                                       # read-only


def test_unknown_spectrum():
    with pytest.raises(ValueError, match="spectrum"):
        spectrum_samples("no-such-illuminant")


def _point(pos, cd):
    return Light("p", "point", "A", np.asarray(pos, float), translation(pos), cd)


def _rect(center, hu, hv, nits):
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = hu, hv, np.cross(hu, hv) / np.linalg.norm(np.cross(hu, hv)), center
    return Light("r", "area_rect", "D65", np.asarray(center, float), T, nits)


def test_point_illuminance_inverse_square_cosine():
    L = _point([0, 0, 2.0], 100.0)
    assert np.isclose(direct_illuminance([L], [0, 0, 0], [0, 0, 1]), 25.0)
    n = [np.sin(np.radians(60)), 0, np.cos(np.radians(60))]
    assert np.isclose(direct_illuminance([L], [0, 0, 0], n), 12.5)
    assert direct_illuminance([L], [0, 0, 0], [0, 0, -1]) == 0.0


def _corner_form_factor(a, b, c):
    """Differential area below a corner of a parallel a x b rectangle at distance c (Howell's C-11)."""
    A, B = a / c, b / c
    return (A / math.sqrt(1 + A * A) * math.atan(B / math.sqrt(1 + A * A))
            + B / math.sqrt(1 + B * B) * math.atan(A / math.sqrt(1 + B * B))) / (2 * math.pi)


@pytest.mark.parametrize("a,b,c", [(1.2, 0.05, 1.5), (1.5, 1.3, 0.6), (3.0, 2.0, 1.0), (0.4, 0.4, 0.15)])
def test_rectangle_illuminance_matches_analytic(a, b, c):
    # Rectangle [0, a] x [0, b] at height c, emitting down; receiver at the origin facing up.
    L = 1000.0
    light = _rect([a / 2, b / 2, c], [a / 2, 0, 0], [0, -b / 2, 0], L)
    assert np.allclose(light.normal, [0, 0, -1])
    E = direct_illuminance([light], [0, 0, 0], [0, 0, 1])
    assert E == pytest.approx(math.pi * L * _corner_form_factor(a, b, c), rel=5e-3)
    # One-sided: the back of the emitter and a receiver facing away get nothing.
    assert direct_illuminance([light], [0, 0, 2 * c], [0, 0, -1]) == 0.0
    assert direct_illuminance([light], [0, 0, 0], [0, 0, -1]) == 0.0


def test_rectangle_illuminance_oblique_converges():
    # A window-like emitter seen obliquely and partly behind the receiver's plane.
    light = _rect([0.0, 0.0, 1.5], [0.0, 0.8, 0.0], [0.0, 0.0, 0.7], 500.0)   # on the wall x = 0
    assert np.allclose(light.normal, [1, 0, 0])
    p, n = np.array([1.2, 0.5, 1.2]), np.array([0.0, -1.0, 0.0])
    E = direct_illuminance([light], p, n)
    T = light.to_world
    s = (np.arange(600) + 0.5) / 600 * 2 - 1
    Q = T[:3, 3] + s[:, None, None] * T[:3, 0] + s[None, :, None] * T[:3, 1]
    w = p - Q
    d = np.linalg.norm(w, axis=-1)
    g = np.clip((w @ light.normal) / d, 0, None) * np.clip(-(w @ n) / d, 0, None) / d ** 2
    ref = 500.0 * 4 * 0.8 * 0.7 * g.mean()
    assert E == pytest.approx(ref, rel=2e-3) and E > 0


# ----------------------------------------------------------------------------- presets

def test_builtin_presets():
    presets = load_presets()
    assert {"daylight", "neon", "side-lamp"} <= set(presets)
    day = presets["daylight"]
    assert [s.anchor for s in day.sources] == ["window", "ceiling"] and day.sources[0].spectrum == "D65"
    neon = presets["neon"]
    assert all(s.kind == "area_rect" and s.spectrum in ("FL2", "FL11") for s in neon.sources)
    assert 2 <= len(neon.light_names()) <= 4
    lamp = presets["side-lamp"].sources[0]
    assert lamp.kind == "point" and lamp.spectrum == "A" and lamp.share > 0.5
    assert lamp.params["distance"][0] >= 0.5 and lamp.params["distance"][1] <= 1.0
    for p in presets.values():
        assert math.isclose(sum(s.share for s in p.sources), 1.0)


def test_user_presets_merge_and_errors(tmp_path):
    good = tmp_path / "mine.toml"
    good.write_text('[warm]\ndescription = "one lamp"\n[[warm.sources]]\nname = "bulb"\nkind = "point"\n'
                    'anchor = "person"\nspectrum = "A"\nshare = 1.0\ndistance = 0.8\n')
    presets = load_presets(good)
    assert "warm" in presets and "daylight" in presets
    assert presets["warm"].sources[0].params["distance"] == (0.8, 0.8)

    def bad(text, *words):
        f = tmp_path / "bad.toml"
        f.write_text(text)
        with pytest.raises(ValueError) as e:
            load_presets(f)
        for w in words:
            assert w in str(e.value)

    head = '[x]\n[[x.sources]]\nname = "s"\nkind = "point"\nanchor = "person"\nspectrum = "A"\nshare = 1.0\n'
    bad(head + "colour = 3\n", "'x'", "colour")
    bad(head + "distance = [1.0, 0.5]\n", "'x'", "distance")
    bad(head + "side = 'up'\n", "'x'", "side")
    bad(head.replace('"A"', '"XYZ"'), "'x'", "spectrum")
    bad(head.replace("share = 1.0", "share = 0.5"), "'x'", "share")
    bad(head.replace('kind = "point"', 'kind = "area_rect"'), "'x'", "kind")
    bad(head + "[x.extra]\n", "'x'", "extra")
    bad("[x]\nsources = []\n", "'x'", "sources")
    bad("not toml = = 1", "invalid TOML")


# ----------------------------------------------------------------------------- build_lights

@pytest.mark.parametrize("preset", ["daylight", "neon", "side-lamp", "studio", "bare-lamp", "night-mixed"])
def test_build_lights_hits_target_lux(preset):
    names = load_presets()[preset].light_names()
    for scenario in SCENARIOS:
        for seed in range(4):
            rng = np.random.default_rng([seed, 11])
            room, pl = sample_setup(scenario, rng)
            lux = (230.0, 110.0, 35.0)[seed % 3]
            lights = build_lights(preset, lux, room, pl.head_center, pl.camera_position, rng)
            assert tuple(light.name for light in lights) == names
            face, n = face_point(pl.head_center, pl.camera_position)
            assert np.isclose(np.linalg.norm(face - pl.head_center), FACE_OFFSET_M)
            assert direct_illuminance(lights, face, n) == pytest.approx(lux, rel=0.01)
            spec = {s.name: s for s in load_presets()[preset].sources}
            for light in lights:
                assert light.intensity > 0 and np.isfinite(light.intensity)
                assert room.contains(light.position, 0.0)
                # each source delivers its share
                group = [m for m in lights if m.source == light.source]
                e = direct_illuminance(group, face, n)
                assert e == pytest.approx(spec[light.source].share * lux, rel=0.01)
                if light.kind == "area_rect":
                    assert np.all((light.corners() >= -1e-9) & (light.corners() <= room.size + 1e-9))
                    assert len(light.spectral_values()) == 95


def test_daylight_window_and_side_lamp_geometry():
    rng = np.random.default_rng(5)
    for _ in range(10):
        room, pl = sample_setup("portrait", rng)
        win, sky = build_lights("daylight", 230.0, room, pl.head_center, pl.camera_position, rng)
        assert np.allclose(win.normal, room.window.normal)          # emits into the room
        assert np.isclose(win.size[0], room.window.width) and np.isclose(win.size[1], room.window.height)
        assert np.isclose(np.dot(win.position - room.window.center, room.window.normal), 0.035)
        assert np.allclose(sky.normal, [0, 0, -1]) and sky.position[2] < room.height
        lamp, *fill = build_lights("side-lamp", 230.0, room, pl.head_center, pl.camera_position, rng)
        face, n = face_point(pl.head_center, pl.camera_position)
        assert 0.5 - 1e-9 <= np.linalg.norm(lamp.position - face) <= 1.0 + 1e-9
        assert abs(lamp.position[2] - face[2]) < 0.5                # roughly head height
        assert direct_illuminance([lamp], face, n) > 3 * direct_illuminance(fill, face, n)


def test_build_lights_rejects_bad_input():
    rng = np.random.default_rng(0)
    room, pl = sample_setup("portrait", rng)
    with pytest.raises(ValueError, match="preset"):
        build_lights("disco", 230.0, room, pl.head_center, pl.camera_position, rng)
    with pytest.raises(ValueError, match="lux"):
        build_lights("neon", -1.0, room, pl.head_center, pl.camera_position, rng)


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


# ----------------------------------------------------------------------------- poses

def test_pose_ranges_validation():
    assert PoseRanges().tilt == (-40.0, 40.0)
    for kwargs, word in (({"pan": (10, -10)}, "pan"), ({"tilt": (-95, 40)}, "tilt"),
                         ({"roll": (0, 200)}, "roll"), ({"pan": (0, float("nan"))}, "pan"), ({"tilt": 5}, "tilt")):
        with pytest.raises(ValueError, match=word):
            PoseRanges(**kwargs)


def test_random_sampler():
    ranges = PoseRanges(pan=(-60, 80), tilt=(-30, 20), roll=(-10, 15))
    a = np.array([pose_for_index("random", i, 3, ranges)[0].as_array() for i in range(2000)])
    r = ranges.as_array()
    assert np.all(a >= r[:, 0]) and np.all(a <= r[:, 1])
    assert np.all(a.min(0) < r[:, 0] + 0.05 * (r[:, 1] - r[:, 0]))
    assert np.all(a.max(0) > r[:, 1] - 0.05 * (r[:, 1] - r[:, 0]))
    # depends only on (seed, i): same value in any order, different seeds differ
    assert pose_for_index("random", 1234, 3, ranges) == pose_for_index("random", 1234, 3, ranges)
    assert np.allclose(pose_for_index("random", 17, 3, ranges)[0].as_array(), a[17])
    assert pose_for_index("random", 17, 4, ranges)[0] != pose_for_index("random", 17, 3, ranges)[0]
    assert pose_for_index("random", 17, 3, ranges)[1:] == (17, 0)
    with pytest.raises(ValueError, match="sampler"):
        pose_for_index("spiral", 0, 0, ranges)


def test_grid_sampler_covers_corners_and_cycles():
    ranges = PoseRanges()
    steps = (5, 3, 2)
    n = 30
    got = [pose_for_index("grid", i, 0, ranges, grid_steps=steps) for i in range(2 * n)]
    a = np.array([g[0].as_array() for g in got[:n]])
    assert len({tuple(x) for x in a}) == n
    for corner in [(p, t, r) for p in (-90, 90) for t in (-40, 40) for r in (-20, 20)]:
        assert np.any(np.all(np.isclose(a, corner), axis=1)), corner
    assert [g[1:] for g in got[n:n + 3]] == [(1, 0), (1, 1), (1, 2)]
    assert got[n + 5][0] == got[5][0]
    assert pose_for_index("grid", 0, 0, ranges, grid_steps=(1, 1, 1))[0] == Pose(0.0, 0.0, 0.0)


def test_glances_sampler_rests_ahead_and_glances_away():
    """A person at a desk or a wheel: most of the time near straight ahead, glances across the range."""
    ranges = PoseRanges()
    L = 250
    frames = np.array([pose_for_index("glances", seq * L + f, 4, ranges, sequence_length=L)[0].as_array()
                       for seq in range(12) for f in range(L)])
    r = ranges.as_array()
    assert np.all(frames >= r[:, 0]) and np.all(frames <= r[:, 1])
    near = np.all(np.abs(frames - poses_module.AHEAD_DEG) <= 3 * np.array(poses_module.AHEAD_SPREAD_DEG) + 5, axis=1)
    uniform = np.array([pose_for_index("sequence", seq * L + f, 4, ranges, sequence_length=L)[0].as_array()
                        for seq in range(12) for f in range(L)])
    near_uniform = np.all(np.abs(uniform - poses_module.AHEAD_DEG) <= 3 * np.array(poses_module.AHEAD_SPREAD_DEG) + 5,
                          axis=1)
    assert near.mean() > 0.4 and near.mean() > 3 * near_uniform.mean()
    assert np.abs(frames[:, 0]).max() > 60                  # and glances far to the side
    steps = np.linalg.norm(np.diff(frames.reshape(12, L, 3), axis=1), axis=2)
    assert steps.max() < 8.0                                # as smooth as the sequence sampler
    assert pose_for_index("glances", 777, 4, ranges, sequence_length=L)[1:] == (3, 27)


def test_natural_sampler_turns_the_head_part_of_the_way():
    """The head makes the published share of each gaze shift: nearer frontal than ``sequence``, as smooth."""
    ranges = PoseRanges()
    L = 250
    frames = {name: np.array([pose_for_index(name, seq * L + f, 4, ranges, sequence_length=L)[0].as_array()
                              for seq in range(16) for f in range(L)]) for name in ("sequence", "natural")}
    natural, looking = frames["natural"], frames["sequence"]
    r = ranges.as_array()
    assert np.all(natural >= r[:, 0]) and np.all(natural <= r[:, 1])
    # pan: the head's share of gaze targets uniform over +-90, plus the few degrees of sway
    reach = poses_module.HEAD_SHARE_PAN * ranges.pan[1] + poses_module.DRIFT_MAX_DEG
    assert np.abs(natural[:, 0]).max() <= reach and np.abs(natural[:, 0]).max() > 0.8 * reach
    ratio = np.abs(natural[:, 0]).mean() / np.abs(looking[:, 0]).mean()
    assert 0.55 < ratio < 0.85
    # tilt: half of an upward look, almost none of a downward one
    assert natural[:, 1].max() > 15 and natural[:, 1].min() > -poses_module.DRIFT_MAX_DEG - 4
    assert np.abs(natural[:, 2]).max() > 12                 # roll as the sequence sampler's
    steps = np.linalg.norm(np.diff(natural.reshape(16, L, 3), axis=1), axis=2)
    assert steps.max() < 8.0
    assert pose_for_index("natural", 777, 4, ranges, sequence_length=L)[1:] == (3, 27)


def test_sequence_sampler_smooth_and_covering():
    ranges = PoseRanges()
    L = 150
    pans = []
    for seq in range(24):
        a = np.array([pose_for_index("sequence", seq * L + f, 9, ranges, sequence_length=L)[0].as_array()
                      for f in range(L)])
        r = ranges.as_array()
        assert np.all(a >= r[:, 0]) and np.all(a <= r[:, 1])
        step = np.abs(np.diff(a, axis=0)).max()
        assert step < 150.0 / FPS + 0.5                  # < ~150 deg/s at 25 fps (6 deg/frame)
        assert np.linalg.norm(np.diff(a, axis=0), axis=1).max() < 8.0
        assert np.ptp(a[:, 0]) > 5.0                        # the person does look around
        pans.append(a[:, 0])
    pans = np.concatenate(pans)
    assert pans.min() < -70 and pans.max() > 70             # sequences together span most of the pan range
    # ids, and frame values independent of evaluation order / earlier calls
    pose, seq, frame = pose_for_index("sequence", 5 * L + 37, 9, ranges, sequence_length=L)
    assert (seq, frame) == (5, 37)
    poses_module._sequence_params.cache_clear()
    assert pose_for_index("sequence", 5 * L + 37, 9, ranges, sequence_length=L)[0] == pose
    assert pose_for_index("sequence", 5 * L + 37, 10, ranges, sequence_length=L)[0] != pose
