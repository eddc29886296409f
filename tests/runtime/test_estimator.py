"""The full estimator, `stereohead estimate` and `stereohead validate` on small renders of their own."""

import copy
import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from stereohead import Estimator
from stereohead.cli import main
from stereohead.data.renders import open_dataset
from stereohead.eval.frames import GROUPS, FrameRecords, summarize_frames
from stereohead.eval.gate import Thresholds, check_identities, training_identities, validate_model
from stereohead.frontend.detect.base import box_iou
from stereohead.frontend.stereo import StereoSettings, nearest_depth
from stereohead.frontend.track import TrackSettings
from stereohead.live.outputs import run_estimator
from stereohead.live.sources import DatasetFrames, Frame, FrameSource
from stereohead.model.loading import load_model
from stereohead.model.validation import NotValidatedError, check_validated, rig_differences
from stereohead.rig import StereoRig
from stereohead.runtime.estimator import (
    CSV_COLUMNS,
    model_pattern_anchor,
    model_stereo_settings,
    resolve_model_dir,
)


@pytest.fixture(scope="module")
def renders(render_small, tmp_path_factory) -> Path:
    """Two 6-frame sequences of unseen people, 160x120 at 4 spp (small, fast heads)."""
    return render_small(tmp_path_factory.mktemp("est") / "renders", n=12, identities="900:903", sequence_length=6,
                        lighting="daylight,neon", shard_size=6)


def _read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# --------------------------------------------------------------------------- the estimator


def test_estimator_answers_what_its_own_front_end_and_network_give(renders, model_dir):
    ds = open_dataset(renders)
    model = load_model(model_dir)
    est = Estimator(ds, model, filter=False, backend="torch")
    found = 0
    for i in range(len(ds)):
        s = ds[i]
        r = est.process(s.left, s.right)
        assert set(r.timings) == {"alignment", "disparity", "detection", "pattern", "network", "filter"}
        assert r.ms >= sum(r.timings.values()) * 0.99
        if not r.found:
            assert np.isnan(r.raw).all() and math.isnan(r.pan) and r.box is None
            continue
        front = est.frontend.process(s.left, s.right)  # the same front end, run again: same pattern
        np.testing.assert_array_equal(front.pattern, r.frontend.pattern)
        np.testing.assert_allclose(r.raw, model.predict(front.pattern)[0], atol=1e-9)
        np.testing.assert_array_equal(r.angles, r.raw)  # no filter: the frame's own angles
        assert r.box[0] < r.box[2] and r.box[1] < r.box[3]
        if box_iou(r.box, s.head_box) >= 0.5:
            found += 1
            assert abs(r.depth - np.median(s.depth[s.mask])) < 0.25  # the head's depth, from stereo
    assert found >= 6  # the detector finds most of these heads


def test_onnx_backend_agrees_with_pytorch(renders, model_dir):
    ds = open_dataset(renders)
    a = Estimator.load(model_dir, ds, filter=False, backend="torch")
    b = Estimator.load(model_dir, ds, filter=False, backend="onnx")
    assert (a.backend, b.backend) == ("torch", "onnx")
    for i in range(4):
        s = ds[i]
        ra, rb = a.process(s.left, s.right), b.process(s.left, s.right)
        assert ra.found == rb.found
        np.testing.assert_allclose(ra.raw, rb.raw, atol=b.model.onnx_tolerance_deg)


def test_no_head_is_an_answer_and_wrong_sizes_are_refused(renders, model_dir):
    ds = open_dataset(renders)
    est = Estimator.load(model_dir, ds)
    blank = np.full((ds.rig.height, ds.rig.width, 3), 128, np.uint8)
    r = est.process(blank, blank)
    assert not r.found and not r.predicted and math.isnan(r.pan) and r.row(0)["pan"] == ""
    with pytest.raises(ValueError, match="rig's calibration is for 160x120"):
        est.process(np.zeros((240, 320, 3), np.uint8), np.zeros((240, 320, 3), np.uint8))


