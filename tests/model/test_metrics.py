"""Pose error metrics: signed errors, summaries, grouped tables."""

import numpy as np
import pytest

from stereohead.model.metrics import angle_errors, error_table, summarize_errors


def test_errors_are_signed_per_angle_and_summaries_match_hand_values():
    truth = np.array([[10.0, 0.0, 0.0], [-20.0, 5.0, 1.0], [0.0, 0.0, 0.0], [45.0, -30.0, 2.0]])
    predicted = truth + np.array([[2.0, -1.0, 0.0], [-4.0, 1.0, 0.0], [12.0, 0.0, 3.0], [0.0, 3.0, -3.0]])
    e = angle_errors(predicted, truth)
    np.testing.assert_allclose(e[:, 0], [2, -4, 12, 0])
    s = summarize_errors(e)
    assert s["n"] == 4
    assert s["pan_mae"] == pytest.approx(4.5)
    assert s["pan_rmse"] == pytest.approx(np.sqrt((4 + 16 + 144) / 4))
    assert s["pan_within10"] == pytest.approx(0.75)
    assert s["roll_mae"] == pytest.approx(1.5)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        angle_errors(predicted[:, :2], truth[:, :2])


def test_error_table_groups_partition_the_samples():
    rng = np.random.default_rng(0)
    e = rng.normal(0, 5, (30, 3))
    lighting = np.array(["daylight", "neon", "side-lamp"] * 10)
    rows = error_table(e, {"lighting": lighting})
    assert rows[0]["group"] == "all" and rows[0]["n"] == 30
    parts = [r for r in rows if r["group"] == "lighting"]
    assert [r["value"] for r in parts] == ["daylight", "neon", "side-lamp"]
    assert sum(r["n"] for r in parts) == 30
    # the overall MAE is the count-weighted mean of the groups' MAEs
    assert rows[0]["tilt_mae"] == pytest.approx(sum(r["tilt_mae"] * r["n"] for r in parts) / 30)
    with pytest.raises(ValueError, match="labels"):
        error_table(e, {"lux": [1, 2]})
