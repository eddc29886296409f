"""Lighting transfer and the model report."""

import numpy as np
import pytest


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
