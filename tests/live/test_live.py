"""Live estimation without hardware: video files written here from small renders, and fake cameras."""

import csv
import json
import re
import shutil
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from stereohead import Estimator
from stereohead.camera.rigfile import StereoCalibration, save_rig
from stereohead.cli import main
from stereohead.data.renders import open_dataset
from stereohead.live.capture import CaptureFrames, camera_frames, parse_devices
from stereohead.live.outputs import json_row, run_estimator
from stereohead.runtime.estimator import CSV_COLUMNS


@pytest.fixture(scope="module")
def renders(render_small, tmp_path_factory) -> Path:
    """One 6-frame sequence of an unseen person, 160x120 at 4 spp (small, fast head)."""
    return render_small(tmp_path_factory.mktemp("live") / "renders", n=6, identities="900:901", sequence_length=6,
                        lighting="daylight", shard_size=6)


@pytest.fixture(scope="module")
def validated(renders, model_dir, tmp_path_factory) -> Path:
    """The same model with a passing validation record made on the renders' rig."""
    from stereohead.eval.gate import Thresholds, validate_model

    model = tmp_path_factory.mktemp("validated") / "m"
    shutil.copytree(model_dir, model)
    lax = Thresholds(max_pan_mae=180, max_tilt_mae=90, min_detection=0.0)
    assert validate_model(model, [renders], tmp_path_factory.mktemp("report"), lax, progress=False).passed
    return model


@pytest.fixture(scope="module")
def videos(renders, tmp_path_factory) -> dict:
    """The renders as video files: lossless side-by-side (FFV1 .avi), an mp4 pair and an mp4 side by side."""
    ds = open_dataset(renders)
    folder = tmp_path_factory.mktemp("videos")
    paths = {k: folder / n for k, n in (("sbs", "sbs.avi"), ("left", "left.mp4"), ("right", "right.mp4"),
                                         ("sbs_mp4", "sbs.mp4"))}
    w, h = ds.rig.width, ds.rig.height
    writers = {"sbs": cv2.VideoWriter(str(paths["sbs"]), cv2.VideoWriter_fourcc(*"FFV1"), 25, (2 * w, h)),
               "left": cv2.VideoWriter(str(paths["left"]), cv2.VideoWriter_fourcc(*"mp4v"), 25, (w, h)),
               "right": cv2.VideoWriter(str(paths["right"]), cv2.VideoWriter_fourcc(*"mp4v"), 25, (w, h)),
               "sbs_mp4": cv2.VideoWriter(str(paths["sbs_mp4"]), cv2.VideoWriter_fourcc(*"mp4v"), 25, (2 * w, h))}
    for i in range(len(ds)):
        s = ds[i]
        left, right = s.left[..., ::-1], s.right[..., ::-1]
        pair = np.ascontiguousarray(np.hstack([left, right]))
        writers["sbs"].write(pair)
        writers["sbs_mp4"].write(pair)
        writers["left"].write(np.ascontiguousarray(left))
        writers["right"].write(np.ascontiguousarray(right))
    for wr in writers.values():
        wr.release()
    return paths


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _frames(video):
    return int(cv2.VideoCapture(str(video)).get(cv2.CAP_PROP_FRAME_COUNT))


# --------------------------------------------------------------------------- sources


def test_a_lossless_side_by_side_video_gives_the_dataset_run_exactly(renders, videos, model_dir, tmp_path):
    base, live = tmp_path / "dataset.csv", tmp_path / "video.csv"
    assert main(["estimate", str(renders), "--model", str(model_dir), "--out", str(base), "--quiet"]) == 0
    assert main(["estimate", "--side-by-side-video", str(videos["sbs"]), "--rig", str(renders), "--rectified",
                 "--model", str(model_dir), "--unvalidated", "--out", str(live), "--quiet"]) == 0
    a, b = _rows(base), _rows(live)
    assert len(a) == len(b) == 6 and any(r["found"] == "1" for r in a)
    for ra, rb in zip(a, b):
        assert {k: v for k, v in ra.items() if k != "ms"} == {k: v for k, v in rb.items() if k != "ms"}


def test_an_identity_calibration_rectifies_to_the_same_frames(renders, videos, model_dir, tmp_path):
    rig = open_dataset(renders).rig
    rig_file = save_rig(tmp_path / "rig.json", rig, StereoCalibration.from_rig(rig))
    plain = save_rig(tmp_path / "plain.json", rig)
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    common = ["--side-by-side-video", str(videos["sbs"]), "--model", str(model_dir), "--unvalidated", "--quiet"]
    assert main(["estimate", *common, "--rig", str(rig_file), "--out", str(a)]) == 0           # rectified
    assert main(["estimate", *common, "--rig", str(plain), "--rectified", "--out", str(b)]) == 0  # as they are
    strip = [{k: v for k, v in r.items() if k != "ms"} for r in _rows(a)]
    assert strip == [{k: v for k, v in r.items() if k != "ms"} for r in _rows(b)]
    assert main(["estimate", *common, "--rig", str(plain), "--out", str(tmp_path / "c.csv")]) == 2  # no calibration


