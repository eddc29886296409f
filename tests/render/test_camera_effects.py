"""Camera effects: each does what it claims, where a real camera does it, deterministically."""

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereohead.frontend.residual import residual_matrix
from stereohead.render.camera_effects import (
    CameraEffects,
    CameraModel,
    apply_optics,
    calibration_residual,
    capture_real,
    cast_gains,
    defocus,
    jpeg,
    motion_kernel,
    reference_table,
    response_lut,
    sample_effects,
    vignette,
)
from stereohead.render.sensor import (
    _SRGB_LUT,
    CIE_Y_NORMALIZATION,
    LUMA,
    SensorModel,
    auto_expose,
    capture_pair,
    radiance_to_luminance_units,
)

DOCS = Path(__file__).resolve().parents[2] / "docs"


def _texture(shape=(96, 128), seed=0) -> np.ndarray:
    """A smooth random texture in [0.1, 0.9] with features at several scales (for shift measurements)."""
    rng = np.random.default_rng(seed)
    t = cv2.GaussianBlur(rng.random(shape).astype(np.float32), (0, 0), 2.0)
    t = (t - t.min()) / (t.max() - t.min())
    return (0.1 + 0.8 * t).astype(np.float32)


def _radiance(albedo: np.ndarray, lux: float = 230.0) -> np.ndarray:
    """Mitsuba-unit radiance of a gray scene of ``albedo`` under ``lux``."""
    nits = albedo[..., None].repeat(3, -1) * lux / np.pi
    return (nits * CIE_Y_NORMALIZATION / 683.0).astype(np.float32)


def _rngs(seed: int):
    return np.random.default_rng(seed), np.random.default_rng(seed + 1000)


def test_vignetting_darkens_the_corners_by_the_drawn_share_and_follows_the_full_frame():
    flat = np.ones((48, 64, 3), np.float32)
    out = vignette(flat, 0.3, (64, 48))
    assert out[0, 0, 0] == pytest.approx(0.7, rel=1e-5) and out[-1, -1, 1] == pytest.approx(0.7, rel=1e-5)
    assert out[23:25, 31:33].min() > 0.999  # the centre keeps its light
    assert np.all(np.diff(out[24, 32:, 0]) <= 0)  # falls off monotonically outwards
    # a window gets the full frame's pixels at its place
    window = vignette(flat[8:40, 40:64], 0.3, (64, 48), origin=(40, 8))
    np.testing.assert_allclose(window, out[8:40, 40:64], rtol=1e-6)
    assert vignette(flat, 0.0, (64, 48)) is flat


def test_the_row_offset_moves_the_second_view_by_the_drawn_pixels():
    y, x = np.mgrid[:96, :128].astype(np.float32)
    blobs = sum(np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / 8.0) for cx, cy in ((30, 30), (90, 40), (60, 70)))
    window = cv2.createHanningWindow((128, 96), cv2.CV_64F)
    for dy in (0.4, -1.3, 2.0):
        moved = calibration_residual(blobs, dy, 0.0, (128, 96))
        # the features' centroid moves by the offset (bilinear interpolation keeps a blob's centroid; OpenCV
        # interpolates at 1/32-pixel steps)
        assert (moved * y).sum() / moved.sum() - (blobs * y).sum() / blobs.sum() == pytest.approx(dy, abs=1 / 32)
        (sx, sy), _ = cv2.phaseCorrelate(blobs.astype(np.float64), moved.astype(np.float64), window)
        assert sy == pytest.approx(dy, abs=0.2) and abs(sx) < 0.1


def test_the_residual_rotates_about_the_full_frames_centre_also_in_a_window():
    m = residual_matrix(0.0, 0.2, (640, 480))
    centre = np.array([319.5, 239.5, 1.0])
    np.testing.assert_allclose(m @ centre, centre[:2], atol=1e-9)
    corner = m @ np.array([639.0, 0.0, 1.0])  # the corner moves by its distance from the centre times the angle
    assert np.hypot(*(corner - [639.0, 0.0])) == pytest.approx(np.radians(0.2) * np.hypot(319.5, 239.5), rel=1e-6)
    # the window's map is the full frame's, taken at the window's place
    image = _texture((96, 128), seed=3)
    full = calibration_residual(image, 0.8, 0.5, (128, 96))
    window = calibration_residual(image[20:80, 30:110], 0.8, 0.5, (128, 96), origin=(30, 20))
    np.testing.assert_allclose(window[4:-4, 4:-4], full[24:76, 34:106], atol=5e-3)  # up to OpenCV's 1/32-px steps


