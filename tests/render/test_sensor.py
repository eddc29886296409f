"""Sensor model: auto exposure, noise and the look of dark frames."""

import numpy as np
import pytest

from stereohead.render.sensor import CIE_Y_NORMALIZATION, SensorModel, capture_pair


def _scene_at(lux: float, shape=(48, 64)) -> np.ndarray:
    """A textured room-like scene whose face gets ``lux``: radiance in Mitsuba units.

    Most of an indoor frame is walls and furniture farther from the lights than the face,
    so the effective albedo (reflectance times relative illuminance) is low.
    """
    rng = np.random.default_rng(1)
    albedo = rng.uniform(0.02, 0.12, shape + (1,)).repeat(3, -1).astype(np.float32)
    nits = albedo * lux / np.pi
    return (nits * CIE_Y_NORMALIZATION / 683.0).astype(np.float32)


def test_cie_constant_matches_mitsuba(mi):
    assert CIE_Y_NORMALIZATION == pytest.approx(mi.MI_CIE_Y_NORMALIZATION, rel=1e-6)


def test_dark_frames_are_noisier_not_scaled():
    model = SensorModel()
    frames = {}
    for lux in (230.0, 35.0):
        scene = _scene_at(lux)
        # the same frame captured twice with different noise: their difference is pure noise
        a, _, exp_a = capture_pair(scene, scene, model, np.random.default_rng(0))
        b, _, _ = capture_pair(scene, scene, model, np.random.default_rng(1))
        frames[lux] = (a.astype(float), b.astype(float), exp_a)
    bright, dark = frames[230.0], frames[35.0]
    noise = {lux: np.std(f[0] - f[1]) / np.sqrt(2) / max(f[0].mean(), 1) for lux, f in frames.items()}
    assert noise[35.0] > 1.8 * noise[230.0]  # relative noise rises as light falls
    assert dark[2].gain > bright[2].gain  # auto exposure turned the gain up
    assert dark[0].mean() < bright[0].mean()  # and still could not reach the target level


def test_capture_is_deterministic_and_uint8():
    scene = _scene_at(110.0)
    a = capture_pair(scene, scene * 0.9, SensorModel(), np.random.default_rng(5))
    b = capture_pair(scene, scene * 0.9, SensorModel(), np.random.default_rng(5))
    assert a[0].dtype == np.uint8 and a[0].shape == scene.shape
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], a[1])  # independent noise, different scene


def test_exposure_adapts_to_light():
    model = SensorModel()
    bright = capture_pair(_scene_at(5000.0), _scene_at(5000.0), model, np.random.default_rng(0))
    normal = capture_pair(_scene_at(230.0), _scene_at(230.0), model, np.random.default_rng(0))
    # 20x more light, yet similar image brightness: the exposure time went down
    assert bright[2].exposure_s < normal[2].exposure_s
    assert abs(bright[0].mean() - normal[0].mean()) < 0.25 * normal[0].mean()


def test_bad_sensor_settings():
    with pytest.raises(ValueError, match="white_balance"):
        SensorModel(white_balance="auto")
    with pytest.raises(ValueError, match="max_gain"):
        SensorModel(max_gain=0)


def test_a_lamp_in_view_does_not_stop_the_frame_down():
    model = SensorModel()
    room = _scene_at(230.0)
    with_lamp = room.copy()
    with_lamp[2:5, 2:5] = room.max() * 5000.0  # a small, very bright source in the frame
    plain = capture_pair(room, room, model, np.random.default_rng(0))
    lit = capture_pair(with_lamp, with_lamp, model, np.random.default_rng(0))
    assert lit[2].exposure_s * lit[2].gain == pytest.approx(plain[2].exposure_s * plain[2].gain, rel=0.05)
    assert lit[0][10:, 10:].mean() == pytest.approx(plain[0][10:, 10:].mean(), rel=0.05)


def test_sensor_noise_off_captures_the_same_radiance_without_noise(mi):
    """``sensor_noise=False``: the renderer's image through exposure and tone curve alone, noise-free."""
    from stereohead.render.config import load_config
    from stereohead.render.recipe import sample_spec
    from stereohead.render.runner import resolved_config
    from stereohead.render.sensor import capture
    from stereohead.render.worker import Worker

    small = dict(n=1, resolution="160x120", spp=4, head_detail="test", lux="35")
    lefts, radiances = {}, {}
    for noise in (True, False):
        config = resolved_config(load_config(sensor_noise=noise, **small))
        worker = Worker(config, mi)
        sample = worker.render_sample(sample_spec(config, 0))
        lefts[noise], radiances[noise] = sample["left"], worker.last_radiance
    np.testing.assert_array_equal(radiances[True][0], radiances[False][0])  # the same render
    radiance, exposure = radiances[False][0], radiances[False][2]
    np.testing.assert_array_equal(lefts[False], capture(radiance, exposure, SensorModel(), None))
    assert np.abs(lefts[True].astype(int) - lefts[False]).mean() > 0.5  # a dark frame's noise, now absent
    assert "sensor_noise" not in load_config(**small).settings()  # the default keeps earlier data's keys
    assert load_config(sensor_noise=False, **small).settings()["sensor_noise"] is False
    with pytest.raises(ValueError, match="sensor_noise: expected true or false"):
        load_config(sensor_noise="no", **small)
