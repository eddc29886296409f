"""Fusion of the depth channel over a sequence: noise reduction, robustness, contour, reset."""

import numpy as np
import pytest

from stereohead.frontend.fusion import PatternFusion
from stereohead.frontend.pattern import HEAD_DEPTH_RANGE_M, PATTERN_HEIGHT, PATTERN_WIDTH


def _head():
    """A still head's depth channel: an ellipse of cells, 0.9 at the centre falling to 0.6."""
    yy, xx = np.mgrid[0:PATTERN_HEIGHT, 0:PATTERN_WIDTH]
    r2 = ((yy - 15.5) / 13) ** 2 + ((xx - 11.5) / 10) ** 2
    return np.where(r2 < 1, 0.9 - 0.3 * r2, 0.0).astype(np.float32)


def test_fusion_divides_the_noise_of_a_still_head_by_sqrt_n():
    truth = _head()
    head = truth > 0
    rng = np.random.default_rng(0)
    sigma = 0.02 / HEAD_DEPTH_RANGE_M / 4  # 5 mm of stereo noise per cell, in channel units
    for n in (4, 9, 16):
        fusion = PatternFusion(window=n)
        errors = []
        for frame in range(n + 20):
            noisy = np.where(head, truth + rng.normal(0, sigma, truth.shape), 0).astype(np.float32)
            fused = fusion.update(noisy)
            if frame >= n:  # a full window
                errors.append((fused - truth)[head])
        ratio = sigma / np.std(np.concatenate(errors))
        assert ratio == pytest.approx(np.sqrt(n), rel=0.15), (n, ratio)


def test_one_bad_frame_is_left_out_and_the_contour_is_the_current_one():
    truth = _head()
    fusion = PatternFusion(window=5)
    for _ in range(4):
        fusion.update(truth)
    bad = truth.copy()
    bad[truth > 0] += 0.3  # e.g. an anchor 7.5 cm off
    fused = fusion.update(bad)
    np.testing.assert_allclose(fused, truth, atol=1e-6)
    # A cell that left the head in this frame is background, whatever the history says.
    shrunk = truth.copy()
    shrunk[:, :6] = 0
    assert not fusion.update(shrunk)[:, :6].any()


def test_whole_patterns_fuse_only_the_depth_channel_and_reset_forgets():
    truth = _head()
    gray = np.random.default_rng(1).uniform(0, 1, truth.shape).astype(np.float32) * (truth > 0)
    fusion = PatternFusion(window=3)
    first = fusion.update(np.stack([truth, gray]))
    assert first.shape == (2, PATTERN_HEIGHT, PATTERN_WIDTH) and len(fusion) == 1
    moved = np.stack([np.where(truth > 0, truth + 0.01, 0), gray[::-1]]).astype(np.float32)
    fused = fusion.update(moved)
    head = truth > 0
    np.testing.assert_allclose(fused[0][head], truth[head] + 0.005, atol=1e-6)
    np.testing.assert_array_equal(fused[1], gray[::-1])
    fusion.reset()
    assert len(fusion) == 0
    np.testing.assert_array_equal(fusion.update(moved), moved)
    np.testing.assert_array_equal(PatternFusion(window=1).update(moved), moved)


def test_bad_arguments_are_named():
    with pytest.raises(ValueError, match="window must be an int >= 1"):
        PatternFusion(window=0)
    with pytest.raises(ValueError, match="reject_m"):
        PatternFusion(reject_m=-1)
    with pytest.raises(ValueError, match=r"pattern must be \(32, 24\)"):
        PatternFusion().update(np.zeros((24, 32), np.float32))
