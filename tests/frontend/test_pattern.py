"""Pattern extraction: geometry of the crop, depth and gray normalisation, layout."""

import numpy as np
import pytest

from stereohead.frontend.pattern import (
    ANCHORS,
    CHANNELS,
    DEFAULT_ANCHOR,
    HEAD_DEPTH_RANGE_M,
    KINDS,
    MEDIAN_ANCHOR_OFFSET_M,
    PATTERN_ASPECT,
    PATTERN_HEIGHT,
    PATTERN_WIDTH,
    check_kind,
    equalize_histogram,
    extract_pattern,
    pattern_box,
    select_channels,
)


def _scene(z_nose=1.0, offset=0, shape=(120, 160)):
    """A hemisphere head (radius 0.09 m at depth z_nose + r) on a wall 1.5 m behind, textured."""
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w]
    cx, cy, r_px = 80, 60, 30
    r2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / r_px ** 2
    inside = r2 < 1
    radius = 0.09
    depth = np.full(shape, z_nose + 1.5, np.float32)
    depth[inside] = (z_nose + radius - radius * np.sqrt(1 - r2[inside])).astype(np.float32)
    rng = np.random.default_rng(0)
    gray = rng.integers(30, 200, shape).astype(np.int32) + offset
    image = np.repeat(np.clip(gray, 0, 255).astype(np.uint8)[..., None], 3, axis=2)
    return image, depth, np.array([cx - r_px, cy - r_px, cx + r_px, cy + r_px])


def test_pattern_box_has_pattern_aspect_and_contains_the_box():
    for box in ([10, 20, 40, 100], [0, 0, 90, 30], [5, 5, 29, 37]):
        grown = pattern_box(np.array(box))
        w, h = grown[2] - grown[0], grown[3] - grown[1]
        assert w / h == pytest.approx(PATTERN_ASPECT)
        assert grown[0] <= box[0] and grown[1] <= box[1] and grown[2] >= box[2] and grown[3] >= box[3]
        assert (grown[0] + grown[2]) / 2 == pytest.approx((box[0] + box[2]) / 2)
    with pytest.raises(ValueError, match="empty"):
        pattern_box(np.array([5, 5, 5, 9]))


def test_equalized_histogram_is_uniform_and_ignores_monotone_changes():
    rng = np.random.default_rng(1)
    values = rng.normal(100, 5, 768)
    eq = equalize_histogram(values)
    assert eq.min() > 0 and eq.max() < 1
    # uniform: every decile holds a tenth of the values
    counts, _ = np.histogram(eq, bins=10, range=(0, 1))
    assert np.all(np.abs(counts - 76.8) <= 1)
    np.testing.assert_allclose(equalize_histogram(3 * values + 7), eq)
    np.testing.assert_allclose(equalize_histogram(np.exp(values / 50)), eq)
    # ties share the centre of their cumulative share
    np.testing.assert_allclose(equalize_histogram(np.array([1, 1, 2, 2])), [0.25, 0.25, 0.75, 0.75])


def test_depth_channel_peaks_at_the_nose_and_is_zero_off_the_head():
    image, depth, box = _scene()
    p = extract_pattern(image, depth, box, "depth", anchor="percentile")
    assert p.shape == (1, PATTERN_HEIGHT, PATTERN_WIDTH) and p.dtype == np.float32
    assert p.max() == pytest.approx(1.0, abs=0.02)  # the percentile anchor is the nose tip
    row, col = np.unravel_index(np.argmax(p[0]), p[0].shape)
    assert abs(row - (PATTERN_HEIGHT - 1) / 2) <= 1.5 and abs(col - (PATTERN_WIDTH - 1) / 2) <= 1.5
    # the wall 1.5 m behind is not head; the hemisphere's rim (0.09 m back) maps to 1 - 0.09 / range
    assert p[0, 0, 0] == 0 and p[0, -1, -1] == 0
    head = p[0] > 0
    assert p[0][head].min() >= 1 - 0.09 / HEAD_DEPTH_RANGE_M - 0.03
    # Every anchor only moves the depth channel by a constant over the head (cells the nose
    # percentile clips at 1 aside), and the default one puts 1 at MEDIAN_ANCHOR_OFFSET_M in
    # front of the head samples' median.
    for anchor in ANCHORS:
        q = extract_pattern(image, depth, box, "depth", anchor=anchor)
        assert ((q[0] > 0) == head).all()
        shift = (q[0] - p[0])[head & (p[0] < 1)]
        assert np.ptp(shift) < 1e-5 and q.max() <= 1.0, anchor
    default = extract_pattern(image, depth, box, "depth")
    z_head = depth[depth < 1.3]  # the hemisphere's pixels
    nose = 1 - (depth.min() - (np.median(z_head) - MEDIAN_ANCHOR_OFFSET_M)) / HEAD_DEPTH_RANGE_M
    assert DEFAULT_ANCHOR == "median" and default.max() == pytest.approx(nose, abs=0.02)
    with pytest.raises(ValueError, match="unknown depth anchor 'tip'"):
        extract_pattern(image, depth, box, anchor="tip")


