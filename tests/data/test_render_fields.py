"""A rendered sample's fields: head box, class image, and the columns a shard stacks."""

from __future__ import annotations

import numpy as np
import pytest

from stereohead.data.render_fields import (
    CLASS_BODY,
    CLASS_HEAD,
    CLASS_UNLABELLED,
    REQUIRED_FIELDS,
    SAMPLE_FIELDS,
    classes_from_mask,
    head_box_from_mask,
    sample_columns,
    stack_columns,
)

H, W, LANDMARKS = 12, 16, 2


def sample(mask: np.ndarray, window=None) -> dict:
    h, w = mask.shape
    s = {"left": np.full((h, w, 3), 7, np.uint8), "right": np.full((h, w, 3), 9, np.uint8),
         "depth": np.ones((h, w), np.float32), "mask": mask, "pose": np.zeros(3, np.float32),
         "landmarks_3d": np.zeros((LANDMARKS, 3), np.float32), "landmarks_2d": np.zeros((LANDMARKS, 2), np.float32),
         "identity": 3, "lighting": "daylight", "lux": 110.0, "scenario": "portrait", "sequence": 0, "frame": 0}
    if window is not None:
        s["window"] = window
    return s


def test_head_box_is_the_masks_bounding_box_with_exclusive_ends():
    mask = np.zeros((H, W), bool)
    assert head_box_from_mask(mask).tolist() == [-1, -1, -1, -1]
    mask[2:5, 3:9] = True
    assert head_box_from_mask(mask).tolist() == [3, 2, 9, 5]


def test_classes_from_a_mask_leave_the_rest_unlabelled():
    mask = np.zeros((H, W), bool)
    mask[1:3, 1:3] = True
    classes = classes_from_mask(mask)
    assert classes.dtype == np.uint8
    assert set(np.unique(classes)) == {CLASS_HEAD, CLASS_UNLABELLED}
    assert np.array_equal(classes == CLASS_HEAD, mask)


def test_columns_hold_every_field_and_pad_windows_to_the_capacity():
    mask = np.zeros((6, 8), bool)
    mask[1:4, 2:6] = True
    cols = sample_columns([sample(mask, window=(4, 2, 12, 8))], H, W, LANDMARKS, windowed=True)
    assert set(cols) == set(SAMPLE_FIELDS)
    assert all(len(cols[k]) == 1 for k in set(SAMPLE_FIELDS))
    left, depth = cols["left"][0], cols["depth"][0]
    assert left.shape == (H, W, 3) and left[:6, :8].min() == 7 and left[6:].max() == 0
    assert np.isnan(depth[6:]).all() and not np.isnan(depth[:6, :8]).any()
    assert cols["head_box"][0].tolist() == [2, 1, 6, 4]  # in the window's own pixels
    stacked = stack_columns(cols)
    assert stacked["left"].shape == (1, H, W, 3) and stacked["window"].tolist() == [[4, 2, 12, 8]]


def test_columns_refuse_a_bad_sample_naming_it():
    mask = np.zeros((H, W), bool)
    mask[2:4, 2:4] = True
    good = sample(mask)
    for field in REQUIRED_FIELDS:
        broken = {k: v for k, v in good.items() if k != field}
        with pytest.raises(ValueError, match=field):
            sample_columns([good, broken], H, W, LANDMARKS)
    with pytest.raises(ValueError, match="head_box"):
        sample_columns([dict(good, head_box=[0, 0, 1, 1])], H, W, LANDMARKS)
    body = np.where(mask, CLASS_HEAD, CLASS_BODY).astype(np.uint8)
    body[0, 0] = CLASS_HEAD  # a head pixel outside the mask
    with pytest.raises(ValueError, match="head mask"):
        sample_columns([dict(good, classes=body)], H, W, LANDMARKS)
    with pytest.raises(ValueError, match="no window"):
        sample_columns([good], H, W, LANDMARKS, windowed=True)
    with pytest.raises(ValueError, match="full frames"):
        sample_columns([dict(good, window=(0, 0, W, H))], H, W, LANDMARKS)
