"""End to end: `stereohead render` on tiny images, determinism, resume after kill -9, bad input."""

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from stereohead.cli import main
from stereohead.data.errors import DatasetMismatchError
from stereohead.data.renders import open_dataset
from stereohead.pose import NOSE_DIRECTION, pose_to_matrix
from stereohead.render.config import load_config
from stereohead.render.runner import render_dataset

TINY = dict(resolution="64x48", spp=4, head_detail="test", shard_size=2)


def _shard_hashes(path: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted((path / "shards").glob("*.npz"))}


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory, mi):
    out = tmp_path_factory.mktemp("tiny") / "ds"
    render_dataset(load_config(n=6, out=str(out), **TINY), progress=False)
    return out


def test_samples_carry_consistent_labels(tiny_dataset):
    ds = open_dataset(tiny_dataset)
    assert len(ds) == 6
    names = ds.landmark_names
    for s in ds:
        assert s.left.shape == (48, 64, 3) and s.left.dtype == np.uint8
        assert s.mask.any(), "the head is in view"
        assert s.lighting in ("daylight", "neon", "side-lamp") and s.lux == 230.0 and s.scenario == "portrait"
        assert 0 <= s.identity < 80
        # depth and disparity agree with the rig
        m = np.isfinite(s.depth)
        np.testing.assert_allclose(s.disparity[m], ds.rig.depth_to_disparity(s.depth[m]), rtol=1e-5)
        # portrait: the head about 2 m away
        head_depth = np.median(s.depth[s.mask])
        assert 1.4 < head_depth < 2.6
        # landmarks: 2D is the projection of 3D; the nose tip lies on the head mask (or its 1-px rim)
        lm3, lm2 = s.landmarks_3d, s.landmarks_2d
        np.testing.assert_allclose(lm2, ds.rig.project(lm3), atol=1e-3)
        x, y = np.round(lm2[names.index("head_centre")]).astype(int)
        assert s.mask[max(y - 2, 0):y + 3, max(x - 2, 0):x + 3].any()
        # the label says where the face points: the eyes-to-nose geometry turns with the pose
        eye_mid = (lm3[names.index("left_eye_inner")] + lm3[names.index("right_eye_inner")]) / 2
        face_dir = lm3[names.index("nose_tip")] - lm3[names.index("head_centre")]
        nose_dir = pose_to_matrix(*s.pose) @ NOSE_DIRECTION
        assert np.dot(face_dir / np.linalg.norm(face_dir), nose_dir) > 0.6
        assert eye_mid[2] > lm3[names.index("nose_tip")][2] - 0.05
        # the mask's depth is the head's: the landmark depths bracket it
        assert abs(np.median(s.depth[s.mask]) - lm3[names.index("head_centre")][2]) < 0.15


def test_same_seed_same_bytes_other_seed_other_images(tiny_dataset, tmp_path):
    again = tmp_path / "again"
    render_dataset(load_config(n=6, out=str(again), **TINY), progress=False)
    assert _shard_hashes(again) == _shard_hashes(tiny_dataset)
    other = tmp_path / "other"
    render_dataset(load_config(n=2, out=str(other), seed=1, **TINY), progress=False)
    assert not np.array_equal(open_dataset(other)[0].left, open_dataset(tiny_dataset)[0].left)


def test_extending_n_keeps_samples(tiny_dataset, tmp_path):
    part = tmp_path / "part"
    render_dataset(load_config(n=3, out=str(part), **TINY), progress=False)
    render_dataset(load_config(n=6, out=str(part), **TINY), progress=False)
    assert _shard_hashes(part) == _shard_hashes(tiny_dataset)