def test_robust_anchor_moves_less_with_stereo_noise_than_the_nose_percentile():
    image, depth, box = _scene()
    rng = np.random.default_rng(5)
    errors = {a: [] for a in ANCHORS}
    for _ in range(10):
        # Stereo-like noise: 1 cm per pixel, correlated over a few pixels, plus 2 % outliers.
        noise = rng.normal(0, 0.01, depth.shape)
        noise = (noise + np.roll(noise, 1, 0) + np.roll(noise, 1, 1) + np.roll(noise, (1, 1), (0, 1))) / 2
        outliers = rng.random(depth.shape) < 0.02
        noisy = (depth + noise + outliers * rng.normal(0, 0.05, depth.shape)).astype(np.float32)
        for a in ANCHORS:
            clean = extract_pattern(image, depth, box, "depth", anchor=a)[0]
            stereo = extract_pattern(image, noisy, box, "depth", anchor=a)[0]
            both = (clean > 0) & (stereo > 0)
            errors[a].append(np.abs(stereo[both] - clean[both]).mean() * HEAD_DEPTH_RANGE_M)
    mean = {a: np.mean(e) for a, e in errors.items()}
    # The median of all head samples averages the noise out; the nose percentile picks its tail.
    assert mean["median"] < 0.5 * mean["percentile"], mean
    assert mean["median"] == min(mean.values()), mean


def test_patterns_do_not_depend_on_distance_offset_or_brightness():
    image, depth, box = _scene(z_nose=1.0)
    far_image, far_depth, _ = _scene(z_nose=1.7, offset=25)
    near = extract_pattern(image, depth, box)
    far = extract_pattern(far_image, far_depth, box)
    np.testing.assert_allclose(near[0], far[0], atol=1e-5)  # depth relative to the nose tip
    np.testing.assert_allclose(near[1], far[1], atol=1e-6)  # equalised gray: brightness offset gone


def test_kinds_share_one_layout_depth_first():
    image, depth, box = _scene()
    both = extract_pattern(image, depth, box, "depth+gray")
    assert KINDS["depth+gray"] == CHANNELS == ("depth", "gray")
    np.testing.assert_array_equal(both[0], extract_pattern(image, depth, box, "depth")[0])
    np.testing.assert_array_equal(both[1], extract_pattern(image, depth, box, "gray")[0])
    np.testing.assert_array_equal(select_channels(both[None], "gray")[0, 0], both[1])
    assert select_channels(both[None], "depth+gray").shape == (1, 2, PATTERN_HEIGHT, PATTERN_WIDTH)
    assert 0 <= both.min() and both.max() <= 1
    with pytest.raises(ValueError, match="unknown pattern kind 'rgb'"):
        check_kind("rgb")
    with pytest.raises(ValueError, match="no depth channel"):
        select_channels(both[None, 1:], "depth", stored=("gray",))


def test_box_outside_the_image_and_missing_depth_are_background():
    image, depth, box = _scene()
    shifted = box + np.array([-70, -50, -70, -50])  # mostly above-left of the image
    p = extract_pattern(image, depth, shifted)
    assert np.isfinite(p).all() and p[:, 0, 0].max() == 0
    no_depth = np.full_like(depth, np.nan)
    assert not extract_pattern(image, no_depth, box).any()
    with pytest.raises(ValueError, match="must be"):
        extract_pattern(image[:10], depth, box)


def test_each_pattern_pixel_averages_the_image_pixels_it_covers():
    image, depth, box = _scene()  # box 60 px wide: 3 x 3 image pixels per pattern pixel
    clean = extract_pattern(image, depth, box, "depth")[0]
    rng = np.random.default_rng(2)
    sigma = 0.01
    noisy = extract_pattern(image, depth + rng.normal(0, sigma, depth.shape).astype(np.float32), box, "depth")[0]
    both = (clean > 0) & (noisy > 0)
    error = (noisy[both] - clean[both]) * HEAD_DEPTH_RANGE_M   # metres
    # Averaging 9 samples divides the stereo noise by 3 (one image pixel per pattern pixel
    # would keep sigma). The noise also moves the nose tip, a common offset: std, not RMS.
    assert np.std(error) < sigma / 2
