"""The Mitsuba view: camera geometry, ground truth and in-place updates on a tiny scene."""

import numpy as np
import pytest
import trimesh

from stereohead.render.scene import Emitter, StereoScene, Surface
from stereohead.rig import StereoRig

WAVELENGTHS = np.arange(360.0, 835.0, 5.0)
FLAT = np.ones_like(WAVELENGTHS)


def _lamp(position, scale=1.0, size=0.2):
    """A square emitter at ``position`` facing +z (towards the scene)."""
    to_world = np.diag([size / 2, size / 2, 1.0, 1.0])
    to_world[:3, 3] = position
    return Emitter(to_world, "flat", WAVELENGTHS, FLAT, scale)


def _ball(center, radius=0.1):
    m = trimesh.creation.icosphere(3, radius=radius)
    v = np.asarray(m.vertices, np.float32)
    uv = (v[:, :2] / radius * 0.5 + 0.5).astype(np.float32)
    tex = np.random.default_rng(0).uniform(0.3, 0.9, (32, 32, 3)).astype(np.float32)
    return v, Surface("ball", v + np.asarray(center, np.float32), np.asarray(m.faces), uv, tex,
                      normals=np.asarray(m.vertex_normals, np.float32))


def _wall(z=3.0):
    return Surface("wall", np.array([[-5, -5, z], [5, -5, z], [5, 5, z], [-5, 5, z]], np.float32),
                   np.array([[0, 1, 2], [0, 2, 3]]), np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32),
                   np.full((4, 4, 3), 0.5, np.float32))


def _scene(mi, rig, center):
    v0, ball = _ball(center)
    sc = StereoScene(mi, rig, [_wall(), ball], 1, WAVELENGTHS, max_depth=2)
    right = np.eye(4)
    right[:3, 3] = rig.second_camera_offset
    sc.update_cameras(np.eye(4), right)
    sc.update_lights([_lamp([0.0, 0.0, -0.3])])
    sc.commit()
    return sc, v0


def _centroid(img):
    lum = img.mean(-1)
    ys, xs = np.nonzero(lum > 0.5 * lum.max())
    return np.array([xs.mean(), ys.mean()])


@pytest.mark.parametrize("orientation", ["horizontal", "vertical"])
def test_images_and_ground_truth_follow_opencv_geometry(mi, orientation):
    rig = StereoRig.from_fov(64, 48, orientation=orientation)
    center = np.array([0.3, -0.1, 1.5])
    sc, _ = _scene(mi, rig, center)
    left, right = sc.render(seed=0, spp=4)
    depth, surface, _ = sc.cast_ground_truth()
    expected = rig.project(center[None])[0]
    ys, xs = np.nonzero(surface == 1)
    np.testing.assert_allclose([xs.mean(), ys.mean()], expected, atol=0.5)  # mask around the projection
    np.testing.assert_allclose(_centroid(left), expected, atol=1.0)  # render agrees with the ray cast
    # nearest point of the sphere has z = center z - r
    assert np.nanmin(depth[surface == 1]) == pytest.approx(center[2] - 0.1, abs=0.005)
    shift = _centroid(left) - _centroid(right)
    d = rig.depth_to_disparity(1.45)
    axis = 0 if orientation == "horizontal" else 1
    assert shift[axis] == pytest.approx(d, abs=0.6)
    assert abs(shift[1 - axis]) < 0.3
    # depth of the wall pixels is its plane z = 3
    np.testing.assert_allclose(depth[surface == 0], 3.0, rtol=1e-5)


def test_principal_point_offset(mi):
    rig0 = StereoRig.from_fov(64, 48)
    rig = StereoRig(64, 48, rig0.fx, rig0.fy, rig0.cx + 6, rig0.cy - 4, rig0.baseline)
    center = np.array([0.0, 0.0, 1.5])
    sc, _ = _scene(mi, rig, center)
    left, _ = sc.render(seed=0, spp=4)
    _, surface, _ = sc.cast_ground_truth()
    ys, xs = np.nonzero(surface == 1)
    np.testing.assert_allclose([xs.mean(), ys.mean()], [rig.cx, rig.cy], atol=0.5)
    np.testing.assert_allclose(_centroid(left), [rig.cx, rig.cy], atol=1.0)


def test_in_place_updates_leave_no_state(mi):
    rig = StereoRig.from_fov(64, 48)
    sc, v0 = _scene(mi, rig, [0.0, 0.0, 1.5])
    first, _ = sc.render(seed=3, spp=4)
    _, ball = _ball([0.0, 0.0, 1.5])
    moved_ball = Surface(**{**ball.__dict__, "vertices": v0 + np.float32([0.2, 0.1, 1.2])})
    sc.update_surfaces([moved_ball], {})
    sc.commit()
    moved, _ = sc.render(seed=3, spp=4)
    sc.update_surfaces([ball], {})
    sc.commit()
    again, _ = sc.render(seed=3, spp=4)
    assert not np.array_equal(first, moved)
    np.testing.assert_array_equal(first, again)  # same state + same seed = same bits


