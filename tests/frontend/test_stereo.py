"""Disparity, confidence and depth (stereohead.frontend.stereo) on synthetic pairs with known disparity.

Also bad-1 on Middlebury tsukuba and venus against the plain-OpenCV reference.
"""

import importlib.util
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereohead.frontend.stereo import (
    NEAREST_DEPTH_M,
    DisparityMap,
    StereoSettings,
    bad_pixel_rate,
    blank_regions,
    compute_disparity,
    constrained_disparity,
    depth_from_disparity,
    matching_confidence,
    morphological_feature,
    nearest_depth,
    search_range,
    window_disparity,
)
from stereohead.rig import StereoRig

H, W = 240, 320
RANGE = 32  # search range of the synthetic tests: room for the scene's disparities, short left band


def random_texture(rows: int = H, cols: int = W, seed: int = 0) -> np.ndarray:
    """Smooth-ish random gray texture with full contrast (sub-pixel matching needs some blur)."""
    noise = np.random.default_rng(seed).random((rows, cols)).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), 1.0)
    smooth = (smooth - smooth.min()) / (smooth.max() - smooth.min())
    return np.round(255 * smooth).astype(np.uint8)


def warp_to_right(left: np.ndarray, a: float, b: float = 0.0, c: float = 0.0) -> np.ndarray:
    """Right view of a plane with left-image disparity d = a + b*x + c*y: x_right = x_left - d."""
    y, x_right = np.mgrid[0:left.shape[0], 0:left.shape[1]].astype(np.float32)
    # Invert x_r = x_l - (a + b x_l + c y) for x_l.
    x_left = (x_right + a + c * y) / (1.0 - b)
    return cv2.remap(left, x_left, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)


def plane(a: float, b: float = 0.0, c: float = 0.0) -> np.ndarray:
    y, x = np.mgrid[0:H, 0:W].astype(np.float32)
    return a + b * x + c * y


def interior(band: int = RANGE, margin: int = 8) -> np.ndarray:
    """Pixels away from the image border and from the left band without a full search range."""
    mask = np.zeros((H, W), bool)
    mask[margin:H - margin, band + margin:W - margin] = True
    return mask


def share_within(disparity: np.ndarray, truth: np.ndarray, mask: np.ndarray, tol: float = 0.5) -> float:
    return float((np.abs(disparity[mask] - truth[mask]) <= tol).mean())  # NaN counts as a miss


def layered_pair(far: int = 12, near: int = 60, rect: tuple = (150, 60, 250, 180)):
    """A textured wall at disparity ``far`` and a textured card at ``near`` covering ``rect`` of the left image."""
    wall, card = random_texture(H, W + 200, seed=1), random_texture(H, W + 200, seed=2)
    x0, y0, x1, y1 = rect
    left, right = wall[:, 100:100 + W].copy(), wall[:, 100 + far:100 + far + W].copy()
    left[y0:y1, x0:x1] = card[y0:y1, x0 + 100:x1 + 100]
    right[y0:y1, x0 - near:x1 - near] = card[y0:y1, x0 + 100:x1 + 100]
    return left, right


#: Of layered_pair(): inside the card, and wall rows above and below it that both cameras see.
CARD = (slice(70, 170), slice(160, 240))
WALL_ROWS = (np.r_[5:55, 185:235], slice(60, 300))


# --- synthetic geometry -------------------------------------------------------------------------

def test_constant_disparity_recovered_and_left_band_nan_without_match_border():
    left = random_texture()
    right = warp_to_right(left, 12.0)
    dmap = compute_disparity(left, right, RANGE, match_border=False)
    assert dmap.disparity.dtype == np.float32 and dmap.disparity.shape == (H, W)
    assert share_within(dmap.disparity, plane(12.0), interior()) >= 0.95
    assert np.isnan(dmap.disparity[:, :RANGE]).all()
    assert not dmap.valid[:, :RANGE].any()