def test_kalman_bridges_a_lost_frame_as_predicted(renders, model_dir):
    ds = open_dataset(renders)
    est = Estimator.load(model_dir, ds)
    blank = np.full((ds.rig.height, ds.rig.width, 3), 128, np.uint8)
    s = ds[0]
    seen = [est.process(ds[i].left, ds[i].right) for i in range(3)]
    assert any(r.found for r in seen)
    lost = est.process(blank, blank)
    assert not lost.found and lost.predicted and np.isfinite(lost.angles).all()
    est.reset()
    assert not est.process(blank, blank).predicted
    assert s.sequence == ds[5].sequence


def test_model_records_the_stereo_settings_of_its_training_patterns():
    full = StereoSettings(block_size=7).to_dict()
    meta = {"training": {"data": [{"settings": {"stereo": full}}, {"settings": {"stereo": full}}]}}
    assert model_stereo_settings(meta) == StereoSettings(block_size=7)
    meta["training"]["data"][1]["settings"]["stereo"] = {**full, "block_size": 5}
    assert model_stereo_settings(meta) is None  # mixed: the defaults are used
    assert model_stereo_settings({"training": {"members": [{"data": [{"settings": {"stereo": full}}]}]}}) == \
        StereoSettings(block_size=7)
    pattern = {"height": 32, "width": 24}
    assert model_pattern_anchor({"training": {"data": [{"settings": {"pattern": {**pattern, "anchor": "median"}}}]}}) \
        == "median"
    assert model_pattern_anchor({"training": {"data": [{"settings": {"pattern": pattern}}]}}) == "percentile"
    assert model_pattern_anchor({"training": {}}) is None


# --------------------------------------------------------------------------- stereohead estimate


def test_estimate_command_writes_one_row_per_frame_and_a_video(renders, model_dir, tmp_path):
    out, video = tmp_path / "poses.csv", tmp_path / "poses.mp4"
    assert main(["estimate", str(renders), "--model", str(model_dir), "--out", str(out), "--video", str(video),
                 "--quiet"]) == 0
    rows = _read_csv(out)
    assert [r["frame"] for r in rows] == [str(i) for i in range(12)]
    assert list(rows[0]) == list(CSV_COLUMNS)
    assert video.stat().st_size > 1000
    import cv2

    cap = cv2.VideoCapture(str(video))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 12
    plain = tmp_path / "plain.csv"
    assert main(["estimate", str(renders), "--model", str(model_dir), "--out", str(plain), "--filter", "none",
                 "--quiet"]) == 0
    for r in _read_csv(plain):
        assert r["pan"] == r["raw_pan"] and r["predicted"] == "0"
    # Without the filter the head is not followed either (each frame alone), unless asked for.
    untracked, tracked = tmp_path / "untracked.csv", tmp_path / "tracked.csv"
    for path, track in ((untracked, "off"), (tracked, "on")):
        assert main(["estimate", str(renders), "--model", str(model_dir), "--out", str(path), "--filter", "none",
                     "--track", track, "--quiet"]) == 0
    def answers(path):  # all but the time a frame took
        return [{k: v for k, v in row.items() if k != "ms"} for row in _read_csv(path)]

    assert answers(untracked) == answers(plain)
    assert len(_read_csv(tracked)) == 12
    # Renders of an ideal camera are rectified exactly: undoing no residual changes no answer.
    unaligned = tmp_path / "unaligned.csv"
    assert main(["estimate", str(renders), "--model", str(model_dir), "--out", str(unaligned), "--filter", "none",
                 "--no-align-rows", "--quiet"]) == 0
    assert answers(unaligned) == answers(plain)
    # Another head detector: each frame of its own (the net does not search windows), and following
    # the head with it is refused in one line.
    net = tmp_path / "net.csv"
    assert main(["estimate", str(renders), "--model", str(model_dir), "--out", str(net), "--detector", "net",
                 "--quiet"]) == 0
    assert len(_read_csv(net)) == 12
    assert main(["estimate", str(renders), "--model", str(model_dir), "--out", str(net), "--detector", "net",
                 "--track", "on", "--quiet"]) == 2


