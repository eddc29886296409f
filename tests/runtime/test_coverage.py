"""A model says when it runs on a camera or at a distance its training renders did not cover."""

import warnings

import numpy as np
import pytest

from stereohead import Estimator
from stereohead.errors import UserError
from stereohead.frontend.residual import CalibrationResidual
from stereohead.frontend.stereo import StereoSettings, nearest_depth
from stereohead.model.loading import load_model
from stereohead.rig import StereoRig
from stereohead.runtime.coverage import (
    FRAMES_WITHOUT_HEAD,
    RESIDUAL_FRAMES,
    CoverageMonitor,
    CoverageWarning,
    TrainedCamera,
    camera_differences,
    fov_deg,
    render_command,
)
from stereohead.runtime.estimator import RECOMMENDED_MODEL

TRAINED = StereoRig.from_fov(320, 240, 58.0, 0.09)


def _meta(rig: StereoRig, distance, scenario=("portrait",)) -> dict:
    entry = {"settings": {}, "rig": rig.to_dict(), "distance": list(distance), "scenario": list(scenario)}
    return {"training": {"data": [entry, dict(entry)]}}


def test_monitor_says_once_when_the_rows_stay_apart_over_many_pairs():
    said = []
    monitor = CoverageMonitor(TrainedCamera(None, None), TRAINED, 1.2, 5.0, 32, report=said.append)
    monitor.check_residual(None)
    monitor.check_residual(CalibrationResidual(3.0, 0.0, 400, RESIDUAL_FRAMES - 1))  # too few pairs yet
    monitor.check_residual(CalibrationResidual(0.4, 0.05, 900, 25))  # under a pixel at every corner
    assert said == []
    for _ in range(3):
        monitor.check_residual(CalibrationResidual(-1.3, 0.1, 900, 25))
    assert len(said) == 1
    assert "-1.3 px apart" in said[0] and "over 25 pairs" in said[0] and "Calibrate again" in said[0]


def test_trained_camera_reads_rig_and_band_and_joins_bands():
    meta = _meta(TRAINED, (1.7, 2.3))
    meta["training"]["data"][1] = {**meta["training"]["data"][1], "distance": [0.4, 1.2], "scenario": ["desk"]}
    trained = TrainedCamera.from_metadata(meta)
    assert trained.rig == TRAINED and trained.distance == (0.4, 2.3) and trained.scenarios == ("desk", "portrait")
    # datasets of different rigs, or unrecorded ones: no rig to compare with
    meta["training"]["data"][1]["rig"] = StereoRig.from_fov(640, 480).to_dict()
    assert TrainedCamera.from_metadata(meta).rig is None
    assert TrainedCamera.from_metadata({"training": {"data": [{"settings": {}}]}}) == TrainedCamera(None, None)


def test_camera_differences_compare_optics_not_pixels():
    # the same optics at twice the pixels is the same camera for a pattern
    assert camera_differences(TRAINED, StereoRig.from_fov(640, 480, 58.0, 0.09)) == []
    desk = StereoRig(512, 256, 387.5, 387.5, 255.5, 127.5, 0.115)
    lines = camera_differences(TRAINED, desk)
    assert any(line.startswith("baseline 0.115 m against 0.090 m trained (+28 %)") for line in lines)
    assert any("horizontal field of view 66.9 deg against 58.0 deg" in line for line in lines)
    assert abs(fov_deg(desk)[0] - 66.9) < 0.05
    assert camera_differences(TRAINED, StereoRig.from_fov(320, 240, 58.0, 0.09, "vertical"))[0].startswith(
        "vertical baseline")


