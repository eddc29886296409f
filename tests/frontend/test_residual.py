"""The calibration residual: measured on a pair, undone before matching (stereohead.frontend.residual)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from stereohead.frontend.pipeline import FrontEnd
from stereohead.frontend.residual import (
    CalibrationResidual,
    ResidualPool,
    estimate_residual,
    residual_warp,
    undo_residual,
)
from tests.frontend.conftest import RIG


def _with_residual(right: np.ndarray, offset: float, rotation: float) -> np.ndarray:
    """The second view as a calibration with this residual leaves it (the renderer's warp)."""
    return residual_warp(right, offset, rotation, (right.shape[1], right.shape[0]))


@pytest.mark.parametrize("offset, rotation", [(1.3, 0.15), (-0.6, -0.1), (2.0, 0.0)])
def test_the_drawn_residual_is_measured(scene, offset, rotation):
    r = estimate_residual(scene["left"], _with_residual(scene["right"], offset, rotation), 128)
    assert r.points >= 30
    assert r.row_offset_px == pytest.approx(offset, abs=0.1)
    assert r.rotation_deg == pytest.approx(rotation, abs=0.03)


def test_a_rectified_pair_measures_no_residual(scene):
    r = estimate_residual(scene["left"], scene["right"], 128)
    assert r.points >= 30
    assert r.largest_shift_px((RIG.width, RIG.height)) < 0.1


def test_a_blank_pair_measures_nothing():
    blank = np.full((240, 320), 128, np.uint8)
    assert estimate_residual(blank, blank, 64) == CalibrationResidual()


def test_undo_takes_the_residual_back_out(scene):
    moved = _with_residual(scene["right"], 1.7, 0.2)
    back = undo_residual(moved, CalibrationResidual(1.7, 0.2, 100))
    inner = (slice(20, -20), slice(20, -20))
    before = np.abs(moved[inner].astype(float) - scene["right"][inner]).mean()
    after = np.abs(back[inner].astype(float) - scene["right"][inner]).mean()
    assert after < 0.3 * before


def test_a_vertical_rig_measures_its_column_offset(scene):
    """A vertical pair is the horizontal one turned a quarter: the same residual, along the columns."""
    moved = _with_residual(scene["right"], 1.2, 0.1)
    turn = cv2.ROTATE_90_CLOCKWISE  # undone by the module's counter-clockwise turn
    r = estimate_residual(cv2.rotate(scene["left"], turn), cv2.rotate(moved, turn), 128, orientation="vertical")
    assert r.row_offset_px == pytest.approx(1.2, abs=0.1)
    assert r.rotation_deg == pytest.approx(0.1, abs=0.03)
    back = cv2.rotate(undo_residual(cv2.rotate(moved, turn), r, orientation="vertical"), cv2.ROTATE_90_COUNTERCLOCKWISE)
    inner = (slice(20, -20), slice(20, -20))
    after = np.abs(back[inner].astype(float) - scene["right"][inner]).mean()
    assert after < 0.3 * np.abs(moved[inner].astype(float) - scene["right"][inner]).mean()


def test_the_front_end_matches_the_aligned_pair(scene):
    """Rows 1.5 px apart blur the head's depth; measured and undone, it is as a rectified pair's."""
    moved = _with_residual(scene["right"], 1.5, 0.12)
    mask = scene["mask"]

    def head_depth_error(front: FrontEnd, right: np.ndarray) -> float:
        result = front.process(scene["left"], right)
        return float(np.nanmedian(np.abs(result.depth[mask] - scene["depth"][mask])))

    aligned, raw = FrontEnd(RIG), FrontEnd(RIG, align_rows=False)
    rectified = head_depth_error(raw, scene["right"])
    assert head_depth_error(raw, moved) > 2 * rectified
    assert head_depth_error(aligned, moved) < 1.5 * rectified
    result = aligned.process(scene["left"], moved)
    assert result.residual.row_offset_px == pytest.approx(1.5, abs=0.1)
    assert raw.process(scene["left"], moved).residual is None


def test_a_rectified_pair_is_matched_as_it_is(scene):
    front = FrontEnd(RIG)
    assert front.aligned(scene["right"], front.measure_residual(scene["left"], scene["right"])) is scene["right"]


def test_the_pool_stands_for_the_camera_by_the_median():
    pool = ResidualPool(size=3)
    assert pool.residual == CalibrationResidual()
    pool.update(CalibrationResidual(1.0, 0.10, 40, 1))
    pool.update(CalibrationResidual(0.0, 0.0, 0, 0))  # measured nothing: not counted
    pool.update(CalibrationResidual(1.2, 0.12, 50, 1))
    assert pool.update(CalibrationResidual(5.0, -0.3, 60, 1)) == CalibrationResidual(1.2, 0.10, 150, 3)
    assert pool.update(CalibrationResidual(1.1, 0.11, 40, 1)).row_offset_px == pytest.approx(1.2)  # 1.0 dropped
    pool.reset()
    assert pool.residual == CalibrationResidual()
    with pytest.raises(ValueError, match="size"):
        ResidualPool(size=0)


def test_the_front_end_pools_the_residual_over_a_sequence(scene):
    moved = _with_residual(scene["right"], 1.5, 0.12)
    front = FrontEnd(RIG)
    one = front.process(scene["left"], moved).residual
    two = front.process(scene["left"], moved).residual
    assert (one.frames, two.frames) == (1, 2)
    assert two.points == 2 * one.points and two.row_offset_px == pytest.approx(one.row_offset_px)
    front.reset()
    assert front.process(scene["left"], moved).residual.points == one.points


def test_the_estimator_says_when_a_rig_keeps_its_rows_apart(scene):
    from stereohead import Estimator

    moved = _with_residual(scene["right"], 1.5, 0.12)
    said = []
    est = Estimator(RIG, None, method="cog", filter=False, report=said.append)
    for _ in range(12):
        est.process(scene["left"], scene["right"])
    assert not [m for m in said if "rows" in m]
    for _ in range(20):
        est.process(scene["left"], moved)  # the pool's median moves to the drifted rig's
    assert len([m for m in said if "rows are" in m]) == 1