def test_estimate_on_image_files_and_the_cog_method(renders, tmp_path):
    import cv2

    ds = open_dataset(renders)
    for i in range(3):
        s = ds[i]
        cv2.imwrite(str(tmp_path / f"left{i}.png"), s.left[..., ::-1])
        cv2.imwrite(str(tmp_path / f"right{i}.png"), s.right[..., ::-1])
    out = tmp_path / "cog.csv"
    assert main(["estimate", "--left", str(tmp_path / "left*.png"), "--right", str(tmp_path / "right*.png"),
                 "--rig", str(renders), "--method", "cog", "--out", str(out), "--quiet"]) == 0
    rows = _read_csv(out)
    assert len(rows) == 3 and all(r["tilt"] == "" for r in rows)  # cog: pan only


def test_estimate_refuses_bad_input_with_one_line(renders, model_dir, tmp_path, capsys):
    import cv2

    cases = []
    assert main(["estimate", str(tmp_path / "missing"), "--model", str(model_dir)]) == 2
    cases.append("no dataset folder")
    for i in range(2):
        cv2.imwrite(str(tmp_path / f"l{i}.png"), np.zeros((120, 160, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "r0.png"), np.zeros((120, 160, 3), np.uint8))
    assert main(["estimate", "--left", str(tmp_path / "l*.png"), "--right", str(tmp_path / "r*.png"),
                 "--rig", str(renders), "--model", str(model_dir)]) == 2
    cases.append("2 left images but 1 right")
    cv2.imwrite(str(tmp_path / "r1.png"), np.zeros((100, 160, 3), np.uint8))
    out = tmp_path / "sizes.csv"
    assert main(["estimate", "--left", str(tmp_path / "l*.png"), "--right", str(tmp_path / "r*.png"),
                 "--rig", str(renders), "--model", str(model_dir), "--out", str(out), "--quiet"]) == 2
    cases.append("pair 1: l1.png is 160x120 but r1.png is 160x100")
    assert len(_read_csv(out)) == 1  # the frame before it is kept
    big = tmp_path / "big"
    big.mkdir()
    for side in ("l", "r"):
        cv2.imwrite(str(big / f"{side}0.png"), np.zeros((240, 320, 3), np.uint8))
    assert main(["estimate", "--left", str(big / "l*.png"), "--right", str(big / "r*.png"), "--rig", str(renders),
                 "--model", str(model_dir), "--out", str(tmp_path / "x.csv"), "--quiet"]) == 2
    cases.append("calibration is for 160x120")
    other = tmp_path / "other-size-model"
    other.mkdir()
    meta = json.loads((model_dir / "model.json").read_text())
    meta["inputs"]["height"] = 16
    (other / "model.json").write_text(json.dumps(meta))
    (other / "model.safetensors").write_bytes((model_dir / "model.safetensors").read_bytes())
    assert main(["estimate", str(renders), "--model", str(other)]) == 2
    cases.append("patterns of 16x24")
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("stereohead estimate: error:")]
    assert len(lines) == len(cases)
    for line, expected in zip(lines, cases):
        assert expected in line, line
    assert "Traceback" not in err


class _InterruptedSource(FrameSource):
    def __init__(self, ds, stop_after):
        self.ds, self.stop_after, self.rig = ds, stop_after, ds.rig

    def __len__(self):
        return len(self.ds)

    def __iter__(self):
        for i in range(len(self.ds)):
            if i == self.stop_after:
                raise KeyboardInterrupt
            s = self.ds[i]
            yield Frame(i, s.left, s.right, s.sequence)


def test_ctrl_c_leaves_a_valid_csv_of_the_frames_done(renders, model_dir, tmp_path):
    ds = open_dataset(renders)
    est = Estimator.load(model_dir, ds)
    out = tmp_path / "cut.csv"
    stats = run_estimator(est, _InterruptedSource(ds, 4), out, video=tmp_path / "cut.mp4", progress=False)
    assert stats["interrupted"] and stats["frames"] == 4
    rows = _read_csv(out)
    assert [r["frame"] for r in rows] == ["0", "1", "2", "3"] and all(len(r) == len(CSV_COLUMNS) for r in rows)
    import cv2

    assert int(cv2.VideoCapture(str(tmp_path / "cut.mp4")).get(cv2.CAP_PROP_FRAME_COUNT)) == 4
    assert len(DatasetFrames(renders)) == 12


# --------------------------------------------------------------------------- validation