def test_defocus_and_motion_spread_light_by_the_drawn_sizes():
    impulse = np.zeros((41, 41, 3), np.float32)
    impulse[20, 20] = 1.0
    y, x = np.mgrid[:41, :41] - 20.0
    blurred = defocus(impulse, 1.5)[..., 0]
    assert blurred.sum() == pytest.approx(1.0, rel=1e-4)
    assert (blurred * x ** 2).sum() == pytest.approx(1.5 ** 2, rel=0.05)
    k = motion_kernel(6.0, 0.0)
    c = k.shape[0] // 2
    ky, kx = np.mgrid[:k.shape[0], :k.shape[1]] - c
    assert k.sum() == pytest.approx(1.0, rel=1e-6)
    assert (k * kx).sum() == pytest.approx(0.0, abs=1e-6)  # centred: no shift between views
    assert (k * kx ** 2).sum() == pytest.approx(6.0 ** 2 / 12, rel=0.15)  # a uniform streak of length 6
    assert (k * ky ** 2).sum() < 1e-6  # nothing across the streak
    vertical = motion_kernel(6.0, 90.0)
    np.testing.assert_allclose(vertical, k.T, atol=1e-6)


def test_the_cast_shifts_the_channel_ratios_and_keeps_gray_luminance():
    g = cast_gains(0.3, 0.1)
    assert g[0] / g[2] == pytest.approx(2 ** 0.3) and g[1] / np.sqrt(g[0] * g[2]) == pytest.approx(2 ** 0.1)
    assert float(g @ LUMA) == pytest.approx(1.0, rel=1e-6)
    scene = _radiance(np.full((48, 64), 0.3, np.float32))
    warm = CameraEffects(warmth=0.5, tint=0.3)
    left, _, _ = capture_real(scene, scene, warm, SensorModel(), np.random.default_rng(0), (64, 48))
    plain, _, _ = capture_pair(scene, scene, SensorModel(), np.random.default_rng(0))
    r, gr, b = left.reshape(-1, 3).mean(0)
    assert r > b + 10 and gr > b + 10  # yellow-green, as the desk rig's images
    assert abs(plain.reshape(-1, 3).mean(0)[0] - plain.reshape(-1, 3).mean(0)[2]) < 1.0


def test_response_curves_are_monotonic_keep_black_and_white_and_srgb_is_the_identity():
    np.testing.assert_array_equal(response_lut(1.0, 0.0), _SRGB_LUT)
    for gamma in (0.8, 1.25):
        for contrast in (-0.2, 0.4):
            lut = response_lut(gamma, contrast)
            assert np.all(np.diff(lut.astype(int)) >= 0) and lut[0] == 0 and lut[-1] == 255
    mid = 65535 // 5  # a mid-tone (about 0.2 linear)
    assert response_lut(1.25, 0.0)[mid] < _SRGB_LUT[mid] < response_lut(0.8, 0.0)[mid]


def test_jpeg_changes_pixels_keeps_the_mean_and_follows_the_full_frames_blocks():
    rgb = (np.clip(_texture((96, 128), seed=5), 0, 1) * 255).astype(np.uint8)[..., None].repeat(3, -1)
    rgb[..., 0] = np.roll(rgb[..., 0], 7, axis=1)
    out = jpeg(rgb, 60)
    assert out.shape == rgb.shape and out.dtype == np.uint8
    assert not np.array_equal(out, rgb)
    assert abs(float(out.mean()) - float(rgb.mean())) < 1.0
    assert np.abs(out.astype(int) - rgb).mean() < 8  # compressed, not destroyed
    assert jpeg(rgb, None) is rgb
    # a window not on the block grid is compressed in the full frame's blocks
    window = jpeg(rgb[21:85, 37:117], 60, origin=(37, 21))
    diff = np.abs(window.astype(int) - out[21:85, 37:117])[16:-16, 16:-16]
    misaligned = np.abs(jpeg(rgb[21:85, 37:117], 60).astype(int) - out[21:85, 37:117])[16:-16, 16:-16]
    assert diff.mean() < 0.25 * misaligned.mean()


