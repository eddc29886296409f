"""Error metrics and the model report."""

import numpy as np
import pytest

from stereohead.eval.metrics import angle_errors, error_table, summarize_errors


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


def test_lighting_transfer_splits_training_and_changed_lights():
    from stereohead.eval.lighting import format_lighting_transfer, lighting_transfer

    lighting = ["daylight"] * 3 + ["neon"] * 2 + ["side-lamp"] * 1
    pan = np.array([1.0, -2.0, 3.0, 10.0, -20.0, 40.0])
    errors = np.stack([pan, pan / 2, np.zeros(6)], axis=1)
    result = {"errors": errors, "labels": {"lighting": lighting}}
    rows = lighting_transfer({"depth": result, "mine": result}, ["daylight"])
    depth = rows[0]
    assert depth["trained"]["n"] == 3 and depth["trained"]["pan_mae"] == pytest.approx(2.0)
    assert depth["changed"]["n"] == 3 and depth["changed"]["pan_mae"] == pytest.approx(70 / 3)
    assert depth["changed"]["tilt_mae"] == pytest.approx(35 / 3)
    assert depth["per_lighting"]["neon"]["pan_mae"] == pytest.approx(15.0)
    assert depth["paper_pan"] == 9.6 and rows[1]["paper_pan"] is None
    assert "side-lamp" in format_lighting_transfer(rows)
    with pytest.raises(ValueError, match="every test frame"):
        lighting_transfer({"depth": result}, ["daylight", "neon", "side-lamp"])


def test_a_pass_never_writes_into_the_installed_package(tmp_path):
    from pathlib import Path

    import stereohead
    from stereohead.eval.gate import record_folder

    shipped = Path(stereohead.__file__).resolve().parent / "pretrained" / "recommended"
    assert record_folder(shipped, tmp_path / "report") == tmp_path / "report"
    mine = tmp_path / "my-model"
    assert record_folder(mine, tmp_path / "report") == mine
