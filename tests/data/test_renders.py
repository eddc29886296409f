"""Dataset storage: round trip, byte determinism, resume after a kill, mismatch safety, preview."""

from __future__ import annotations

import hashlib
import json
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from stereohead.data.errors import CorruptShardError, DatasetLockedError, DatasetMismatchError, NotADatasetError
from stereohead.data.files import MANIFEST_NAME
from stereohead.data.renders import SAMPLE_FIELDS, DatasetWriter, open_dataset, read_manifest, read_shard, write_shard
from stereohead.data.storage import shard_ranges
from stereohead.rig import StereoRig

W, H = 32, 24
RIG = StereoRig.from_fov(W, H, hfov_deg=60.0, baseline=0.09)
NAMES = ["nose_tip", "left_eye", "right_eye"]
SETTINGS = {"seed": 7, "scenario": "desk", "lighting": {"preset": "office", "lux": [200, 800]}, "spp": 4}
EXTRA = {"landmark_names": NAMES, "head_bank": "test"}
SHARD = 4


def make_sample(seed: int, i: int) -> dict:
    """A synthetic sample that depends only on (seed, i), like the renderer's."""
    rng = np.random.default_rng([seed, i])
    yy, xx = np.mgrid[0:H, 0:W]
    cx, cy = rng.uniform(10, 22), rng.uniform(8, 16)
    mask = ((xx - cx) / 6) ** 2 + ((yy - cy) / 8) ** 2 < 1
    if i % 5 == 4:
        mask[:] = False  # an empty head mask now and then
    depth = np.where(mask, rng.uniform(0.6, 1.2), 2.5).astype(np.float32)
    depth[:3, :5] = np.nan  # no surface
    return {
        "left": rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
        "right": rng.integers(0, 256, (H, W, 3), dtype=np.uint8),
        "depth": depth,
        "mask": mask,
        "pose": rng.uniform(-60, 60, 3).astype(np.float32),
        "landmarks_3d": (rng.normal(0, 0.05, (len(NAMES), 3)) + [0, 0, 1]).astype(np.float32),
        "landmarks_2d": rng.uniform(0, W, (len(NAMES), 2)).astype(np.float32),
        "identity": int(rng.integers(0, 50)),
        "lighting": ["office", "window", "dim"][i % 3],
        "lux": float(rng.uniform(5, 1000)),
        "scenario": "desk",
        "sequence": i // 3,
        "frame": i % 3,
        "meta": {"exposure_ms": float(rng.uniform(1, 30)), "gain": np.float32(2.0), "room": f"room{i % 2}"},
    }


def render(path: Path, n: int, settings: dict = SETTINGS, shards=None, rig: StereoRig = RIG) -> DatasetWriter:
    """Run the writer like the renderer's runner would; ``shards`` limits which shards get written."""
    writer = DatasetWriter(path, settings, rig, n=n, shard_size=SHARD, extra_meta=EXTRA)
    for index, start, stop in writer.pending_shards():
        if shards is not None and index not in shards:
            continue
        samples = [make_sample(settings["seed"], i) for i in range(start, stop)]
        writer.record_shard(write_shard(path, index, start, stop, samples))
    return writer


def snapshot(path: Path) -> dict[str, str]:
    """sha256 of every file below ``path``."""
    return {str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(path.rglob("*")) if p.is_file()}


def test_shard_ranges():
    assert shard_ranges(10, 4) == [(0, 4), (4, 8), (8, 10)]
    assert shard_ranges(8, 4) == [(0, 4), (4, 8)]
    assert shard_ranges(0, 4) == []
    with pytest.raises(ValueError, match="shard_size must be >= 1, got 0"):
        shard_ranges(5, 0)