def test_face_weighted_metering_exposes_the_face_nearer_the_target_with_a_bright_patch_in_view():
    albedo = np.full((96, 128), 0.08, np.float32)
    albedo[:, :48] = 0.9  # a sunlit wall or a lamp shade over more than a third of the frame
    albedo[30:66, 70:100] = 0.35  # the face
    scene = radiance_to_luminance_units(_radiance(albedo))
    model = SensorModel()
    face_nits = float(np.mean(scene[30:66, 70:100] @ LUMA))

    def face_level(e):  # the face's linear signal, as a share of full scale
        return face_nits * model.electrons_per_nit_second * e.exposure_s * e.gain / model.full_well

    whole = auto_expose(scene, model)
    face = auto_expose(scene, model, face_box=(70, 30, 100, 66), face_weight=0.8)
    miss = [abs(np.log(face_level(e) / model.target_level)) for e in (whole, face)]
    assert miss[1] < 0.5 * miss[0]
    # no box, or a box outside the frame: the whole frame's metering
    for box in (None, (200, 200, 220, 220)):
        assert auto_expose(scene, model, face_box=box, face_weight=0.8) == whole
    brighter = auto_expose(scene, model, bias_ev=1.0)
    assert brighter.exposure_s * brighter.gain == pytest.approx(2 * whole.exposure_s * whole.gain, rel=1e-6)


def test_draws_are_deterministic_within_range_and_independent_of_other_effects():
    model = CameraModel()
    a, b = sample_effects(model, *_rngs(3)), sample_effects(model, *_rngs(3))
    assert a == b and a != sample_effects(model, *_rngs(4))
    draws = [sample_effects(model, *_rngs(s)) for s in range(200)]
    for name, r in (("vignetting", model.vignetting), ("gamma", model.gamma), ("face_weight", model.face_weight)):
        values = [getattr(d, name) for d in draws]
        assert r[0] <= min(values) and max(values) <= r[1]
    offsets = np.array([d.row_offset_px for d in draws])
    assert np.all((np.abs(offsets) >= 0.3) & (np.abs(offsets) <= 2.0)) and 60 < (offsets > 0).sum() < 140
    assert all(50 <= d.jpeg_quality <= 95 for d in draws)
    # switching one effect off or fixing it leaves the other draws as they were
    off = sample_effects(dataclasses.replace(model, vignetting=None, jpeg_quality=(80.0, 80.0)), *_rngs(3))
    assert off.vignetting == 0.0 and off.jpeg_quality == 80
    assert dataclasses.replace(off, vignetting=a.vignetting, jpeg_quality=a.jpeg_quality) == a
    assert sample_effects(CameraModel.ideal(), *_rngs(3)) == CameraEffects()


def test_no_effects_capture_as_the_ideal_sensor():
    scene = _radiance(_texture((48, 64), seed=2))
    ideal = capture_pair(scene, scene * 0.9, SensorModel(), np.random.default_rng(5))
    none = capture_real(scene, scene * 0.9, CameraEffects(), SensorModel(), np.random.default_rng(5), (64, 48))
    for a, b in zip(ideal[:2], none[:2]):
        assert np.abs(a.astype(int) - b).max() <= 1 and (a != b).mean() < 0.01
    left, right = apply_optics(scene, scene, CameraEffects(), (64, 48))
    assert left is scene and right is scene


def test_ranges_are_checked_naming_the_key():
    assert CameraModel.from_settings({"vignetting": [0.1, 0.2], "jpeg_quality": False, "gamma": 1.1}) == \
        dataclasses.replace(CameraModel(), vignetting=(0.1, 0.2), jpeg_quality=None, gamma=(1.1, 1.1))
    with pytest.raises(ValueError, match="unknown camera_ranges key 'vignette'"):
        CameraModel.from_settings({"vignette": [0, 0.2]})
    with pytest.raises(ValueError, match=r"camera_ranges.vignetting: expected a range .*0.9"):
        CameraModel.from_settings({"vignetting": [0.0, 1.5]})
    with pytest.raises(ValueError, match="camera_ranges.row_offset_px"):
        CameraModel.from_settings({"row_offset_px": [2.0, 1.0]})
    with pytest.raises(ValueError, match="camera_ranges.tint"):
        CameraModel.from_settings({"tint": "warm"})


def test_the_docs_reference_table_is_the_dataclass():
    assert reference_table() in (DOCS / "rendering.md").read_text()