def test_light_intensity_scales_linearly(mi):
    rig = StereoRig.from_fov(64, 48)
    sc, _ = _scene(mi, rig, [0.0, 0.0, 1.5])
    one, _ = sc.render(seed=1, spp=4)
    sc.update_lights([_lamp([0.0, 0.0, -0.3], scale=3.0)])
    sc.commit()
    three, _ = sc.render(seed=1, spp=4)
    np.testing.assert_allclose(three, 3 * one, rtol=1e-4, atol=1e-7)


def test_tint_and_texture_keys(mi):
    rig = StereoRig.from_fov(64, 48)
    sc, v0 = _scene(mi, rig, [0.0, 0.0, 1.5])
    _, ball = _ball([0.0, 0.0, 1.5])
    sc.update_surfaces([ball], {"ball": "tex"})
    sc.commit()
    plain, _ = sc.render(seed=2, spp=4)
    _, surface, _ = sc.cast_ground_truth()
    half = Surface(**{**ball.__dict__, "tint": (0.5, 0.5, 0.5)})
    sc.update_surfaces([half], {"ball": "tex"})
    sc.commit()
    dim, _ = sc.render(seed=2, spp=4)
    on_ball = surface == 1
    ratio = dim[on_ball].sum() / plain[on_ball].sum()
    assert ratio == pytest.approx(0.5, rel=0.05)


def test_flatness_reaches_the_bsdf(mi):
    """A surface's flatness (the skin's softer shading) is its principled BSDF's, the others' stays 0."""
    from dataclasses import replace

    rig = StereoRig.from_fov(64, 48)
    _, ball = _ball([0.0, 0.0, 1.5])
    sc = StereoScene(mi, rig, [_wall(), replace(ball, flatness=0.5)], 1, WAVELENGTHS)
    flatness = {name: float(np.ravel(sc.params[f"{name}.bsdf.brdf_0.flatness.value"]
                                     if f"{name}.bsdf.brdf_0.flatness.value" in sc.params
                                     else sc.params[f"{name}.bsdf.flatness.value"])[0]) for name in ("wall", "ball")}
    assert flatness == pytest.approx({"wall": 0.0, "ball": 0.5})


def test_non_square_pixels_refused(mi):
    rig = StereoRig(64, 48, 60.0, 70.0, 31.5, 23.5)
    with pytest.raises(ValueError, match="square pixels"):
        StereoScene(mi, rig, [_wall()], 1, WAVELENGTHS)


def test_emitter_order_does_not_change_the_image(mi):
    """Mitsuba orders emitters differently from load to load; lights must not follow that order."""
    rig = StereoRig.from_fov(64, 48)
    v0, ball = _ball([0.0, 0.0, 1.5])
    lamps = [_lamp([-0.5, 0.0, 0.5], 1.0), _lamp([0.5, 0.2, 0.5], 2.0), _lamp([0.0, -0.5, 0.3], 0.5)]
    images, orders = [], set()
    right = np.eye(4)
    right[:3, 3] = rig.second_camera_offset
    for _ in range(6):
        sc = StereoScene(mi, rig, [_wall(), ball], 3, WAVELENGTHS)
        sc.update_cameras(np.eye(4), right)
        sc.update_lights(lamps)
        sc.commit()
        images.append(sc.render(seed=7, spp=4)[0])
        orders.add(tuple(sc._emitter_order))
    for image in images[1:]:
        np.testing.assert_array_equal(image, images[0])


def test_luminance_of_a_white_wall_matches_lux(mi):
    """The renderer's units are photometric.

    An emitter of radiance L and area A facing a white matte wall at distance d (d >> size)
    gives E = L A / d^2 lux and a wall luminance of E / pi.
    """
    from stereohead.render.sensor import CIE_Y_NORMALIZATION, LUMA

    rig = StereoRig.from_fov(64, 48)
    white = Surface("wall", np.array([[-5, -5, 3], [5, -5, 3], [5, 5, 3], [-5, 5, 3]], np.float32),
                    np.array([[0, 1, 2], [0, 2, 3]]), np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32),
                    np.full((4, 4, 3), 1.0, np.float32), roughness=1.0, specular=0.0, twosided=True)
    norm = 683.0 * np.trapezoid(FLAT * _ybar(WAVELENGTHS), WAVELENGTHS)
    lamp = _lamp([0.0, 0.0, 1.0], scale=1000.0 / norm, size=0.1)  # 1000 cd/m^2 luminance, area 0.01 m^2
    sc = StereoScene(mi, rig, [white], 1, WAVELENGTHS)
    from stereohead.scenes.frames import look_at

    # view the lit spot at an angle, past the lamp (a Lambertian wall looks equally bright from anywhere)
    camera = look_at([0.6, 0.0, 0.0], [0.0, 0.0, 3.0], up=[0.0, -1.0, 0.0])
    sc.update_cameras(camera, camera)
    sc.update_lights([lamp])
    sc.commit()
    left, _ = sc.render(seed=0, spp=64)
    centre = left[22:26, 30:34].reshape(-1, 3).mean(0)
    luminance = 683.0 * float(centre @ LUMA) / CIE_Y_NORMALIZATION
    expected_lux = 1000.0 * 0.01 / 2.0 ** 2
    assert luminance == pytest.approx(expected_lux / np.pi, rel=0.03)