def test_round_trip(tmp_path):
    render(tmp_path / "ds", 10).finish()
    ds = open_dataset(tmp_path / "ds")
    assert len(ds) == 10 and ds.complete and ds.rig == RIG
    assert ds.manifest["landmark_names"] == NAMES and ds.manifest["seed"] == 7
    assert set(ds.manifest["fields"]) == set(SAMPLE_FIELDS)
    assert np.allclose(ds.manifest["rig"]["K1"], RIG.K) and ds.manifest["rig"]["T"] == [-0.09, 0.0, 0.0]
    for i in (0, 3, 4, 9):
        want, got = make_sample(7, i), ds[i]
        assert got.index == i
        for key in ("left", "right", "mask", "pose", "landmarks_3d", "landmarks_2d"):
            np.testing.assert_array_equal(getattr(got, key), want[key], err_msg=key)
            assert getattr(got, key).dtype == want[key].dtype
        np.testing.assert_array_equal(got.depth, want["depth"])  # NaNs in the same places
        assert got.depth.dtype == np.float32
        for key in ("identity", "lighting", "lux", "scenario", "sequence", "frame"):
            assert getattr(got, key) == want[key], key
        assert got.meta == {"exposure_ms": want["meta"]["exposure_ms"], "gain": 2.0, "room": f"room{i % 2}"}
        expected = (RIG.fx * RIG.baseline / want["depth"].astype(np.float64)).astype(np.float32)
        np.testing.assert_array_equal(got.disparity, expected)
        assert got.disparity.dtype == np.float32 and np.isnan(got.disparity[0, 0])
        assert got.landmarks["left_eye"]["3d"].shape == (3,)
        np.testing.assert_array_equal(got.landmarks["nose_tip"]["2d"], want["landmarks_2d"][0])
        rows, cols = np.nonzero(want["mask"])
        box = [cols.min(), rows.min(), cols.max() + 1, rows.max() + 1] if rows.size else [-1] * 4
        assert got.head_box.tolist() == box and got.head_box.dtype == np.int32
    assert ds[-1].index == 9 and [s.index for s in ds[2:5]] == [2, 3, 4]
    assert [s.index for s in ds] == list(range(10))
    with pytest.raises(IndexError):
        ds[10]
    with pytest.raises(IndexError):
        ds[-11]
    arrays = read_shard(tmp_path / "ds" / "shards" / "shard-000002.npz")
    assert arrays["index"].tolist() == [8, 9] and arrays["left"].shape == (2, H, W, 3)


def test_writer_validates_samples(tmp_path):
    writer = DatasetWriter(tmp_path / "ds", SETTINGS, RIG, n=4, shard_size=SHARD, extra_meta=EXTRA)
    good = [make_sample(7, i) for i in range(4)]
    bad = [dict(s) for s in good]
    bad[1]["left"] = bad[1]["left"].astype(np.float32)
    with pytest.raises(TypeError, match="left"):
        write_shard(tmp_path / "ds", 0, 0, 4, bad)
    bad[1] = dict(good[1], normals=np.zeros(3))
    with pytest.raises(ValueError, match="normals"):
        write_shard(tmp_path / "ds", 0, 0, 4, bad)
    with pytest.raises(ValueError, match="samples"):
        write_shard(tmp_path / "ds", 0, 0, 4, good[:3])
    writer.close()


def test_shard_bytes_are_deterministic(tmp_path):
    for name in ("a", "b"):
        render(tmp_path / name, 10).finish()
    assert snapshot(tmp_path / "a") == snapshot(tmp_path / "b")
    info = write_shard(tmp_path / "a", 1, 4, 8, [make_sample(7, i) for i in range(4, 8)])
    assert info["sha256"] == open_dataset(tmp_path / "a").manifest["shards"]["1"]["sha256"]


def test_resume_after_kill_matches_uninterrupted_run(tmp_path):
    render(tmp_path / "full", 14).finish()

    path = tmp_path / "killed"
    render(path, 14, shards={0, 2}).close()  # killed after recording shards 0 and 2
    # kill -9 while writing: a stray temp file, and shard 1 written but never recorded
    (path / "shards" / ".shard-000001.npz.x7q2.tmp").write_bytes(b"half a shard")
    (path / ".manifest.json.k3j1.tmp").write_bytes(b"{")
    write_shard(path, 1, 4, 8, [make_sample(7, i) for i in range(4, 8)])
    with pytest.warns(UserWarning, match="shard 1"):
        partial = open_dataset(path)
    assert len(partial) == 4 and not partial.complete  # readable up to the gap

    writer = DatasetWriter(path, SETTINGS, RIG, n=14, shard_size=SHARD, extra_meta=EXTRA)
    assert writer.pending_shards() == [(1, 4, 8), (3, 12, 14)]
    assert not list(path.rglob("*.tmp"))
    writer.close()
    render(path, 14).finish()
    assert snapshot(path) == snapshot(tmp_path / "full")