def test_match_border_finds_the_left_band_where_the_second_camera_sees():
    d = 12.0
    left = random_texture(seed=8)
    right = warp_to_right(left, d)
    for orientation, pair in (("horizontal", (left, right)), ("vertical", (left.T.copy(), right.T.copy()))):
        dmap = compute_disparity(*pair, RANGE, orientation=orientation)  # match_border is the default
        disparity = dmap.disparity if orientation == "horizontal" else dmap.disparity.T
        # Columns d + a few .. RANGE: the band OpenCV leaves empty, now matched, and right.
        band = np.zeros((H, W), bool)
        band[8:H - 8, int(d) + 4:RANGE] = True
        assert share_within(disparity, plane(d), band) >= 0.95
        # A pixel nearer the border than its disparity has no match in the second image: never
        # a disparity that points into the copied columns.
        columns = np.broadcast_to(np.arange(W, dtype=np.float32), (H, W))
        assert not (disparity > columns).any()
        # The rest of the image is as without it.
        plain = compute_disparity(*pair, RANGE, orientation=orientation, match_border=False)
        inner = (dmap.valid & plain.valid)
        assert inner.mean() > 0.8
        assert np.mean(np.abs(dmap.disparity[inner] - plain.disparity[inner]) <= 0.25) >= 0.97