def test_kill_9_then_resume_is_byte_identical(tiny_dataset, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "stereohead.cli", "render", "--n", "6", "--out", str(out), "--quiet",
           "--resolution", "64x48", "--spp", "4", "--head-detail", "test", "--shard-size", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    manifest = out / "manifest.json"
    deadline = time.time() + 120
    while time.time() < deadline:  # kill -9 as soon as the first shard is recorded
        if manifest.exists():
            try:
                if json.loads(manifest.read_text()).get("shards"):
                    break
            except json.JSONDecodeError:
                pass
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    recorded = json.loads(manifest.read_text())["shards"]
    assert 0 < len(recorded) < 3, "killed mid-run"
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    assert _shard_hashes(out) == _shard_hashes(tiny_dataset)


def test_other_settings_into_same_folder_is_an_error(tiny_dataset, capsys):
    before = _shard_hashes(tiny_dataset)
    with pytest.raises(DatasetMismatchError, match="spp"):
        render_dataset(load_config(n=6, out=str(tiny_dataset), **{**TINY, "spp": 8}), progress=False)
    assert main(["render", "--n", "6", "--out", str(tiny_dataset), "--resolution", "64x48", "--spp", "4",
                 "--head-detail", "test", "--shard-size", "2", "--lux", "35", "--quiet"]) == 2
    assert "lux" in capsys.readouterr().err
    assert _shard_hashes(tiny_dataset) == before


def test_a_dataset_resumes_only_with_the_code_that_began_it(tiny_dataset, tmp_path, monkeypatch):
    from stereohead.render import runner

    assert json.loads((tiny_dataset / "manifest.json").read_text())["extra_meta"]["render_code"] == \
        runner.render_code_version()
    part = tmp_path / "part"
    render_dataset(load_config(n=2, out=str(part), **TINY), progress=False)
    before = _shard_hashes(part)
    with monkeypatch.context() as m:  # other code: the heads' digest, which the render code's takes in, moved
        m.setattr(runner, "head_model_version", lambda: "0" * 16)
        runner.render_code_version.cache_clear()
        with pytest.raises(DatasetMismatchError, match="render_code"):
            render_dataset(load_config(n=4, out=str(part), **TINY), progress=False)
    runner.render_code_version.cache_clear()
    assert _shard_hashes(part) == before
    # a dataset begun before the code was recorded resumes as before, unchecked
    path = part / "manifest.json"
    manifest = json.loads(path.read_text())
    del manifest["extra_meta"]["render_code"]
    path.write_text(json.dumps(manifest))
    render_dataset(load_config(n=4, out=str(part), **TINY), progress=False)
    ds = open_dataset(part)
    assert len(ds) == 4 and "render_code" not in ds.manifest["extra_meta"]
    assert {k: v for k, v in _shard_hashes(part).items() if k in before} == before


@pytest.mark.parametrize("flags, message", [
    (["--pan=-200:90"], "pan"),
    (["--roll=-30:200"], "roll"),
    (["--tilt", "10:-10"], "tilt"),
    (["--resolution", "320by240"], "resolution"),
    (["--lighting", "moonlight"], "moonlight"),
    (["--scenario", "beach"], "beach"),
    (["--identities", "5:5"], "identities"),
    (["--config", "/nonexistent/render.toml"], "does not exist"),
    (["--distance", "0.9:0.5"], "distance band 0.9:0.5"),
    (["--distance", "near"], "lo:hi"),
    (["--orbit", "120"], "orbit"),
    (["--camera", "webcam"], "camera must be one of ideal, real"),
])
def test_bad_input_is_a_clear_error(flags, message, tmp_path, capsys, mi):
    code = main(["render", "--n", "1", "--out", str(tmp_path / "x"), "--quiet", *TINY_FLAGS, *flags])
    assert code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists(), "bad input is refused before anything is written"


TINY_FLAGS = ["--resolution", "64x48", "--spp", "4", "--head-detail", "test"]


def test_config_file_with_overrides(tmp_path, capsys):
    cfg = tmp_path / "render.toml"
    cfg.write_text('[render]\nlux = [110.0, 35.0]\nscenario = "robot"\nspp = 8\n')
    c = load_config(cfg, spp=4)
    assert c.lux == [110.0, 35.0] and c.scenario == ["robot"] and c.spp == 4
    cfg.write_text('[render]\nluxx = 3\n')
    with pytest.raises(ValueError, match="luxx"):
        load_config(cfg)


def test_distance_band_is_recorded_and_old_datasets_still_match():
    c = load_config(None, distance="0.5:0.7", scenario="desk,portrait")
    assert c.distance == (0.5, 0.7) and c.settings()["distance"] == [0.5, 0.7] and c.distance_band() == (0.5, 0.7)
    d = load_config(None, scenario="desk,portrait")
    assert d.settings()["distance"] is None and d.distance_band() == (0.4, 2.3)  # the scenarios' bands together
    assert d.settings()["orbit"] is None


def test_camera_real_changes_the_images_not_the_labels_and_records_its_draws(tiny_dataset, tmp_path):
    real = tmp_path / "real"
    render_dataset(load_config(n=2, out=str(real), camera="real", **TINY), progress=False)
    ds, ideal = open_dataset(real), open_dataset(tiny_dataset)
    assert ds.manifest["extra_meta"]["camera_model"]["row_offset_px"] == [0.3, 2.0]
    assert "camera_model" not in ideal.manifest["extra_meta"] and ideal.manifest["settings"].get("camera") is None
    for k in range(2):
        s, t = ds[k], ideal[k]
        np.testing.assert_array_equal(s.depth, t.depth)
        np.testing.assert_array_equal(s.mask, t.mask)
        assert not np.array_equal(s.left, t.left) and not np.array_equal(s.right, t.right)
        drawn = s.meta["camera"]
        assert 0.3 <= abs(drawn["row_offset_px"]) <= 2.0 and 50 <= drawn["jpeg_quality"] <= 95
        assert "camera" not in t.meta
    assert ds[0].meta["camera"] != ds[1].meta["camera"]
    again = tmp_path / "again"
    render_dataset(load_config(n=2, out=str(again), camera="real", **TINY), progress=False)
    assert _shard_hashes(again) == _shard_hashes(real)


def test_preview_writes_png(tiny_dataset, tmp_path):
    out = tmp_path / "sheet.png"
    assert main(["preview", str(tiny_dataset), "--out", str(out), "--n", "3"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_two_workers_give_the_same_bytes(tiny_dataset, tmp_path):
    out = tmp_path / "two"
    render_dataset(load_config(n=6, out=str(out), workers=2, **TINY), progress=False)
    assert _shard_hashes(out) == _shard_hashes(tiny_dataset)


@pytest.mark.parametrize("scenario, orientation", [("robot", "horizontal"), ("studio", "vertical")])
def test_other_scenarios_and_vertical_rig(scenario, orientation, tmp_path, mi):
    out = tmp_path / scenario
    render_dataset(load_config(n=2, out=str(out), scenario=scenario, rig_orientation=orientation, **TINY),
                   progress=False)
    ds = open_dataset(out)
    assert ds.rig.orientation == orientation
    np.testing.assert_allclose(ds.manifest["rig"]["T"], -ds.rig.second_camera_offset)
    lo, hi = {"robot": (2.0, 5.5), "studio": (1.2, 5.0)}[scenario]
    for s in ds:
        assert s.scenario == scenario and s.mask.any()
        assert lo < np.median(s.depth[s.mask]) < hi


def test_sequences_keep_person_and_room(tmp_path, mi):
    out = tmp_path / "seq"
    render_dataset(load_config(n=4, out=str(out), sampler="sequence", sequence_length=4, **TINY), progress=False)
    ds = open_dataset(out)
    assert [s.frame for s in ds] == [0, 1, 2, 3] and {s.sequence for s in ds} == {0}
    assert len({(s.identity, s.lighting, s.meta["distance"]) for s in ds}) == 1
    steps = np.abs(np.diff(np.array([s.pose for s in ds]), axis=0))
    assert steps.max() < 8.0  # smooth: a few degrees per frame at 25 fps


def test_spectral_variant_renders(tmp_path, mi):
    out = tmp_path / "spectral"
    render_dataset(load_config(n=1, out=str(out), spectral=True, shard_size=1, resolution="64x48", spp=4,
                               head_detail="test", lighting=["neon"]), progress=False)
    ds = open_dataset(out)
    assert ds.settings["variant"].endswith("spectral")
    assert ds[0].left.mean() > 10 and ds[0].mask.any()


def test_reader_works_without_mitsuba(tiny_dataset):
    code = (
        "import sys; sys.modules['mitsuba'] = None; sys.modules['drjit'] = None\n"
        "from stereohead import open_dataset\n"
        f"ds = open_dataset({str(tiny_dataset)!r})\n"
        "s = ds[0]; print(len(ds), s.left.shape, s.pose.shape, ds.rig.baseline)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[0] == "6"