def test_summary_counts_frames_without_an_answer_as_failures():
    truth = np.zeros((4, 3))
    estimate = np.array([[5.0, 1, 0], [15.0, -1, 0], [np.nan] * 3, [-30.0, 2, 0]])
    rec = FrameRecords(truth=truth, estimate=estimate, raw=estimate.copy(),
                       found=np.array([True, True, False, True]), predicted=np.zeros(4, bool),
                       iou=np.array([0.8, 0.7, 0.0, 0.2]), ray=np.zeros((4, 2)), ms=np.full(4, 10.0),
                       timings={"disparity": np.full(4, 6.0), "network": np.full(4, 4.0)},
                       labels={g: np.array(["a", "a", "b", "b"]) for g in GROUPS},
                       sequence=np.array([0, 0, 0, 0]), is_sequence=np.ones(4, bool), datasets=["a", "b"])
    m = summarize_frames(rec)
    assert m["n_frames"] == 4 and m["n_answered"] == 3
    assert m["pan_mae"] == pytest.approx((5 + 15 + 30) / 3) and m["tilt_mae"] == pytest.approx(4 / 3)
    assert m["drr10"] == 0.25 and m["drr20"] == 0.5          # the frame without an answer fails both
    assert m["detection_rate"] == 0.5 and m["false_detection_rate"] == 0.25 and m["miss_rate"] == 0.25
    assert m["groups"]["lighting"]["b"]["n_frames"] == 2 and m["groups"]["lighting"]["b"]["pan_mae"] == 30
    assert m["sequences"]["kalman"]["jitter_pan"] == pytest.approx(10.0)  # |15 - 5|; NaN neighbours skipped
    assert m["speed"]["frames_per_s"] == pytest.approx(100.0) and m["speed"]["share"]["disparity"] == 0.6


def test_validate_passes_records_and_the_record_gates_camera_use(renders, model_dir, tmp_path):
    import shutil

    model = tmp_path / "m"
    shutil.copytree(model_dir, model)
    with pytest.raises(NotValidatedError, match="stereohead validate"):
        check_validated(model)
    lax = Thresholds(max_pan_mae=180, max_tilt_mae=90, min_detection=0.0)
    result = validate_model(model, [renders], tmp_path / "report", lax, progress=False)
    assert result.passed and result.record_path == model / "validation.json"
    metrics = json.loads((tmp_path / "report" / "metrics.json").read_text())
    for key in ("pan_mae", "tilt_mae", "roll_mae", "drr10", "drr20", "detection_rate", "n_frames"):
        assert key in metrics and all(key in g for g in metrics["groups"]["lighting"].values())
    assert metrics["n_frames"] == 12 and "kalman" in metrics["sequences"]
    assert {p.name for p in (tmp_path / "report").iterdir()} >= {"metrics.json", "report.md", "errors.png",
                                                                 "groups.png"}
    record = check_validated(model)
    weights = json.loads((model / "model.json").read_text())["weights"]["sha256"]
    assert record["model_weights_sha256"] == weights and record["thresholds"]["min_detection"] == 0.0
    assert [d["path"] for d in record["datasets"]] == [renders.name]  # its name, not the machine's path
    ds = open_dataset(renders)
    assert rig_differences(record, ds.rig) == []
    from dataclasses import replace

    far = replace(ds.rig, baseline=ds.rig.baseline * 1.5)
    assert any("baseline" in line for line in rig_differences(record, far))
    (model / "model.safetensors").write_bytes(b"other weights")  # the record no longer covers the folder
    meta = json.loads((model / "model.json").read_text())
    meta["weights"]["sha256"] = "0" * 64
    (model / "model.json").write_text(json.dumps(meta))
    with pytest.raises(NotValidatedError, match="other weights"):
        check_validated(model)