def test_a_pair_narrower_than_the_search_range_is_matched_with_the_border_band():
    # A head window holds the head's own disparity beside it, not the whole search range.
    d = 12.0
    left = random_texture(seed=9)
    right = warp_to_right(left, d)
    narrow = (slice(None), slice(0, 3 * RANGE // 2))  # wider than d, narrower than 2 RANGE
    pair = (np.ascontiguousarray(left[narrow]), np.ascontiguousarray(right[narrow]))
    dmap = compute_disparity(*pair, 2 * RANGE)
    band = np.zeros(pair[0].shape, bool)
    band[8:H - 8, int(d) + 4: pair[0].shape[1] - 8] = True
    assert share_within(dmap.disparity, plane(d)[narrow], band) >= 0.95
    with pytest.raises(ValueError, match="must exceed the search range"):
        compute_disparity(*pair, 2 * RANGE, match_border=False)


def test_slanted_plane_recovered_within_half_pixel():
    left = random_texture(seed=1)
    a, b, c = 6.0, 0.02, 0.015  # d from 6 px (top left) to about 16 px (bottom right)
    right = warp_to_right(left, a, b, c)
    dmap = compute_disparity(left, right, RANGE)
    assert share_within(dmap.disparity, plane(a, b, c), interior()) >= 0.95


def test_rgb_input_matches_gray_input():
    gray_left = random_texture(seed=2)
    gray_right = warp_to_right(gray_left, 9.0)
    rgb_left, rgb_right = (np.repeat(g[..., None], 3, axis=2) for g in (gray_left, gray_right))
    gray = compute_disparity(gray_left, gray_right, RANGE)
    rgb = compute_disparity(rgb_left, rgb_right, RANGE)
    np.testing.assert_array_equal(gray.disparity, rgb.disparity)
    colour = compute_disparity(rgb_left, rgb_right, RANGE, use_colour=True)
    assert share_within(colour.disparity, plane(9.0), interior()) >= 0.95


def test_vertical_rig_second_camera_below():
    reference = random_texture(seed=3)
    d = 10.0
    # Second camera below the reference: y_second = y_reference - d, so the second image
    # shows row y + d of the reference at row y.
    second = cv2.warpAffine(reference, np.float32([[1, 0, 0], [0, 1, d]]), (W, H),
                            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_REFLECT)
    np.testing.assert_array_equal(second[50, :], reference[60, :])
    vertical = compute_disparity(reference, second, RANGE, orientation="vertical", match_border=False)
    assert vertical.disparity.shape == (H, W)
    inner = np.zeros((H, W), bool)
    inner[RANGE + 8:H - 8, 8:W - 8] = True
    assert share_within(vertical.disparity, np.full((H, W), d, np.float32), inner) >= 0.95
    assert np.isnan(vertical.disparity[:RANGE, :]).all()  # the band is at the top now

    # The same pair turned into a horizontal one gives the same disparities, transposed.
    horizontal = compute_disparity(reference.T.copy(), second.T.copy(), RANGE, match_border=False)
    both = inner.T & horizontal.valid & vertical.valid.T
    assert both.mean() > 0.8 * inner.mean()
    assert np.mean(np.abs(horizontal.disparity[both] - vertical.disparity.T[both]) <= 0.5) >= 0.95


def test_confidence_zero_on_flat_region_and_high_on_texture():
    left = random_texture(seed=4)
    left[80:160, 150:230] = 128  # a flat patch in the scene plane
    right = warp_to_right(left, 8.0)
    settings = StereoSettings(max_disparity=RANGE)
    dmap = compute_disparity(left, right, settings=settings)
    conf = dmap.confidence
    assert conf.dtype == np.float32 and conf.min() >= 0.0 and conf.max() <= 1.0
    assert (conf[~dmap.valid] == 0).all()
    half = settings.block_size // 2
    assert conf[80 + half:160 - half, 150 + half:230 - half].max() < 1e-3
    textured = interior() & dmap.valid
    textured[70:170, 140:240] = False
    assert np.median(conf[textured]) > 0.8


def test_matching_confidence_texture_term():
    settings = StereoSettings(texture_sigma=4.0)
    gray = np.zeros((20, 20), np.uint8)
    gray[:, 1::2] = 8  # columns alternate 0, 8: std over a 5x5 window is 8*sqrt(6)/5 ~ 3.92
    disparity = np.full((20, 20), 5.0, np.float32)
    disparity[0, 0] = np.nan
    conf = matching_confidence(gray, disparity, settings)
    std = 8 * np.sqrt(6) / 5
    np.testing.assert_allclose(conf[5:15, 5:15], std / (std + 4.0), atol=1e-4)
    assert conf[0, 0] == 0.0


def test_fill_invalid_uses_farther_neighbour():
    left = random_texture(seed=5)
    right = warp_to_right(left, 10.0)
    sparse = compute_disparity(left, right, RANGE, match_border=False)
    dense = compute_disparity(left, right, RANGE, fill_invalid=True, match_border=False)
    assert dense.valid.all()
    np.testing.assert_array_equal(dense.disparity[sparse.valid], sparse.disparity[sparse.valid])
    assert (dense.confidence[~sparse.valid] == 0).all()  # filled pixels are no matches
    # The left band has only a right neighbour, so it takes that value.
    row = 100
    first_valid = np.flatnonzero(sparse.valid[row])[0]
    assert (dense.disparity[row, :first_valid] == sparse.disparity[row, first_valid]).all()

    # A vertical rig's epipolar lines are columns: its top band is filled down each column.
    v_sparse = compute_disparity(left.T.copy(), right.T.copy(), RANGE, orientation="vertical", match_border=False)
    v_dense = compute_disparity(left.T.copy(), right.T.copy(), RANGE, orientation="vertical", fill_invalid=True,
                                match_border=False)
    column = 100
    first_valid = np.flatnonzero(v_sparse.valid[:, column])[0]
    assert first_valid >= RANGE
    assert (v_dense.disparity[:first_valid, column] == v_sparse.disparity[first_valid, column]).all()


def test_depth_from_disparity_against_rig():
    rig = StereoRig.from_lens()
    disparity = np.array([[13.0, 26.0], [np.nan, 0.0]], np.float32)
    depth = depth_from_disparity(disparity, rig)
    assert depth.dtype == np.float32
    np.testing.assert_allclose(depth[0], rig.disparity_focal * rig.baseline / disparity[0], rtol=1e-6)
    np.testing.assert_allclose(rig.depth_to_disparity(depth[0]), disparity[0], rtol=1e-6)
    assert np.isnan(depth[1]).all()


def test_constrained_disparity_and_morphological_feature_threshold():
    disparity = np.array([[1.0, 2.0, 3.0, np.nan]], np.float32)
    confidence = np.array([[0.2, 0.5, 0.9, 0.0]], np.float32)
    dmap = DisparityMap(disparity, confidence)
    constrained = constrained_disparity(dmap, 0.5)
    assert constrained.dtype == np.float32
    np.testing.assert_array_equal(np.isnan(constrained), [[True, True, False, True]])
    assert constrained[0, 2] == 3.0
    np.testing.assert_array_equal(morphological_feature(dmap, 0.5), [[False, False, True, False]])
    np.testing.assert_array_equal(morphological_feature(dmap, 0.1), [[True, True, True, False]])
    assert np.isnan(dmap.disparity[0, 3])  # the input is left alone
    with pytest.raises(ValueError, match="threshold"):
        constrained_disparity(dmap, 1.5)


def test_bad_pixel_rate_counts_nan_as_bad_and_skips_unknown_truth():
    truth = np.array([[10.0, 10.0, 10.0, 0.0]])
    disparity = np.array([[10.5, 12.0, np.nan, 99.0]])
    everything = np.ones_like(truth, bool)
    assert bad_pixel_rate(disparity, truth, everything) == pytest.approx(2 / 3)
    assert bad_pixel_rate(disparity, truth, everything, threshold=3.0) == pytest.approx(1 / 3)
    assert bad_pixel_rate(disparity, truth, np.array([[True, False, False, True]])) == 0.0
    with pytest.raises(ValueError, match="evaluate"):
        bad_pixel_rate(disparity, truth, np.zeros_like(truth, bool))


# --- settings and input validation --------------------------------------------------------------

@pytest.mark.parametrize("field, value", [
    ("method", "census"),
    ("max_disparity", 0),
    ("max_disparity", 12.5),
    ("block_size", 4),
    ("sgbm_mode", "full"),
    ("p1", -1),
    ("uniqueness", 101),
    ("speckle_window", -5),
    ("lr_tolerance", -1),
    ("use_colour", "yes"),
    ("texture_sigma", 0.0),
])
def test_bad_settings_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        StereoSettings(**{field: value})


def test_settings_cross_checks_and_round_trip():
    with pytest.raises(ValueError, match="block_size"):
        StereoSettings(method="bm", block_size=3)
    with pytest.raises(ValueError, match="p2"):
        StereoSettings(p1=500, p2=400)
    with pytest.raises(ValueError, match="use_colour"):
        StereoSettings(method="bm", block_size=9, use_colour=True)
    settings = StereoSettings(max_disparity=40, sgbm_mode="hh", lr_tolerance=None)
    assert settings.num_disparities == 48
    assert StereoSettings.from_dict(settings.to_dict()) == settings
    with pytest.raises(ValueError, match="colour_mode"):
        StereoSettings.from_dict({**settings.to_dict(), "colour_mode": 1})
    assert StereoSettings().penalties() == (200, 800)
    assert StereoSettings(use_colour=True).penalties() == (600, 2400)


def test_compute_disparity_rejects_bad_input():
    left = random_texture(seed=6)
    with pytest.raises(ValueError, match="shape"):
        compute_disparity(left, left[:, :-1], RANGE)
    with pytest.raises(ValueError, match="uint8"):
        compute_disparity(left.astype(np.float32), left.astype(np.float32), RANGE)
    with pytest.raises(ValueError, match="orientation"):
        compute_disparity(left, left, RANGE, orientation="diagonal")
    with pytest.raises(ValueError, match="blocksize"):
        compute_disparity(left, left, RANGE, blocksize=7)
    with pytest.raises(ValueError, match="num_disparities"):
        compute_disparity(left[:, :40], left[:, :40], 64, match_border=False)
    with pytest.raises(ValueError, match="use_colour"):
        compute_disparity(left, left, RANGE, use_colour=True)


def test_overrides_take_precedence_over_settings():
    left = random_texture(seed=7)
    right = warp_to_right(left, 20.0)
    narrow = StereoSettings(max_disparity=16, match_border=False)
    # With a search range of 16 the 20 px shift cannot be found; the override widens it.
    assert share_within(compute_disparity(left, right, settings=narrow).disparity, plane(20.0), interior()) < 0.5
    wide = compute_disparity(left, right, RANGE, settings=narrow)
    assert share_within(wide.disparity, plane(20.0), interior()) >= 0.95
    assert np.isnan(wide.disparity[:, :RANGE]).all()


def test_repeated_calls_are_deterministic_despite_matcher_cache():
    left = random_texture(seed=9)
    right = warp_to_right(left, 7.5)
    first = compute_disparity(left, right, RANGE)
    compute_disparity(left, right, 48, sgbm_mode="hh", lr_tolerance=None)  # another cached matcher
    second = compute_disparity(left, right, RANGE)
    np.testing.assert_array_equal(first.disparity, second.disparity)
    np.testing.assert_array_equal(first.confidence, second.confidence)


def test_bm_method_recovers_constant_disparity():
    left = random_texture(seed=8)
    right = warp_to_right(left, 11.0)
    dmap = compute_disparity(left, right, RANGE, method="bm", block_size=9)
    inner = interior() & dmap.valid
    assert inner.sum() > 0.8 * interior().sum()
    assert share_within(dmap.disparity, plane(11.0), inner) >= 0.95


# --- Middlebury ---------------------------------------------------------------------------------

def _middlebury_benchmark():
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "middlebury.py"
    spec = importlib.util.spec_from_file_location("middlebury_benchmark", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("scene_name", ["tsukuba", "venus"])
def test_middlebury_default_settings_beat_reference(scene_name):
    bench = _middlebury_benchmark()
    data_dir = bench.default_data_dir()
    if not (data_dir / scene_name).is_dir():
        pytest.skip(f"Middlebury data not found at {data_dir} (shared/data/middlebury is absent)")
    scene = bench.load_scene(data_dir, scene_name)
    dmap = compute_disparity(scene.left, scene.right, settings=StereoSettings(
        max_disparity=bench.search_range(scene.truth), fill_invalid=True))
    bad = 100 * bad_pixel_rate(dmap.disparity, scene.truth, scene.nonocc)
    assert bad <= bench.README_SGBM[scene_name]


def test_search_range_holds_the_nearest_point():
    rig = StereoRig.from_lens(640, 480)
    for min_depth in (0.8, 2.0, 2.5):
        n = search_range(rig, min_depth)
        assert float(rig.depth_to_disparity(min_depth)) < n <= float(rig.depth_to_disparity(min_depth)) + 1
    assert search_range(rig, 2.0) == 26  # 576.6 px * 0.09 m / 2 m = 25.9 px
    assert StereoSettings(max_disparity=search_range(rig, 2.0)).num_disparities == 32
    assert search_range(rig, 1000.0) == 1
    with pytest.raises(ValueError, match="min_depth"):
        search_range(rig, 0.0)
    with pytest.raises(ValueError, match="search range"):
        search_range(rig, 0.001)


def test_search_range_for_a_rig_reaches_the_nearest_depth_and_no_further():
    for (w, h), want in (((320, 240), 32), ((640, 480), 48)):
        rig = StereoRig.from_lens(w, h)  # the renderer's default rig
        settings = StereoSettings.for_rig(rig)
        assert settings.num_disparities == want
        reach = float(rig.depth_to_disparity(NEAREST_DEPTH_M))
        assert reach < settings.num_disparities <= reach + 16  # the nearest depth is searched, little more
        assert settings.to_dict() == {**StereoSettings().to_dict(), "max_disparity": want}
    rig = StereoRig.from_lens(640, 480, orientation="vertical")
    assert StereoSettings.for_rig(rig, nearest_m=0.5, block_size=7).num_disparities == 112  # 103.8 px
    assert StereoSettings.for_rig(rig, max_disparity=16).num_disparities == 16
    with pytest.raises(ValueError, match="nearest_m must be a positive"):
        StereoSettings.for_rig(rig, nearest_m=0)
    with pytest.raises(ValueError, match="rig must be a StereoRig"):
        StereoSettings.for_rig("640x480")


# --- working distance and black margins -----------------------------------------------------------

def test_nearest_depth_of_a_band_reaches_its_faces_and_never_less_than_before():
    assert nearest_depth(None) == NEAREST_DEPTH_M
    assert nearest_depth((1.7, 2.3)) == NEAREST_DEPTH_M          # the far bands search as before
    assert nearest_depth((0.5, 0.7)) == pytest.approx(0.35)       # the face 15 cm in front of the nearest head
    assert nearest_depth((0.3, 0.5)) == 0.2
    with pytest.raises(ValueError, match="0 < lo < hi"):
        nearest_depth((0.7, 0.5))
    rig = StereoRig.from_fov(640, 480)
    settings = StereoSettings.for_rig(rig, nearest_depth((0.5, 0.7)))
    assert settings.num_disparities - 1 >= rig.disparity_focal * rig.baseline / 0.35


def test_a_front_end_for_a_band_searches_it():
    from stereohead.frontend.pipeline import FrontEnd

    rig = StereoRig.from_fov(640, 480)
    near = FrontEnd(rig, distance=(0.4, 1.2))
    assert near.stereo.max_disparity >= rig.fx * rig.baseline / 0.25 and near.detector.max_depth == 5.0
    # the lower texture threshold of close range holds for what is near, not for a far head's mass
    assert near.detector.near_confidence_threshold == 0.4 < near.detector.confidence_threshold
    assert near.detector.confidence_threshold == FrontEnd(rig).detector.confidence_threshold
    assert FrontEnd(rig).detector.near_confidence_threshold is None
    assert FrontEnd(rig).stereo == StereoSettings.for_rig(rig)
    assert FrontEnd(rig, distance=(6.0, 8.0)).detector.max_depth == 9.0


def _margined(image: np.ndarray, left: int, top: int) -> np.ndarray:
    out = image.copy()
    out[:, :left] = 0
    out[:top] = 0
    return out


def test_black_margins_of_a_rectification_give_no_disparity_and_leave_the_rest():
    left = random_texture()
    right = warp_to_right(left, 12.0)
    clean = compute_disparity(left, right, RANGE)
    # converging cameras: each rectified image has its own black wedge
    ml, mr = _margined(left, 0, 40), right.copy()
    mr[:, W - 70:] = 0
    dmap = compute_disparity(ml, mr, RANGE)
    blank_l, blank_r = blank_regions(ml), blank_regions(mr)
    assert blank_l[:40].all() and not blank_l[60:].any() and blank_r[:, W - 70:].all()
    assert np.isnan(dmap.disparity[blank_l]).all() and (dmap.confidence[blank_l] == 0).all()
    # a pixel whose partner lies in the right image's margin has no disparity either
    partner_blank = np.zeros((H, W), bool)
    partner_blank[:, W - 70 + 12:] = True
    assert np.isnan(dmap.disparity[partner_blank]).mean() > 0.999  # but a stray false match elsewhere
    # away from the margins the disparity is that of the clean pair
    away = interior() & ~blank_l & ~partner_blank
    away[:, W - 100:] = False
    same = np.isclose(dmap.disparity[away], clean.disparity[away], equal_nan=True)
    assert same.mean() > 0.99
    # dark hair is not a margin: zero pixels count only as regions
    speckled = left.copy()
    speckled[::7, ::7] = 0
    assert blank_regions(speckled) is None and blank_regions(left) is None


# --- two sizes and windows ----------------------------------------------------------------------

def test_two_sizes_find_the_near_card_and_the_far_wall_as_one_size_does():
    left, right = layered_pair()
    one = compute_disparity(left, right, settings=StereoSettings(max_disparity=96))
    two = compute_disparity(left, right, settings=StereoSettings(max_disparity=96, full_size_range=32))
    for dmap in (one, two):
        assert (np.abs(dmap.disparity[CARD] - 60) <= 1.0).mean() >= 0.95
        assert (np.abs(dmap.disparity[WALL_ROWS] - 12) <= 0.5).mean() >= 0.95
    # The wall comes from the full-size match, to its 1/16 px; the card from half size, in 1/8 px.
    np.testing.assert_array_equal(two.disparity[WALL_ROWS], one.disparity[WALL_ROWS])
    card = two.disparity[CARD]
    assert np.allclose(card[np.isfinite(card)] * 8, np.round(card[np.isfinite(card)] * 8))
    # A full-size range that is the whole range is one size.
    whole = StereoSettings(max_disparity=96, full_size_range=96)
    assert whole.full_size_disparities == whole.num_disparities
    np.testing.assert_array_equal(compute_disparity(left, right, settings=whole).disparity, one.disparity)


def test_a_near_band_matches_the_default_range_at_full_size():
    rig = StereoRig.from_fov(640, 480)
    default = StereoSettings.for_rig(rig)
    near = StereoSettings.for_rig(rig, nearest_depth((0.4, 4.5)))
    assert default.full_size_range == 0 and default.full_size_disparities == default.num_disparities
    assert near.num_disparities > default.num_disparities
    assert near.full_size_disparities == default.num_disparities
    # Recorded before the field existed: the whole range at full size, as then.
    recorded = {k: v for k, v in near.to_dict().items() if k != "full_size_range"}
    assert StereoSettings.from_dict(recorded).full_size_disparities == near.num_disparities
    with pytest.raises(ValueError, match="full_size_range"):
        StereoSettings(full_size_range=-16)


@pytest.mark.parametrize("scale", [1, 2, 4])
def test_a_window_gets_the_disparity_of_the_whole_frame_and_nothing_outside(scale):
    left, right = layered_pair()
    window = (130, 40, 270, 200)
    dmap = window_disparity(left, right, window, 80, scale=scale)
    near_tol = 0.5 if scale == 1 else 1.0
    assert (np.abs(dmap.disparity[CARD] - 60) <= near_tol).mean() >= 0.95
    wall = np.zeros((H, W), bool)
    wall[40:55, 130:270] = wall[185:200, 130:270] = True  # the wall inside the window
    assert (np.abs(dmap.disparity[wall] - 12) <= 1.0).mean() >= 0.95
    outside = np.ones((H, W), bool)
    outside[40:200, 130:270] = False
    assert not np.isfinite(dmap.disparity[outside]).any() and not dmap.confidence[outside].any()
    assert dmap.confidence[CARD].mean() > 0.5


def test_a_window_search_leaves_most_of_what_lies_nearer_unmatched_and_drops_what_the_second_camera_misses():
    left, right = layered_pair()
    short = window_disparity(left, right, (130, 40, 270, 200), 40)  # the card at 60 lies beyond
    whole = compute_disparity(left, right, 48)  # the same card beyond a whole frame's search
    for dmap in (short, whole):
        assert np.isfinite(dmap.disparity[CARD]).mean() < 0.3
    edge = window_disparity(left, right, (3, 5, 60, 55), 30)
    assert (np.abs(edge.disparity[10:50, 20:55] - 12) <= 0.5).mean() >= 0.95
    assert not np.isfinite(edge.disparity[10:50, 3:12]).any()  # x < d: the second camera does not see it


def test_a_window_of_a_vertical_rig_is_the_turned_window_of_a_horizontal_one():
    left, right = layered_pair()
    horizontal = window_disparity(left, right, (130, 40, 270, 200), 80)
    # Turned clockwise, the second camera stands below: what a vertical rig gives.
    turn = cv2.ROTATE_90_CLOCKWISE
    vertical = window_disparity(cv2.rotate(left, turn), cv2.rotate(right, turn), (H - 200, 130, H - 40, 270), 80,
                                orientation="vertical")
    np.testing.assert_array_equal(vertical.disparity, cv2.rotate(horizontal.disparity, turn))


def test_window_disparity_refuses_bad_input():
    left, right = layered_pair()
    with pytest.raises(ValueError, match="scale"):
        window_disparity(left, right, (0, 0, 100, 100), 40, scale=3)
    with pytest.raises(ValueError, match="reach"):
        window_disparity(left, right, (0, 0, 100, 100), 0)
    with pytest.raises(ValueError, match="matching block"):
        window_disparity(left, right, (10, 10, 13, 100), 40)