def test_mp4_pair_and_side_by_side_mp4_run_every_frame(renders, videos, model_dir, tmp_path):
    pair, sbs = tmp_path / "pair.csv", tmp_path / "sbs.csv"
    common = ["--rig", str(renders), "--rectified", "--model", str(model_dir), "--unvalidated", "--quiet"]
    assert main(["estimate", "--video-pair", str(videos["left"]), str(videos["right"]), *common,
                 "--out", str(pair), "--video", str(tmp_path / "pair.mp4")]) == 0
    assert main(["estimate", "--side-by-side-video", str(videos["sbs_mp4"]), *common, "--out", str(sbs)]) == 0
    assert [r["frame"] for r in _rows(pair)] == [str(i) for i in range(6)] == [r["frame"] for r in _rows(sbs)]
    assert sum(r["found"] == "1" for r in _rows(pair)) >= 4  # mp4's losses leave the head findable
    assert _frames(tmp_path / "pair.mp4") == 6


REAL = Path("/work/shared/data/stereo-calibration")
if not REAL.is_dir():
    REAL = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "stereo-calibration"


@pytest.mark.skipif(not REAL.is_dir(), reason="the real stereo-calibration pairs (../shared/data) are not here")
def test_raw_videos_of_a_real_camera_come_out_rectified(tmp_path):
    from stereohead.live.capture import live_rig, video_pair_frames

    rig_path = tmp_path / "rig.json"
    assert main(["calibrate", "--left", str(REAL / "left*.jpg"), "--right", str(REAL / "right*.jpg"), "--board", "9x6",
                 "--square", "0.025", "--out", str(rig_path), "--quiet"]) == 0
    names = ["01", "02", "03"]
    for side in ("left", "right"):  # the raw (distorted, unrectified) images as lossless videos
        w = cv2.VideoWriter(str(tmp_path / f"{side}.avi"), cv2.VideoWriter_fourcc(*"FFV1"), 10, (640, 480))
        for n in names:
            w.write(cv2.imread(str(REAL / f"{side}{n}.jpg")))
        w.release()
    rig, calibration = live_rig(rig_path, rectified=False)
    assert calibration is not None and (rig.width, rig.height) == (640, 480)
    source = video_pair_frames(tmp_path / "left.avi", tmp_path / "right.avi", rig, calibration=calibration)
    errors, raw_errors = [], []
    for frame, n in zip(source, names):
        assert frame.left.shape == (480, 640, 3)
        found = [_corners(cv2.cvtColor(im, cv2.COLOR_RGB2GRAY)) for im in (frame.left, frame.right)]
        raw = [_corners(cv2.imread(str(REAL / f"{side}{n}.jpg"), cv2.IMREAD_GRAYSCALE)) for side in ("left", "right")]
        errors.append(np.abs(found[0][:, 0, 1] - found[1][:, 0, 1]))
        # the live path's fixed-point maps against exact float maps: the same corners
        exact = calibration.rectify(cv2.imread(str(REAL / f"left{n}.jpg")), cv2.imread(str(REAL / f"right{n}.jpg")))
        np.testing.assert_allclose(_corners(cv2.cvtColor(exact[0], cv2.COLOR_BGR2GRAY)), found[0], atol=0.05)
        raw_errors.append(np.abs(raw[0][:, 0, 1] - raw[1][:, 0, 1]))
    assert len(errors) == 3
    # the same corner on the same row in both images (as calibrate reports: 0.1 px mean), which it is not raw
    errors = np.concatenate(errors)
    assert errors.mean() < 0.3 and np.percentile(errors, 95) < 0.6
    assert np.concatenate(raw_errors).mean() > 3.0
    with pytest.raises(ValueError, match="needs 640x480"):
        next(iter(_small_pair(tmp_path, rig, calibration)))


def _corners(gray):
    ok, corners = cv2.findChessboardCorners(gray, (9, 6))
    assert ok
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 50, 1e-3)
    return cv2.cornerSubPix(gray, corners, (11, 11), (-1, -1), criteria)