def test_validate_command_fails_with_exit_1_and_refuses_known_people(renders, model_dir, tmp_path, capsys):
    import shutil

    model = tmp_path / "m"
    shutil.copytree(model_dir, model)
    assert main(["validate", str(model), "--data", str(renders), "--max-pan-mae", "0.001", "--quiet",
                 "--report", str(tmp_path / "r")]) == 1
    assert not (model / "validation.json").exists() and (tmp_path / "r" / "report.md").is_file()
    assert "FAILED: pan_mae" in capsys.readouterr().out
    meta = json.loads((model / "model.json").read_text())
    assert training_identities(meta) == set(range(8))
    meta["training"]["train_identities"] = [900, 901]
    (model / "model.json").write_text(json.dumps(meta))
    assert main(["validate", str(model), "--data", str(renders), "--quiet"]) == 2
    assert "overlap the model's training identities (900, 901)" in capsys.readouterr().err
    with pytest.raises(ValueError, match="records no training identities"):
        check_identities({"training": {}}, [open_dataset(renders)])
    toml = tmp_path / "t.toml"
    toml.write_text("[thresholds]\nmax_pan_mae = 5\nmax_roll = 3\n")
    with pytest.raises(ValueError, match="unknown threshold"):
        Thresholds.from_toml(toml)


def test_validate_gates_each_set_by_its_own_thresholds(renders, model_dir, tmp_path):
    import shutil

    model = tmp_path / "m"
    shutil.copytree(model_dir, model)
    with pytest.raises(ValueError, match="the thresholds name elsewhere, not among the datasets"):
        validate_model(model, [renders], tmp_path / "r0", {"elsewhere": Thresholds()}, progress=False)
    strict = {renders.name: Thresholds(max_pan_mae=0.001)}
    result = validate_model(model, [renders], tmp_path / "r1", strict, progress=False)
    assert not result.passed and result.failures[0].startswith(f"{renders.name}: pan_mae")
    assert result.record_path is None and not (model / "validation.json").exists()
    lax = {renders.name: Thresholds(max_pan_mae=180, max_tilt_mae=90, min_detection=0.0)}
    result = validate_model(model, [renders], tmp_path / "r2", lax, progress=False, suite=4)
    record = check_validated(model)
    assert result.passed and record["suite"] == 4
    assert record["thresholds"] == {renders.name: {"max_pan_mae": 180, "max_tilt_mae": 90, "min_detection": 0.0,
                                                   "max_false_detection": 1.0}}
    assert record["by_dataset"][renders.name]["n_frames"] == 12
    assert record["by_dataset"][renders.name]["pan_mae"] == pytest.approx(result.metrics["pan_mae"])  # one dataset
    metrics = json.loads((tmp_path / "r2" / "metrics.json").read_text())
    assert metrics["sets"] == {renders.name: {"passed": True, "failures": []}}


def test_default_suite_renders_unseen_people_once(mi, tmp_path):
    from stereohead.eval.suite import SUITE, render_suite

    small = {"n": 1, "spp": 2, "head_detail": "test"}
    paths = render_suite(tmp_path / "suite", progress=False, **small)
    assert [p.name for p in paths] == list(SUITE)
    for p, settings in zip(paths, SUITE.values()):
        ds = open_dataset(p)
        assert len(ds) == 1 and ds.manifest["settings"]["identities"] == [1000, 1020]
        assert ds.manifest["settings"]["scenario"] == [settings["scenario"]]
        assert ds.manifest["settings"].get("camera", "ideal") == settings.get("camera", "ideal")
        assert (ds.rig.width, ds.rig.height) == tuple(int(v) for v in settings["resolution"].split("x"))
    stamp = [(p / "manifest.json").stat().st_mtime_ns for p in paths]
    assert render_suite(tmp_path / "suite", progress=False, **small) == paths   # cached: nothing rendered again
    assert [(p / "manifest.json").stat().st_mtime_ns for p in paths] == stamp


def test_the_recommended_model_ships_in_the_package_and_loads():
    import stereohead
    from stereohead.runtime.estimator import RECOMMENDED_MODEL, resolve_model_dir

    folder = resolve_model_dir(None)
    assert folder == RECOMMENDED_MODEL == Path(stereohead.__file__).parent / "pretrained" / "recommended"
    record = check_validated(folder)  # ships with a passing validation record for its own weights
    assert record["passed"] is True
    model = load_model(folder)
    patterns = np.full((2, len(model.channels), 32, 24), 0.5, np.float32)
    assert model.predict(patterns).shape == (2, 3)