def test_mismatch_raises_and_changes_nothing(tmp_path):
    path = tmp_path / "ds"
    render(path, 6).close()
    before = snapshot(path)
    other = json.loads(json.dumps(SETTINGS))
    other["lighting"]["preset"] = "night"
    with pytest.raises(DatasetMismatchError, match=r"settings\.lighting\.preset") as err:
        DatasetWriter(path, other, RIG, n=6, shard_size=SHARD, extra_meta=EXTRA)
    assert "office" in str(err.value) and "night" in str(err.value)
    with pytest.raises(DatasetMismatchError, match="shard_size"):
        DatasetWriter(path, SETTINGS, RIG, n=6, shard_size=3, extra_meta=EXTRA)
    with pytest.raises(DatasetMismatchError, match=r"rig\.baseline"):
        DatasetWriter(path, SETTINGS, StereoRig.from_fov(W, H, 60.0, baseline=0.12), n=6, shard_size=SHARD,
                      extra_meta=EXTRA)
    with pytest.raises(DatasetMismatchError, match="seed"):
        DatasetWriter(path, dict(SETTINGS, seed=8), RIG, n=6, shard_size=SHARD, extra_meta=EXTRA)
    with pytest.raises(DatasetMismatchError, match="landmark_names"):
        DatasetWriter(path, SETTINGS, RIG, n=6, shard_size=SHARD, extra_meta={**EXTRA, "landmark_names": NAMES[:2]})
    assert snapshot(path) == before


def test_single_writer(tmp_path):
    writer = DatasetWriter(tmp_path / "ds", SETTINGS, RIG, n=4, shard_size=SHARD, extra_meta=EXTRA)
    if sys.platform != "win32":
        with pytest.raises(DatasetLockedError):
            DatasetWriter(tmp_path / "ds", SETTINGS, RIG, n=4, shard_size=SHARD, extra_meta=EXTRA)
    writer.close()


def test_growing_and_shrinking_n(tmp_path):
    render(tmp_path / "full", 13).finish()
    path = tmp_path / "grown"
    render(path, 6).finish()  # shard 1 is partial: [4, 6)
    assert len(open_dataset(path)) == 6
    writer = DatasetWriter(path, SETTINGS, RIG, n=13, shard_size=SHARD, extra_meta=EXTRA)
    assert writer.pending_shards() == [(1, 4, 8), (2, 8, 12), (3, 12, 13)]
    writer.close()
    render(path, 13).finish()
    assert snapshot(path) == snapshot(tmp_path / "full")
    # a smaller n requests fewer shards but deletes nothing; the reader keeps serving all of them
    writer = DatasetWriter(path, SETTINGS, RIG, n=5, shard_size=SHARD, extra_meta=EXTRA)
    assert writer.pending_shards() == []
    writer.finish()
    ds = open_dataset(path)
    assert len(ds) == 13 and ds.manifest["n"] == 5 and ds.complete
    assert {k: v for k, v in snapshot(path).items() if k.startswith("shards")} == \
        {k: v for k, v in snapshot(tmp_path / "full").items() if k.startswith("shards")}


def test_not_a_dataset(tmp_path):
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "holiday.jpg").write_bytes(b"jpeg")
    with pytest.raises(NotADatasetError, match="holiday.jpg"):
        DatasetWriter(folder, SETTINGS, RIG, n=4, shard_size=SHARD)
    assert [p.name for p in folder.iterdir()] == ["holiday.jpg"]
    with pytest.raises(NotADatasetError):
        open_dataset(folder)
    with pytest.raises(FileNotFoundError):
        open_dataset(tmp_path / "missing")
    empty = tmp_path / "empty"
    empty.mkdir()
    DatasetWriter(empty, SETTINGS, RIG, n=4, shard_size=SHARD, extra_meta=EXTRA).close()  # empty is fine
    assert (empty / "manifest.json").is_file()