def _small_pair(tmp_path, rig, calibration):
    from stereohead.live.capture import video_pair_frames

    for side in ("l", "r"):
        w = cv2.VideoWriter(str(tmp_path / f"{side}.avi"), cv2.VideoWriter_fourcc(*"FFV1"), 10, (320, 240))
        w.write(np.zeros((240, 320, 3), np.uint8))
        w.release()
    return video_pair_frames(tmp_path / "l.avi", tmp_path / "r.avi", rig, calibration=calibration)


def test_parse_devices():
    assert parse_devices("0,1") == [0, 1] and parse_devices("/dev/video2") == ["/dev/video2"]
    with pytest.raises(ValueError, match="one device"):
        parse_devices("0,1,2")


# --------------------------------------------------------------------------- JSON lines


def test_out_dash_streams_one_json_object_per_frame_and_nothing_else(renders, videos, model_dir, tmp_path, capsys):
    assert main(["estimate", "--side-by-side-video", str(videos["sbs"]), "--rig", str(renders), "--rectified",
                 "--model", str(model_dir), "--unvalidated", "--out", "-"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    objects = [json.loads(line) for line in lines]
    assert len(objects) == 6 and list(objects[0]) == ["frame", "timestamp", *CSV_COLUMNS[1:]]
    assert [o["timestamp"] for o in objects] == pytest.approx([i / 25 for i in range(6)])  # the video's 25 fps
    assert "frames/s" in captured.err and "6 frame(s) in standard output" in captured.err
    assert main(["estimate", "--side-by-side-video", str(videos["sbs"]), "--rig", str(renders), "--rectified",
                 "--model", str(model_dir), "--unvalidated", "--out", str(tmp_path / "p.csv"), "--quiet"]) == 0
    capsys.readouterr()
    for o, row in zip(objects, _rows(tmp_path / "p.csv")):
        assert isinstance(o["found"], bool) and o["found"] == (row["found"] == "1")
        for key in ("pan", "tilt", "roll", "raw_pan", "depth_m", "x0", "y1"):
            assert (o[key] is None) == (row[key] == "") and (o[key] is None or o[key] == float(row[key]))
        assert o["pan"] is None or isinstance(o["pan"], float)
        assert o["x0"] is None or isinstance(o["x0"], int)


def test_json_row_of_a_frame_without_a_head_is_null_not_nan(renders, model_dir):
    ds = open_dataset(renders)
    est = Estimator.load(model_dir, ds)
    blank = np.full((ds.rig.height, ds.rig.width, 3), 128, np.uint8)
    o = json_row(3, est.process(blank, blank), 0.12)
    assert o["found"] is False and o["pan"] is None and o["x0"] is None and o["timestamp"] == 0.12
    json.dumps(o, allow_nan=False)


# --------------------------------------------------------------------------- the validation gate


def test_video_runs_need_a_validated_model_and_warn_for_another_rig(renders, videos, model_dir, validated, tmp_path,
                                                                     capsys):
    common = ["--side-by-side-video", str(videos["sbs"]), "--quiet"]
    out = tmp_path / "gate.csv"
    assert main(["estimate", *common, "--rig", str(renders), "--rectified", "--model", str(model_dir),
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"run `stereohead validate {model_dir}` first" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()  # refused before anything is written
    assert main(["estimate", *common, "--rig", str(renders), "--rectified", "--model", str(validated),
                 "--out", str(out)]) == 0
    assert "warning" not in capsys.readouterr().err  # validated on this very rig
    rig = open_dataset(renders).rig
    other = save_rig(tmp_path / "wide.json", replace(rig, baseline=rig.baseline * 1.2, fx=rig.fx * 1.5,
                                                     fy=rig.fy * 1.5))
    assert main(["estimate", *common, "--rig", str(other), "--rectified", "--model", str(validated),
                 "--out", str(out)]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 2 and "baseline" in warnings[0] and "focal length" in warnings[1]
    # a rendered dataset (offline validation use) needs no record
    assert main(["estimate", str(renders), "--model", str(model_dir), "--out", str(out), "--quiet"]) == 0


# --------------------------------------------------------------------------- faults


def test_a_truncated_video_keeps_every_good_frame(renders, videos, model_dir, tmp_path, capsys):
    data = videos["sbs"].read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[:int(len(data) * 0.6)])
    out, movie = tmp_path / "cut.csv", tmp_path / "cut.mp4"
    assert main(["estimate", "--side-by-side-video", str(cut), "--rig", str(renders), "--rectified", "--model",
                 str(model_dir), "--unvalidated", "--out", str(out), "--video", str(movie), "--quiet"]) == 2
    err = capsys.readouterr().err
    rows = _rows(out)
    assert 0 < len(rows) < 6 and f"cut.avi ended after {len(rows)} of its 6 frames" in err
    assert [r["frame"] for r in rows] == [str(i) for i in range(len(rows))] and _frames(movie) == len(rows)
    assert all(len(r) == len(CSV_COLUMNS) and None not in r.values() for r in rows)
    garbage = tmp_path / "garbage.mp4"
    garbage.write_bytes(b"not a video" * 100)
    assert main(["estimate", "--side-by-side-video", str(garbage), "--rig", str(renders), "--rectified",
                 "--model", str(model_dir), "--unvalidated", "--quiet"]) == 2
    assert "cannot read the video" in capsys.readouterr().err


def test_videos_of_different_lengths_or_sizes_are_named(renders, videos, model_dir, tmp_path, capsys):
    ds = open_dataset(renders)
    short = tmp_path / "short.mp4"
    w = cv2.VideoWriter(str(short), cv2.VideoWriter_fourcc(*"mp4v"), 25, (ds.rig.width, ds.rig.height))
    for i in range(3):
        w.write(np.ascontiguousarray(ds[i].right[..., ::-1]))
    w.release()
    common = ["--rig", str(renders), "--rectified", "--model", str(model_dir), "--unvalidated", "--quiet"]
    out = tmp_path / "pair.csv"
    assert main(["estimate", "--video-pair", str(videos["left"]), str(short), *common, "--out", str(out)]) == 2
    assert "short.mp4 ended after 3 frame(s) but left.mp4 goes on" in capsys.readouterr().err
    assert len(_rows(out)) == 3
    # a side-by-side video whose halves are not the rig's size: named, nothing estimated
    assert main(["estimate", "--side-by-side-video", str(videos["left"]), *common, "--out", str(out)]) == 2
    assert "left.mp4 frame 0 is 160x120, but the rig needs 320x120 (two 160x120 images side by side)" in \
        capsys.readouterr().err
    assert _rows(out) == []


class FakeCamera:
    """A capture that delivers ``frames`` then fails (unplugged), ``period_s`` apart; optionally a size change."""

    def __init__(self, frames, period_s=0.0, resize_at=None):
        self.frames, self.period_s, self.resize_at = list(frames), period_s, resize_at
        self.delivered = 0
        self.released = False

    def isOpened(self):
        return not self.released

    def read(self):
        time.sleep(self.period_s)
        if self.delivered >= len(self.frames):
            return False, None
        image = self.frames[self.delivered]
        if self.resize_at is not None and self.delivered >= self.resize_at:
            image = cv2.resize(image, (image.shape[1] // 2, image.shape[0] // 2))
        self.delivered += 1
        return True, image

    def release(self):
        self.released = True


def _sbs_frames(ds, n):
    return [np.ascontiguousarray(np.hstack([ds[i % len(ds)].left, ds[i % len(ds)].right])[..., ::-1])
            for i in range(n)]


def test_a_camera_faster_than_the_estimator_drops_frames_and_a_lost_camera_keeps_the_rows(renders, model_dir,
                                                                                        tmp_path):
    ds = open_dataset(renders)
    fake = FakeCamera(_sbs_frames(ds, 60), period_s=0.001)  # 1000 frames/s: far faster than the estimator
    source = camera_frames([0], ds.rig, side_by_side=True, opener=lambda device: fake)
    est = Estimator.load(model_dir, ds)
    out = tmp_path / "camera.csv"
    stats = run_estimator(est, source, out, video=tmp_path / "camera.mp4", progress=False)
    assert "camera 0 stopped delivering frames after 60 frame(s)" in stats["error"]
    rows = _rows(out)
    assert len(rows) == stats["frames"] and stats["dropped"] > 0
    assert stats["frames"] + stats["dropped"] == 60  # every delivered pair was estimated or counted as dropped
    assert _frames(tmp_path / "camera.mp4") == len(rows) and fake.released


def test_two_cameras_with_a_size_change_stop_at_the_last_good_frame(renders, model_dir, tmp_path):
    ds = open_dataset(renders)
    lefts = [np.ascontiguousarray(ds[i].left[..., ::-1]) for i in range(6)]
    rights = [np.ascontiguousarray(ds[i].right[..., ::-1]) for i in range(6)]
    cams = {0: FakeCamera(lefts, period_s=0.05), 1: FakeCamera(rights, period_s=0.05, resize_at=4)}
    source = camera_frames([0, 1], ds.rig, opener=cams.__getitem__)
    out = tmp_path / "two.jsonl"
    stats = run_estimator(Estimator.load(model_dir, ds), source, out, progress=False)
    assert "camera 1 frame 4 is 80x60, but the rig needs 160x120" in stats["error"]
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(lines) == stats["frames"] >= 1 and stats["frames"] + stats["dropped"] == 4
    assert all(abs(o["timestamp"] - time.time()) < 60 for o in lines)  # capture times
    assert [o["timestamp"] for o in lines] == sorted(o["timestamp"] for o in lines)
    closed = FakeCamera([])
    closed.released = True
    with pytest.raises(ValueError, match="cannot open camera 2"):
        camera_frames([2], ds.rig, side_by_side=True, opener=lambda device: closed)


def test_a_silent_camera_times_out_with_a_message(renders):
    ds = open_dataset(renders)
    source = CaptureFrames([FakeCamera(_sbs_frames(ds, 1), period_s=3.0)], ["camera 7"], ds.rig, side_by_side=True,
                           live=True, timeout_s=0.2)
    with pytest.raises(ValueError, match="camera 7 delivered no frame for 0.2 s"):
        next(iter(source))
    source.close()


# --------------------------------------------------------------------------- the live view


def test_rerun_view_saves_image_box_axes_disparity_and_angles(renders, videos, model_dir, tmp_path):
    pytest.importorskip("rerun")
    rrd = tmp_path / "view.rrd"
    assert main(["estimate", "--side-by-side-video", str(videos["sbs"]), "--rig", str(renders), "--rectified",
                 "--model", str(model_dir), "--unvalidated", "--out", str(tmp_path / "v.csv"), "--quiet",
                 "--view", "rerun", "--view-save", str(rrd)]) == 0
    printed = subprocess.run([sys.executable, "-m", "rerun", "rrd", "print", str(rrd)], capture_output=True,
                             text=True, timeout=120)
    assert printed.returncode == 0, printed.stderr
    rows: dict = {}
    for line in printed.stdout.splitlines():
        if line.startswith("Chunk(") and " rows " in line:
            n = int(line.split(" with ")[1].split(" rows")[0])
            entity = line.split(" - ")[1].strip()
            if entity.startswith(("/angles", "/raw")) and "Scalars:scalars" not in line:
                continue  # the series' static style, not a value
            rows[entity] = rows.get(entity, 0) + n
    found = sum(r["found"] == "1" for r in _rows(tmp_path / "v.csv"))
    assert rows["/camera"] == rows["/disparity"] == rows["/camera/head"] == 6
    assert rows["/angles/pan"] >= found >= 1 and rows["/raw/pan"] == found
    assert rows["/camera/axes"] == 6


def test_a_missing_rerun_is_one_line(renders, videos, model_dir, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rerun", None)
    assert main(["estimate", "--side-by-side-video", str(videos["sbs"]), "--rig", str(renders), "--rectified",
                 "--model", str(model_dir), "--unvalidated", "--view", "rerun"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["stereohead estimate: error: --view rerun needs the Rerun SDK: pip install 'stereohead[view]' "
                   "(or pip install rerun-sdk)"]


def test_camera_command_reads_a_device_by_name_and_reports_its_loss(renders, videos, validated, tmp_path, capsys):
    # OpenCV opens a file name as a device too: the whole --camera path, run on a file whose end is the camera's loss
    out = tmp_path / "cam.csv"
    assert main(["estimate", "--camera", str(videos["sbs"]), "--side-by-side", "--rig", str(renders), "--rectified",
                 "--model", str(validated), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    rows = _rows(out)
    assert "stopped delivering frames after 6 frame(s)" in err and f"{6 - len(rows)} dropped while busy" in err
    assert re.search(r"[\d.]+ frames/s, \d+ dropped\]", err)  # the progress line's own figures
    assert main(["estimate", "--camera", "0,1", "--side-by-side", "--rig", str(renders), "--rectified",
                 "--model", str(validated)]) == 2
    assert "--camera takes two devices (e.g. 0,1), or one with --side-by-side" in capsys.readouterr().err


def test_disparity_colours_are_black_where_there_is_none_and_fixed_in_scale():
    from stereohead.live.view import disparity_image

    d = np.array([[np.nan, 0.0, 32.0, 64.0, 100.0]], np.float32)
    c = disparity_image(d, 64)
    assert c.shape == (1, 5, 3) and c.dtype == np.uint8
    assert (c[0, 0] == 0).all() and (c[0, 1] != 0).any()  # no disparity: black; disparity 0: the scale's foot
    assert (c[0, 3] == c[0, 4]).all()                      # clipped at the search range
    assert (disparity_image(d[:, :4], 64) == c[:, :4]).all()  # the scale does not follow the frame