def _ybar(wavelengths):
    import colour

    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    return np.interp(wavelengths, cmfs.wavelengths, cmfs.values[:, 1])


def test_emitter_samples_same_image_less_noise(mi):
    """The direct integrator with 8 light samples renders the path tracer's image (max_depth 2) with less noise."""
    rig = StereoRig.from_fov(64, 48)
    right = np.eye(4)
    right[:3, 3] = rig.second_camera_offset
    lamps = [_lamp([0.4, 0.2, 0.5], scale=0.6, size=0.3), _lamp([-0.5, -0.1, 0.2], scale=0.4, size=0.3)]

    def render(emitter_samples, spp, seed):
        _, ball = _ball([0.0, 0.0, 1.5])
        sc = StereoScene(mi, rig, [_wall(), ball], 2, WAVELENGTHS, max_depth=2, emitter_samples=emitter_samples)
        sc.update_cameras(np.eye(4), right)
        sc.update_lights(lamps)
        sc.commit()
        return sc.render(seed=seed, spp=spp)[0]

    reference = render(None, 1024, 0)
    path = render(None, 4, 1)
    direct = render(8, 4, 1)
    lit = reference.mean(-1) > 0.05 * reference.mean(-1).max()
    # Same expectation: converged, the two integrators agree far closer than either 4-spp image.
    assert render(8, 256, 2)[lit].mean() == pytest.approx(reference[lit].mean(), rel=0.005)
    noise_path = np.abs(path - reference)[lit].mean()
    noise_direct = np.abs(direct - reference)[lit].mean()
    assert noise_direct < 0.6 * noise_path


def test_emitter_samples_need_direct_light_only():
    from stereohead.render.config import RenderConfig

    with pytest.raises(ValueError, match="max_depth 2"):
        RenderConfig(emitter_samples=4, max_depth=3)
    with pytest.raises(ValueError, match="emitter_samples"):
        RenderConfig(emitter_samples=0)


def test_a_view_is_the_crop_of_the_frame(mi):
    rig = StereoRig.from_fov(96, 72)
    sc, _ = _scene(mi, rig, [0.05, -0.02, 1.5])
    full, full_right = sc.render(seed=1, spp=64)
    depth, surface, _ = sc.cast_ground_truth()
    window = (30, 20, 78, 56)
    sc.set_view(rig.cropped(window))
    sc.commit()
    left, right = sc.render(seed=1, spp=64)
    window_depth, window_surface, _ = sc.cast_ground_truth()
    crop = (slice(20, 56), slice(30, 78))
    assert left.shape == (36, 48, 3)
    np.testing.assert_array_equal(window_surface, surface[crop])
    np.testing.assert_allclose(window_depth, depth[crop], rtol=1e-6)
    # the same pixels up to sampling noise, not a shifted copy
    for a, b in ((left, full[crop]), (right, full_right[crop])):
        assert np.abs(a - b).mean() < 0.25 * np.abs(np.roll(b, 1, axis=1) - b).mean() + 1e-4
    sc.set_view(rig)
    sc.commit()
    again, _ = sc.render(seed=1, spp=64)
    np.testing.assert_array_equal(again, full)  # back to the frame: the same bits


def test_an_interrupted_render_is_no_image(mi):
    import threading

    rig = StereoRig.from_fov(320, 240)
    sc, _ = _scene(mi, rig, [0.0, 0.0, 1.5])
    sc.render(seed=0, spp=1)  # compiled
    timer = threading.Timer(0.05, sc.scene.integrator().cancel)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        sc.render(seed=0, spp=128)  # about a second; cancelled (what Mitsuba's Ctrl-C handler does) early on
    timer.cancel()
    left, _ = sc.render(seed=0, spp=1)  # the next render is a whole one
    assert left.shape == (240, 320, 3)