def _with_recorded_stereo(model, stereo):
    """The same nets, their training patterns recorded as matched with ``stereo``."""
    from stereohead.model.loading import PoseModel

    metadata = copy.deepcopy(model.metadata)
    for data in metadata["training"]["data"]:
        data["settings"]["stereo"] = stereo.to_dict()
    return PoseModel(model.net, metadata)


def test_a_near_band_keeps_the_models_own_range_at_full_size():
    rig = StereoRig.from_fov(640, 480)
    shipped = load_model(resolve_model_dir(None))
    # a model trained on far heads only: its patterns matched over the range heads 1.5 m away need
    far = StereoSettings.for_rig(rig, 1.5)
    model = _with_recorded_stereo(shipped, far)
    recorded = model_stereo_settings(model.metadata)
    assert recorded == far
    stereo = Estimator(rig, model, backend="torch", distance=(0.4, 4.5)).frontend.stereo
    assert stereo.max_disparity >= rig.disparity_focal * rig.baseline / nearest_depth((0.4, 4.5))
    assert stereo.full_size_disparities == recorded.num_disparities < stereo.num_disparities
    # The band its training renders had needs no more than it recorded: all at full size, as in training.
    assert Estimator(rig, model, backend="torch", distance=(1.5, 4.5)).frontend.stereo == recorded
    # The recommended model was trained at every distance: given no band, its estimator searches
    # that band with the matcher its patterns were made with.
    own = Estimator.load(None, rig, report=lambda message: None).frontend.stereo
    assert own == model_stereo_settings(shipped.metadata)
    assert own.max_disparity >= rig.disparity_focal * rig.baseline / nearest_depth((0.4, 4.5))


def test_the_estimator_follows_the_head_in_frame_sequences_and_not_frame_by_frame():
    rig = StereoRig.from_fov(320, 240)
    assert Estimator(rig, method="cog").frontend.track == TrackSettings()
    assert Estimator(rig, method="cog", filter=False).frontend.track is None
    assert Estimator(rig, method="cog", filter=False, track=True).frontend.track == TrackSettings()
    assert Estimator(rig, method="cog", detector="skin").frontend.track is None  # it cannot search a window
    with pytest.raises(ValueError, match="cannot search a window"):
        Estimator(rig, method="cog", detector="skin", track=True)


def test_a_recorded_ray_share_comes_off_the_nets_answer_by_the_boxs_angles(renders, model_dir):
    from stereohead.frontend.aim import box_ray_angles

    ds = open_dataset(renders)
    model = load_model(model_dir)
    shared = model.with_inference(ray_share=(0.5, -0.25))
    assert shared.ray_share == (0.5, -0.25) and model.ray_share == (0.0, 0.0)
    plain, corrected = (Estimator(ds, m, filter=False, backend="torch") for m in (model, shared))
    compared = 0
    for i in range(len(ds)):
        s = ds[i]
        a, b = plain.process(s.left, s.right), corrected.process(s.left, s.right)
        assert a.found == b.found
        if a.found:
            azimuth, elevation = box_ray_angles(ds.rig, a.box)
            np.testing.assert_allclose(b.raw, a.raw - [0.5 * azimuth, -0.25 * elevation, 0.0], atol=1e-9)
            compared += 1
    assert compared >= 6


def test_a_ray_share_is_saved_with_the_model_and_a_bad_one_refused(model_dir, tmp_path):
    from stereohead.model.folder import ModelFormatError
    from stereohead.train.io import save_model

    out = save_model(load_model(model_dir).with_inference(ray_share=(0.42, 0.2)), tmp_path / "m")
    assert load_model(out).ray_share == (0.42, 0.2)
    assert "ray share +0.42 / +0.20" in repr(load_model(out))
    meta = json.loads((out / "model.json").read_text())
    for bad in ({"pan": 1.5}, {"pan": "0.4"}, {"yaw": 0.1}, [0.4, 0.2]):
        meta["inference"]["ray_share"] = bad
        (out / "model.json").write_text(json.dumps(meta))
        with pytest.raises(ModelFormatError, match="ray_share"):
            load_model(out)
    with pytest.raises(ValueError, match="ray_share pan"):
        load_model(model_dir).with_inference(ray_share=(float("nan"), 0.0))