def test_monitor_warns_once_per_kind_with_the_command_to_run():
    trained = TrainedCamera(TRAINED, (1.7, 2.3), ("portrait",))
    other = StereoRig(512, 256, 387.5, 387.5, 255.5, 127.5, 0.115)
    monitor = CoverageMonitor(trained, other, nearest_m=1.2, farthest_m=5.0, search_px=48, rig_path="my.json")
    with pytest.warns(CoverageWarning, match=r"stereohead render --rig my.json --scenario portrait "
                                             r"--distance 1.7:2.3") as caught:
        monitor.check_rig()
        monitor.check_rig()
    assert len(caught) == 1 and "baseline 0.115 m" in str(caught[0].message)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(3 * FRAMES_WITHOUT_HEAD):
            monitor.update(False, float("nan"))
    assert len(caught) == 1
    text = str(caught[0].message)
    assert f"first {FRAMES_WITHOUT_HEAD} pairs" in text and "depths from 1.20 m (48 px" in text
    assert "--distance LO:HI" in text
    # heads at 0.6 m, far outside the band: said once, with a band around them; a single false
    # box far off is no reason
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for depth in (2.0, 0.6, 2.0, 2.1, 0.62, 0.6, 0.61):
            monitor.update(True, depth)
        assert not caught
        for depth in (0.6, 0.63, 2.0, 0.6):
            monitor.update(True, depth)
    assert len(caught) == 1 and "5 of 8 heads were found outside" in str(caught[0].message)
    assert "at 0.60-0.62 m" in str(caught[0].message)
    assert "--scenario desk --distance 0.45:0.87" in str(caught[0].message)
    # heads inside the band say nothing
    quiet = CoverageMonitor(trained, TRAINED, 1.2, 5.0, 32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet.check_rig()
        for depth in (1.6, 2.0, 2.5):
            quiet.update(True, depth)


def test_a_validated_band_is_the_estimators_default_and_the_band_it_warns_outside():
    model = load_model(RECOMMENDED_MODEL)
    narrow = model.with_inference(distance=(2.0, 3.0))
    assert (narrow.mirror_average, narrow.shift_average) == (model.mirror_average, model.shift_average)
    assert narrow.with_inference(shift_average=0).metadata["inference"]["distance"] == [2.0, 3.0]  # kept
    own = TrainedCamera.from_metadata(model.metadata)
    assert own.distance == (0.4, 4.5)  # the recommended model's renders cover a desk to a far robot
    trained = TrainedCamera.from_metadata(narrow.metadata)
    assert trained.distance == own.distance and trained.validated == (2.0, 3.0) == trained.band
    assert "validated for heads 2-3 m away" in trained.describe()
    assert Estimator(trained.rig, narrow, backend="torch").frontend.distance == (2.0, 3.0)
    assert Estimator(trained.rig, narrow, backend="torch", distance=(0.5, 0.7)).frontend.distance == (0.5, 0.7)
    # heads inside the training band but outside the validated one are what the monitor reports
    said = []
    monitor = CoverageMonitor(trained, trained.rig, 1.2, 5.0, 48, report=said.append)
    for _ in range(6):
        monitor.update(True, 4.2)
    assert len(said) == 1 and "outside the band this model covers (2-3 m" in said[0]
    unvalidated = TrainedCamera.from_metadata(model.with_inference().metadata | {"inference": {}})
    assert unvalidated.validated is None and unvalidated.band == own.distance
    with pytest.raises(UserError, match="distance band"):
        TrainedCamera.from_metadata({**narrow.metadata, "inference": {"distance": [3.0, 2.0]}})


def test_render_command_picks_the_close_range_scenario():
    assert render_command((0.5, 0.7), "r.json") == ("stereohead render --rig r.json --scenario desk --distance 0.5:0.7 "
                                                    "--n 3000 --out data/my-camera")
    assert "--scenario portrait --distance 1.7:2.3" in render_command((1.7, 2.3))
    assert "--distance LO:HI" in render_command(None)


def test_the_recommended_model_states_its_camera_and_the_estimator_warns_on_another():
    model = load_model(RECOMMENDED_MODEL)
    trained = TrainedCamera.from_metadata(model.metadata)
    assert trained.distance == (0.4, 4.5) and trained.rig.width == 640 and trained.rig.baseline == 0.09
    # trained at every distance, a desk's included: that is the band its estimator searches by default
    assert trained.band == (0.4, 4.5)
    card = (RECOMMENDED_MODEL / "README.md").read_text()
    assert "0.4-4.5 m" in card and "0.090 m" in card and "640x480" in card
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Estimator(trained.rig, model, backend="torch")  # its own camera: no warning
    desk = StereoRig(512, 256, 387.5, 387.5, 255.5, 127.5, 0.115)
    with pytest.warns(CoverageWarning, match="trained for another camera"):
        est = Estimator(desk, model, backend="torch")
    # searches where the model's band puts heads on this rig, with the model's matcher otherwise
    assert est.frontend.stereo.max_disparity == StereoSettings.for_rig(desk, nearest_depth(trained.band)).max_disparity
    with pytest.warns(CoverageWarning):
        near = Estimator(desk, model, backend="torch", distance=(0.5, 0.7))
    assert near.frontend.stereo.max_disparity >= desk.fx * desk.baseline / 0.35
    blank = np.zeros((256, 512, 3), np.uint8)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(FRAMES_WITHOUT_HEAD):
            near.process(blank, blank)
    assert [str(w.message) for w in caught if "no head found" in str(w.message)]


def test_estimate_command_says_once_what_the_model_does_not_cover(tmp_path, capsys):
    import cv2

    from stereohead.camera.rigfile import save_rig
    from stereohead.cli import main

    rig_path = tmp_path / "desk.json"
    save_rig(rig_path, StereoRig(512, 256, 387.5, 387.5, 255.5, 127.5, 0.115))
    texture = (np.random.default_rng(0).random((256, 512)) * 255).astype(np.uint8)
    for side in ("L", "R"):
        (tmp_path / side).mkdir()
        for k in range(FRAMES_WITHOUT_HEAD + 2):
            cv2.imwrite(str(tmp_path / side / f"{k:03d}.png"), texture)
    code = main(["estimate", "--left", f"{tmp_path}/L/*.png", "--right", f"{tmp_path}/R/*.png",
                 "--rig", str(rig_path), "--out", str(tmp_path / "poses.csv"), "--quiet", "--backend", "torch"])
    assert code == 0
    err = capsys.readouterr().err.splitlines()
    warned = [line for line in err if line.startswith("stereohead estimate: warning:")]
    assert len(warned) == 2, err
    assert "trained for another camera" in warned[0] and f"--rig {rig_path} --scenario portrait" in warned[0]
    assert "no head found in the first 30 pairs" in warned[1]
    assert main(["estimate", "--left", f"{tmp_path}/L/*.png", "--right", f"{tmp_path}/R/*.png", "--rig",
                 str(rig_path), "--out", str(tmp_path / "p2.csv"), "--distance", "0.7:0.5"]) == 2
    assert "distance band 0.7:0.5: need lo:hi in metres with 0.3 <= lo < hi <= 20.0" in capsys.readouterr().err
