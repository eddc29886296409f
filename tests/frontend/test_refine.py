"""Sub-pixel refinement of the head's disparity: accuracy on a slanted surface, where it acts, orientation."""

from dataclasses import replace

import numpy as np
import pytest

from stereohead.frontend.refine import MAX_STEP_PX, refine_disparity
from stereohead.frontend.stereo import REFINE_METHODS, StereoSettings, compute_disparity

H, W = 120, 200
A, B = 14.3, 0.02  # disparity of the slanted plane: d = A + B * x_left (a face turned a little)


def _texture(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """A smooth, band-limited texture, exact at any sub-pixel position."""
    return (128 + 40 * np.sin(0.7 * x + 0.3 * y) + 30 * np.sin(0.23 * x - 0.5 * y + 1)
            + 20 * np.sin(1.3 * x + 0.9 * y + 2))


def _pair(noise: float = 1.0):
    """Left / right views of the textured plane, and its true disparity in the left image."""
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    rng = np.random.default_rng(0)
    left = _texture(x, y) + rng.normal(0, noise, (H, W))
    # x_right = x_left - (A + B x_left)  =>  x_left = (x_right + A) / (1 - B)
    right = _texture((x + A) / (1 - B), y) + rng.normal(0, noise, (H, W))
    to_u8 = lambda im: np.clip(np.round(im), 0, 255).astype(np.uint8)  # noqa: E731
    return to_u8(left), to_u8(right), A + B * x


BOX = np.array([90, 40, 150, 100])
SETTINGS = StereoSettings(max_disparity=32, refine_window=7)


def _matched(method: str = "plane"):
    """The pair, SGBM's disparity of it and the refined one (box BOX), and the truth."""
    left, right, truth = _pair()
    settings = replace(SETTINGS, refine_method=method)
    raw = compute_disparity(left, right, settings=settings).disparity
    return left, right, raw, refine_disparity(left, right, raw, BOX, settings), truth


@pytest.mark.parametrize("method", REFINE_METHODS)
def test_refinement_removes_most_of_sgbms_sub_pixel_error_inside_the_box_only(method):
    left, right, raw, refined, truth = _matched(method)
    inner = np.zeros((H, W), bool)
    inner[50:90, 100:140] = True
    inner &= np.isfinite(raw)
    before = np.median(np.abs(raw - truth)[inner])
    after = np.median(np.abs(refined - truth)[inner])
    assert before > 0.03 and after < 0.5 * before, (before, after)
    # Far outside the (grown) box nothing changes; NaN stays NaN; steps are bounded.
    np.testing.assert_array_equal(refined[:, :40], raw[:, :40])
    np.testing.assert_array_equal(np.isnan(refined), np.isnan(raw))
    assert np.nanmax(np.abs(refined - raw)) <= MAX_STEP_PX + 1e-6
    off = refine_disparity(left, right, raw, BOX, StereoSettings(max_disparity=32, refine_window=0))
    np.testing.assert_array_equal(off, raw)  # refine_window=0: a copy


def test_plane_iterations_beat_the_single_step_and_leave_other_surfaces_alone():
    left, right, truth = _pair(noise=4.0)
    settings = replace(SETTINGS, refine_window=11)
    raw = compute_disparity(left, right, settings=settings).disparity
    step = refine_disparity(left, right, raw, BOX, replace(settings, refine_method="step"))
    plane = refine_disparity(left, right, raw, BOX, settings)
    inner = np.zeros((H, W), bool)
    inner[50:90, 100:140] = True
    inner &= np.isfinite(raw)
    error = {name: np.abs(d - truth)[inner] for name, d in (("step", step), ("plane", plane))}
    # The plane fit keeps each iteration from adding the pixels' own noise: lower error, and
    # no tail of pixels that wandered off.
    assert np.median(error["plane"]) < 0.8 * np.median(error["step"])
    assert error["plane"].max() < 0.15 < error["step"].max()
    # Pixels far from the head's disparity (a background strip) are not head: unchanged, and
    # the head pixels beside them are still refined as well as the rest.
    strip = raw.copy()
    strip[60:80, 112:118] = 5.0
    refined = refine_disparity(left, right, strip, BOX, settings)
    np.testing.assert_array_equal(refined[60:80, 112:118], 5.0)
    beside = np.zeros((H, W), bool)
    beside[60:80, 104:110] = True
    assert np.median(np.abs(refined - truth)[beside]) < 1.5 * np.median(error["plane"])


@pytest.mark.parametrize("method", REFINE_METHODS)
def test_vertical_rig_is_the_horizontal_problem_turned(method):
    left, right, raw, horizontal, _ = _matched(method)
    # A vertical rig whose second camera is below: y_second = y_reference - d. Turning the
    # horizontal scene 90 deg clockwise gives exactly that geometry.
    turn = lambda im: np.ascontiguousarray(np.rot90(im, -1))  # noqa: E731
    x0, y0, x1, y1 = BOX
    turned_box = np.array([H - y1, x0, H - y0, x1])
    vertical = refine_disparity(turn(left), turn(right), turn(raw), turned_box,
                                replace(SETTINGS, refine_method=method), "vertical")
    np.testing.assert_allclose(vertical, turn(horizontal), atol=1e-5)


def test_bad_arguments_are_named():
    left, right, truth = _pair()
    settings = StereoSettings(refine_window=7)
    with pytest.raises(ValueError, match="must share one"):
        refine_disparity(left, right[:10], truth, np.array([0, 0, 10, 10]), settings)
    with pytest.raises(ValueError, match="orientation"):
        refine_disparity(left, right, truth, np.array([0, 0, 10, 10]), settings, "diagonal")
    with pytest.raises(ValueError, match="refine_window must be 0"):
        StereoSettings(refine_window=4)
    with pytest.raises(ValueError, match="refine_method must be one of"):
        StereoSettings(refine_method="lk")


def test_settings_recorded_before_a_field_existed_reproduce_what_was_done():
    recorded = StereoSettings().to_dict()
    for key in ("match_border", "refine_window", "refine_method"):
        del recorded[key]
    old = StereoSettings.from_dict(recorded)
    assert (old.match_border, old.refine_window, old.refine_method) == (False, 0, "step")
    assert StereoSettings.from_dict(StereoSettings().to_dict()) == StereoSettings()