def test_read_manifest_reads_a_folder_being_written_and_refuses_other_formats(tmp_path):
    path = tmp_path / "ds"
    writer = render(path, 10, shards={0})  # shards 1 and 2 still to come
    manifest = read_manifest(str(path))
    assert manifest == open_dataset(path).manifest
    assert manifest["settings"]["seed"] == SETTINGS["seed"] and list(manifest["shards"]) == ["0"]
    assert not manifest["complete"] and set(manifest["versions"]) >= {"python", "numpy", "mitsuba", "drjit"}
    writer.close()
    other = tmp_path / "other"
    other.mkdir()
    (other / MANIFEST_NAME).write_text(json.dumps({"format": "stereohead-patterns", "format_version": 1}))
    with pytest.raises(NotADatasetError, match="stereohead-dataset"):
        read_manifest(other)
    with pytest.raises(NotADatasetError):
        read_manifest(tmp_path / "missing")


def test_corrupt_shard_is_named(tmp_path):
    path = tmp_path / "ds"
    render(path, 8).finish()
    file = path / "shards" / "shard-000001.npz"
    data = bytearray(file.read_bytes())
    data[len(data) // 2] ^= 0xFF
    file.write_bytes(bytes(data))
    ds = open_dataset(path)
    ds[0]
    with pytest.raises(CorruptShardError, match="shard-000001"):
        ds[5]
    with pytest.raises(CorruptShardError, match="shard-000001"):
        ds.verify()
    writer = DatasetWriter(path, SETTINGS, RIG, n=8, shard_size=SHARD, extra_meta=EXTRA)
    assert writer.pending_shards() == [(1, 4, 8)]  # the resume redoes it
    writer.close()


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_preview(tmp_path):
    from stereohead.render.preview import contact_sheet, preview

    path = tmp_path / "ds"
    render(path, 6).finish()
    out = contact_sheet(open_dataset(path), tmp_path / "sheet.png", indices=[0, 4])
    width, height = png_size(out)
    assert 800 < width < 1600 and 200 < height < 600
    out = preview(path, n=3)
    assert out == path / "preview.png"
    width3, height3 = png_size(out)
    assert width3 == width and height3 > height


def test_an_unset_setting_added_later_is_no_difference():
    from stereohead.data.storage import differences

    old = {"settings": {"spp": 16}}
    assert differences(old, {"settings": {"spp": 16, "rig_file": None}}, "m") == []
    assert differences(old, {"settings": {"spp": 16, "rig_file": {"format": "stereohead-rig"}}}, "m") == \
        ['m.settings.rig_file: <missing> vs {"format": "stereohead-rig"}']
    assert differences({"settings": {"spp": 16, "x": None}}, old, "m") == ["m.settings.x: null vs <missing>"]


def test_class_image_round_trips_and_must_agree_with_the_mask(tmp_path):
    path = tmp_path / "ds"
    writer = DatasetWriter(path, SETTINGS, RIG, n=4, shard_size=SHARD, extra_meta=EXTRA)
    samples = [make_sample(7, i) for i in range(4)]
    for s in samples[:2]:
        s["classes"] = np.where(s["mask"], 1, np.where(s["depth"] < 2.0, 2, 0)).astype(np.uint8)
    bad = [dict(s) for s in samples]
    bad[0]["classes"] = np.zeros((H, W), np.uint8)  # no head where the mask has one
    with pytest.raises(ValueError, match="head mask"):
        write_shard(path, 0, 0, 4, bad)
    bad[0]["classes"] = np.full((H, W), 7, np.uint8)
    with pytest.raises(ValueError, match="other than"):
        write_shard(path, 0, 0, 4, bad)
    writer.record_shard(write_shard(path, 0, 0, 4, samples))
    writer.close()
    ds = open_dataset(path)
    assert np.array_equal(ds[0].classes, samples[0]["classes"])
    # a sample written without one: head on the mask, unlabelled elsewhere
    assert np.array_equal(ds[2].classes, np.where(samples[2]["mask"], 1, 255))
