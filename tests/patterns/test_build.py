"""Pattern datasets: build from a rendered dataset, read back, determinism, resume, safety, CLI.

The source dataset is synthesised with numpy (no Mitsuba): a textured, head-sized
ellipsoid in front of a textured wall, seen by both cameras of a rig, so the left and
right images differ by the true disparity. The stored ground-truth ``depth`` is a
wrong constant on purpose: patterns must come from the estimator's stereo, and a
builder that read the stored depth would give flat depth channels.
"""

from __future__ import annotations

import functools
import hashlib
import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pytest

from stereohead.cli import main
from stereohead.data.errors import DatasetMismatchError, NotADatasetError
from stereohead.data.files import MANIFEST_NAME
from stereohead.data.patterns import PatternWriter, open_patterns
from stereohead.data.renders import DatasetWriter, open_dataset, write_shard
from stereohead.errors import UserError
from stereohead.frontend.detect.base import box_iou
from stereohead.frontend.pattern import CHANNELS, DEFAULT_ANCHOR, PATTERN_HEIGHT, PATTERN_WIDTH, extract_pattern
from stereohead.frontend.stereo import StereoSettings
from stereohead.patterns import build as patterns_build
from stereohead.patterns.build import build_patterns
from stereohead.patterns.preview import pattern_sheet
from stereohead.rig import StereoRig

W, H = 192, 144
RIG = StereoRig.from_fov(W, H, hfov_deg=50.0, baseline=0.06)
STEREO = StereoSettings(max_disparity=32)  # the scene's disparities are 8-15 px
N, SHARD = 10, 4  # shards [0, 4), [4, 8), [8, 10)
WALL_Z = 1.5
RADII = np.array([0.09, 0.125, 0.1])  # ellipsoid half width, height, depth: a head's size
STORED_DEPTH = 3.0  # deliberately wrong "ground truth" (see the module docstring)
SETTINGS = {"seed": 11, "scenario": "synthetic"}
NAMES = ["nose_tip"]


# --------------------------------------------------------------------------- synthetic source


def _value_noise(seed: int, x: np.ndarray, y: np.ndarray, cell: float) -> np.ndarray:
    """Smooth random texture in [0, 1] over surface coordinates (metres), bilinear on a random grid."""
    grid = np.random.default_rng(seed).uniform(0, 1, (64, 64))
    fx, fy = x / cell, y / cell
    x0, y0 = np.floor(fx).astype(int), np.floor(fy).astype(int)
    tx, ty = fx - x0, fy - y0

    def at(i, j):
        return grid[j % 64, i % 64]

    return ((1 - tx) * (1 - ty) * at(x0, y0) + tx * (1 - ty) * at(x0 + 1, y0)
            + (1 - tx) * ty * at(x0, y0 + 1) + tx * ty * at(x0 + 1, y0 + 1))


def _hit(camera: np.ndarray, ray: np.ndarray, centre: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Distance along each ray (z component 1, so: depth) to an ellipsoid; inf where it misses."""
    o, d = (camera - centre) / radii, ray / radii
    a, b, c = (d ** 2).sum(-1), 2 * (d * o).sum(-1), (o ** 2).sum() - 1
    disc = b * b - 4 * a * c
    return np.where(disc > 0, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), np.inf)


def _view(head: np.ndarray, camera_x: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray-cast head, neck, shoulders and wall from a camera at ``(camera_x, 0, 0)``: RGB, head mask, depth.

    The body matters: the disparity detector wants a neck and shoulders below a head.
    """
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    ray = np.stack([(u - RIG.cx) / RIG.fx, (v - RIG.cy) / RIG.fy, np.ones_like(u)], -1)
    camera = np.array([camera_x, 0.0, 0.0])
    body = [(head + [0, 0.14, 0.02], np.array([0.055, 0.06, 0.055])),
            (head + [0, 0.30, 0.03], np.array([0.22, 0.16, 0.12]))]
    t_head = _hit(camera, ray, head, RADII)
    t_body = np.minimum.reduce([_hit(camera, ray, c, r) for c, r in body])
    t = np.minimum(np.minimum(t_head, t_body), WALL_Z)
    is_head, is_body = (t == t_head) & (t < WALL_Z), (t == t_body) & (t < WALL_Z)
    point = camera + t[..., None] * ray
    normal = (point - head) / RADII ** 2
    shade = 0.55 + 0.45 * np.clip(-normal[..., 2] / np.linalg.norm(normal, axis=-1), 0, 1)
    # textures fixed to the surfaces (world coordinates), so both cameras see the same texture
    x, y = point[..., 0], point[..., 1]
    gray = np.where(is_head, (60 + 170 * _value_noise(1, x - head[0], y - head[1], 0.006)) * shade,
                    np.where(is_body, 30 + 150 * _value_noise(3, x - head[0], y - head[1], 0.008),
                             40 + 180 * _value_noise(2, x, y, 0.01)))
    tint = np.where(is_head[..., None], [1.0, 0.85, 0.72], np.where(is_body[..., None], [0.5, 0.6, 1.0],
                                                                   [0.9, 0.95, 1.0]))
    return np.clip(gray[..., None] * tint, 0, 255).astype(np.uint8), is_head, t.astype(np.float32)


@functools.lru_cache(maxsize=None)  # several sources share samples; rendering is the slow part
def make_sample(i: int, seed: int = SETTINGS["seed"]) -> tuple[dict, np.ndarray]:
    """Sample ``i`` of the synthetic source and its true left depth (do not modify); every 10th has no head."""
    rng = np.random.default_rng([seed, i])
    centre = np.array([rng.uniform(0.0, 0.08), rng.uniform(-0.08, 0.0), rng.uniform(0.85, 1.0)])
    if i % 10 == 9:
        centre[0] = 3.0
    left, mask, depth = _view(centre, 0.0)
    right, _, _ = _view(centre, RIG.baseline)
    nose = centre - [0.0, 0.0, RADII[2]]
    sample = {
        "left": left, "right": right, "depth": np.full((H, W), STORED_DEPTH, np.float32), "mask": mask,
        "pose": rng.uniform([-90, -40, -20], [90, 40, 20]).astype(np.float32),
        "landmarks_3d": nose[None].astype(np.float32), "landmarks_2d": RIG.project(nose[None]).astype(np.float32),
        "identity": i % 3, "lighting": ["daylight", "neon"][i % 2], "lux": 100.1 + 10 * i,
        "scenario": "synthetic", "sequence": i // 3, "frame": i % 3,
    }
    return sample, depth


def write_source(path: Path, shards=None, seed: int = SETTINGS["seed"]) -> Path:
    """The synthetic rendered dataset; ``shards`` limits which shards are written (an incomplete source)."""
    writer = DatasetWriter(path, {**SETTINGS, "seed": seed}, RIG, n=N, shard_size=SHARD,
                           extra_meta={"landmark_names": NAMES})
    for index, start, stop in writer.pending_shards():
        if shards is None or index in shards:
            samples = [make_sample(i, seed)[0] for i in range(start, stop)]
            writer.record_shard(write_shard(path, index, start, stop, samples))
    writer.finish() if shards is None else writer.close()
    return path


def snapshot(path: Path) -> dict[str, str]:
    """sha256 of the manifest and of every shard file."""
    files = [path / MANIFEST_NAME, *sorted((path / "shards").iterdir())]
    return {str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest() for p in files}


def build(source: Path, out: Path, **kw) -> dict:
    return build_patterns(source, out, **{"stereo": STEREO, "progress": False, "preview": False, **kw})


@pytest.fixture(scope="module")
def source(tmp_path_factory) -> Path:
    return write_source(tmp_path_factory.mktemp("source") / "renders")


@pytest.fixture(scope="module")
def reference(source, tmp_path_factory) -> Path:
    """Truth-cropped patterns built in one uninterrupted single-process run."""
    out = tmp_path_factory.mktemp("reference") / "patterns"
    stats = build(source, out, workers=1)
    assert stats["written"] == N and stats["skipped"] == 0 and stats["patterns"] == N
    return out


# --------------------------------------------------------------------------- building and reading


def test_truth_patterns_come_from_stereo_and_carry_the_labels(source, reference):
    ds, src = open_patterns(reference), open_dataset(source)
    assert len(ds) == N and ds.complete and ds.rig == RIG
    m = ds.manifest
    assert m["format"] == "stereohead-patterns" and m["shard_size"] == SHARD
    assert m["settings"]["crop"] == "truth" and m["settings"]["detector"] is None
    assert m["settings"]["stereo"] == STEREO.to_dict()
    assert m["settings"]["pattern"]["channels"] == list(CHANNELS)
    assert ds.source["n"] == N and ds.source["path"] == str(source.resolve())
    assert ds.source["manifest_sha256"] == hashlib.sha256((source / MANIFEST_NAME).read_bytes()).hexdigest()
    for i in range(N):
        p, s = ds[i], src[i]
        assert p.pattern.shape == (2, PATTERN_HEIGHT, PATTERN_WIDTH) and p.pattern.dtype == np.float32
        assert p.pattern.min() >= 0 and p.pattern.max() <= 1
        np.testing.assert_array_equal(p.pose, s.pose)
        assert (p.identity, p.lighting, p.lux, p.scenario, p.sequence, p.frame) == \
            (s.identity, s.lighting, s.lux, s.scenario, s.sequence, s.frame)
        assert p.box.tolist() == s.head_box.tolist() and p.source_index == i and p.index == i
        if i % 10 == 9:  # no head in view: not detected, zero pattern
            assert not p.detected and not p.pattern.any() and p.box.tolist() == [-1] * 4
            continue
        assert p.detected
        # the depth channel is what the true depth gives (not the constant stored one) ...
        want = extract_pattern(s.left, make_sample(i)[1], s.head_box)
        head = (want[0] > 0) & (p.pattern[0] > 0)
        assert head.sum() > 0.8 * (want[0] > 0).sum()
        assert np.median(np.abs(p.pattern[0][head] - want[0][head])) < 0.12  # 3 cm
        assert np.corrcoef(p.pattern[0][head], want[0][head])[0, 1] > 0.6  # the head's relief (SGBM smooths it)
        # ... with the nose (nearest point, depth 1) near the middle of the pattern
        rows, cols = np.nonzero(p.pattern[0] >= np.percentile(p.pattern[0][head], 90))
        assert abs(rows.mean() - PATTERN_HEIGHT / 2) <= 4 and abs(cols.mean() - PATTERN_WIDTH / 2) <= 4
        assert p.pattern[1][head].std() > 0.1  # equalised gray texture
    assert sum(rec["detected"] for rec in m["shards"].values()) == N - 1


def test_kinds_select_channels_depth_first(reference):
    full = open_patterns(reference, "depth+gray")
    for kind, channels in (("depth", [0]), ("gray", [1]), ("depth+gray", [0, 1])):
        ds = open_patterns(reference, kind)
        assert ds.kind == kind and ds[3].kind == kind
        np.testing.assert_array_equal(ds[3].pattern, full[3].pattern[channels])
        a = ds.arrays()
        assert a["patterns"].shape == (N, len(channels), PATTERN_HEIGHT, PATTERN_WIDTH)
        np.testing.assert_array_equal(a["patterns"][7], full[7].pattern[channels])
    a = full.arrays(detected_only=True)
    assert len(a["patterns"]) == N - 1 and a["detected"].all() and 9 not in a["source_index"]
    assert a["pose"].shape == (N - 1, 3) and a["pose"].dtype == np.float32
    assert a["lighting"][0] == "daylight" and a["identity"].tolist() == [i % 3 for i in range(9)]
    with pytest.raises(ValueError, match=r"'colour'.*depth\+gray"):
        open_patterns(reference, "colour")


def test_shards_are_identical_whatever_the_workers(source, reference, tmp_path):
    stats = build(source, tmp_path / "two", workers=2)
    assert stats["written"] == N and stats["detected"] == N - 1
    assert snapshot(tmp_path / "two") == snapshot(reference)


def test_detector_crop(source, tmp_path):
    stats = build(source, tmp_path / "det", crop="detector", detector="disparity")
    ds, src = open_patterns(tmp_path / "det"), open_dataset(source)
    assert ds.manifest["settings"]["detector"] == "disparity" and stats["detected"] == sum(p.detected for p in ds)
    assert stats["detected"] >= 1 and not ds[9].detected
    for p in ds:
        if p.detected:
            assert box_iou(p.box, src[p.index].head_box) > 0.5 and p.pattern[0].max() > 0.6
        else:
            assert p.box.tolist() == [-1] * 4 and not p.pattern.any()


def test_front_end_fuses_depth_over_frames_and_restarts_when_the_head_is_lost():
    from stereohead.frontend.pipeline import FrontEnd

    single, fused = FrontEnd(RIG, STEREO), FrontEnd(RIG, STEREO, fuse=3)
    pairs = [(make_sample(i)[0]["left"], make_sample(i)[0]["right"]) for i in (0, 1, 9, 2)]
    alone = [single.process(*pair).pattern for pair in pairs]
    got, history = [], []
    for pair in pairs:
        got.append(fused.process(*pair).pattern)
        history.append(len(fused.fusion))
    assert alone[2] is None and got[2] is None and history == [1, 2, 0, 1]  # sample 9 has no head
    np.testing.assert_array_equal(got[0], alone[0])  # nothing to fuse with yet
    np.testing.assert_array_equal(got[1][1], alone[1][1])  # gray is the frame's own
    assert not np.array_equal(got[1][0], alone[1][0])  # depth is averaged with frame 0
    np.testing.assert_array_equal(got[3], alone[3])  # the lost head restarted the fusion
    with pytest.raises(ValueError, match="unknown depth anchor"):
        FrontEnd(RIG, anchor="tip")


# --------------------------------------------------------------------------- resume and safety


def test_resume_after_interrupt_and_lost_records(source, reference, tmp_path, monkeypatch):
    out = tmp_path / "patterns"
    real_write, calls = patterns_build.write_pattern_shard, []

    def interrupted_write(*args, **kw):
        calls.append(args[1])
        if len(calls) == 2:
            raise KeyboardInterrupt  # Ctrl-C while the second shard is being written
        return real_write(*args, **kw)

    monkeypatch.setattr(patterns_build, "write_pattern_shard", interrupted_write)
    with pytest.raises(KeyboardInterrupt):
        build(source, out)
    monkeypatch.undo()
    assert list(open_patterns(out).manifest["shards"]) == ["0"] and len(open_patterns(out)) == SHARD
    stats = build(source, out)
    assert (stats["skipped"], stats["written"]) == (SHARD, N - SHARD)
    assert snapshot(out) == snapshot(reference)

    # a lost record, a deleted shard file and a stray temporary file: only those shards are redone
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    del manifest["shards"]["1"]
    (out / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2) + "\n")
    (out / "shards" / "shard-000002.npz").unlink()
    (out / "shards" / ".shard-000002.npz.k2j4.tmp").write_bytes(b"half a shard")
    stats = build(source, out)
    assert (stats["skipped"], stats["written"]) == (SHARD, N - SHARD)
    assert snapshot(out) == snapshot(reference) and not list(out.rglob("*.tmp"))


def test_incomplete_source_then_extended(tmp_path, reference):
    src = write_source(tmp_path / "renders", shards={0, 2})
    with pytest.warns(UserWarning, match="incomplete.*4 readable"):
        stats = build(src, tmp_path / "patterns")
    assert (stats["patterns"] == SHARD and not stats["source_complete"]
            and len(open_patterns(tmp_path / "patterns")) == 4)
    write_source(src)  # the render run resumes and completes the source
    stats = build(src, tmp_path / "patterns")
    assert (stats["skipped"], stats["written"]) == (SHARD, N - SHARD)
    shards = {k: v for k, v in snapshot(tmp_path / "patterns").items() if k.startswith("shards")}
    assert shards == {k: v for k, v in snapshot(reference).items() if k.startswith("shards")}


def test_other_settings_are_refused_without_touching(source, reference, tmp_path):
    out = tmp_path / "patterns"
    shutil.copytree(reference, out)
    before = snapshot(out)
    with pytest.raises(DatasetMismatchError, match=r"settings\.stereo\.max_disparity: 32 vs 48"):
        build(source, out, stereo=StereoSettings(max_disparity=48))
    with pytest.raises(DatasetMismatchError, match=r"settings\.crop: \"truth\" vs \"detector\""):
        build(source, out, crop="detector")
    other = write_source(tmp_path / "other-renders", shards={0}, seed=12)  # other samples
    with pytest.warns(UserWarning, match="incomplete"), pytest.raises(DatasetMismatchError, match="source_identity"):
        build(other, out)
    assert snapshot(out) == before


def test_patterns_of_another_depth_anchor_are_refused(source, reference, tmp_path):
    assert open_patterns(reference).manifest["settings"]["pattern"]["anchor"] == DEFAULT_ANCHOR
    # A folder built before the anchor was recorded (or with another one) is not extended.
    out = tmp_path / "patterns"
    shutil.copytree(reference, out)
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    manifest["settings"]["pattern"]["anchor"] = "percentile"
    (out / MANIFEST_NAME).write_text(json.dumps(manifest))
    before = snapshot(out)
    with pytest.raises(DatasetMismatchError, match=r"settings\.pattern\.anchor"):
        build(source, out)
    assert snapshot(out) == before


def test_the_papers_nose_tip_anchor_is_chosen_recorded_and_followed(source, reference, tmp_path):
    from stereohead.runtime.estimator import model_pattern_anchor
    from stereohead.train.config import TrainConfig
    from stereohead.train.core import train_pose_model
    from stereohead.train.data import load_pattern_sets

    out = tmp_path / "nose"
    build(source, out, anchor="percentile")
    nose, median = open_patterns(out), open_patterns(reference)
    assert nose.manifest["settings"]["pattern"]["anchor"] == "percentile"
    for i in range(N):
        a, b = nose[i], median[i]
        if not a.detected:
            continue
        np.testing.assert_array_equal(a.pattern[1], b.pattern[1])  # gray does not depend on the anchor
        head = (a.pattern[0] > 0) & (b.pattern[0] > 0)
        # the nose tip is the nearest point, so it is at 1; the median anchor puts it near 0.75
        assert a.pattern[0][head].max() > 0.97 > b.pattern[0][head].max()
        assert np.all(a.pattern[0][head] >= b.pattern[0][head] - 1e-6)  # depth 1 moved back: every cell brighter
    # the anchor is part of the layout: a folder of the other anchor is not extended
    with pytest.raises(DatasetMismatchError, match="anchor"):
        build(source, reference, anchor="percentile")
    with pytest.raises(ValueError, match="median"):
        build(source, tmp_path / "bad", anchor="nose")
    assert not (tmp_path / "bad").exists()
    # a model trained on them makes its estimator use the same anchor
    arrays, sources = load_pattern_sets([out], "depth+gray")
    model = train_pose_model(arrays["patterns"], arrays["pose"], arrays["identity"],
                             TrainConfig(inputs="depth+gray", hidden=4, epochs=1, val_identities=0), sources=sources)
    assert model_pattern_anchor(model.metadata) == "percentile"


def test_patterns_aimed_at_the_head_carry_poses_against_the_aim_and_their_model_turns_them_back(
        source, reference, tmp_path):
    from stereohead import Estimator
    from stereohead.frontend.aim import Aim, aimed_pose, camera_pose
    from stereohead.runtime.estimator import model_pattern_aim
    from stereohead.train.config import TrainConfig
    from stereohead.train.core import train_pose_model
    from stereohead.train.data import load_pattern_sets

    out = tmp_path / "aimed"
    build(source, out, aim="head")
    aimed, plain, src = open_patterns(out), open_patterns(reference), open_dataset(source)
    assert aimed.manifest["settings"]["pattern"]["aim"] == "head"
    assert "aim" not in plain.manifest["settings"]["pattern"]  # layouts from before the choice stay the same
    for i in range(N):
        a, b, s = aimed[i], plain[i], src[i]
        if not a.detected:
            np.testing.assert_array_equal(a.pose, s.pose)
            continue
        rotation = Aim.at_box(RIG, s.head_box).rotation
        np.testing.assert_allclose(a.pose, aimed_pose(s.pose, rotation), atol=1e-4)
        np.testing.assert_allclose(camera_pose(a.pose, rotation), s.pose, atol=1e-3)
        assert not np.allclose(a.pose, s.pose, atol=0.5)  # these heads are off the axis
        head = (a.pattern[0] > 0) & (b.pattern[0] > 0)
        assert head.sum() > 0.8 * (b.pattern[0] > 0).sum()  # the same head, seen from a little further round
    with pytest.raises(DatasetMismatchError):
        build(source, reference, aim="head")
    # a model trained on them gives poses against the aim, which its estimator turns back
    arrays, sources = load_pattern_sets([out], "depth+gray")
    model = train_pose_model(arrays["patterns"], arrays["pose"], arrays["identity"],
                             TrainConfig(inputs="depth+gray", hidden=4, epochs=1, val_identities=0), sources=sources)
    assert model_pattern_aim(model.metadata) == "head"
    with pytest.raises(UserError, match="mix aims"):
        load_pattern_sets([out, reference], "depth+gray")
    estimator = Estimator(RIG, model, filter=False, stereo=STEREO, distance=(0.7, 1.2))
    assert estimator.frontend.aim == "head"
    s = src[0]
    result = estimator.process(s.left, s.right)
    assert result.found and result.frontend.aim is not None
    net = model.predict(result.frontend.pattern[None])[0]
    np.testing.assert_allclose(result.raw, camera_pose(net, result.frontend.aim), atol=1e-4)
    assert not np.allclose(result.raw, net, atol=0.1)


def test_exact_depth_patterns_use_the_renderers_depth_in_the_same_crop(source, reference, tmp_path):
    out = tmp_path / "exact"
    build(source, out, depth="exact")
    exact, stereo, src = open_patterns(out), open_patterns(reference), open_dataset(source)
    assert exact.manifest["settings"]["depth"] == "exact" and "depth" not in stereo.manifest["settings"]
    for i in range(N):
        e, s = exact[i], src[i]
        if not e.detected:
            continue
        want = extract_pattern(s.left, s.depth, s.head_box)  # the stored depth, the true box
        np.testing.assert_allclose(e.pattern, want, atol=1e-6)
        assert not np.array_equal(e.pattern[0], stereo[i].pattern[0])
    det = tmp_path / "exact-det"
    build(source, det, crop="detector", depth="exact")
    for i in range(N):
        p = open_patterns(det)[i]
        if p.detected:  # the detector's box, the true depth
            np.testing.assert_allclose(p.pattern, extract_pattern(src[i].left, src[i].depth, p.box), atol=1e-6)
    with pytest.raises(ValueError, match="exact"):
        build(source, tmp_path / "bad", depth="lidar")
    assert not (tmp_path / "bad").exists()


def test_bad_arguments_are_named(source, reference, tmp_path):
    with pytest.raises(FileNotFoundError, match="missing"):
        build(tmp_path / "missing", tmp_path / "out")
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "cat.jpg").write_bytes(b"jpeg")
    with pytest.raises(NotADatasetError):
        build(folder, tmp_path / "out")
    with pytest.raises(NotADatasetError, match="cat.jpg"):
        build(source, folder)
    with pytest.raises(NotADatasetError, match="not a folder"):
        build(source, folder / "cat.jpg")
    with pytest.raises(ValueError, match="source dataset itself"):
        build(source, source)
    shutil.copytree(source, tmp_path / "copy")
    with pytest.raises(NotADatasetError, match="stereohead-dataset"):
        build(source, tmp_path / "copy")  # a rendered dataset is no pattern folder
    with pytest.raises(ValueError, match="'sideways'.*truth, detector"):
        build(source, tmp_path / "out", crop="sideways")
    with pytest.raises(ValueError, match="'haar'.*disparity"):
        build(source, tmp_path / "out", crop="detector", detector="haar")
    with pytest.raises(ValueError, match="workers"):
        build(source, tmp_path / "out", workers=0)
    with pytest.raises(NotADatasetError, match="stereohead-patterns"):
        open_patterns(source)
    with pytest.raises(FileNotFoundError):
        open_patterns(tmp_path / "missing")
    assert not (tmp_path / "out").exists() and [p.name for p in folder.iterdir()] == ["cat.jpg"]


def test_pattern_writer_from_arrays(tmp_path):
    rng = np.random.default_rng(3)
    n = 7
    arrays = {
        "pattern": rng.uniform(0, 1, (n, 2, PATTERN_HEIGHT, PATTERN_WIDTH)).astype(np.float32),
        "pose": rng.uniform(-40, 40, (n, 3)).astype(np.float32), "identity": np.arange(n) % 2,
        "lighting": ["neon"] * n, "lux": np.full(n, 230.0), "scenario": ["portrait"] * n,
        "sequence": np.arange(n), "frame": np.zeros(n, int), "detected": np.arange(n) != 3,
        "box": np.tile([10, 20, 40, 60], (n, 1)), "source_index": np.arange(n),
    }
    with PatternWriter(tmp_path / "p", {"crop": "truth"}, RIG, n=n, shard_size=3) as writer:
        writer.write_arrays(arrays)
        writer.finish()
    a = open_patterns(tmp_path / "p", "gray").arrays()
    np.testing.assert_array_equal(a["patterns"][:, 0], arrays["pattern"][:, 1])
    np.testing.assert_array_equal(a["pose"], arrays["pose"])
    assert a["detected"].tolist() == arrays["detected"].tolist() and a["lighting"].tolist() == ["neon"] * n
    with PatternWriter(tmp_path / "q", {"crop": "truth"}, RIG, n=n, shard_size=3) as writer:
        with pytest.raises(ValueError, match=r"'pattern'.*\[0, 1\]"):
            writer.write_arrays({**arrays, "pattern": arrays["pattern"] * 2})
        with pytest.raises(ValueError, match="'pose' has shape"):
            writer.write_arrays({**arrays, "pose": arrays["pose"][:, :2]})
        with pytest.raises(ValueError, match="'identity' must be int"):
            writer.write_arrays({**arrays, "identity": arrays["identity"] + 0.5})
        with pytest.raises(ValueError, match="missing fields.*box"):
            writer.write_arrays({k: v for k, v in arrays.items() if k != "box"})
        assert writer.pending_shards() == [(0, 0, 3), (1, 3, 6), (2, 6, 7)]


# --------------------------------------------------------------------------- preview and CLI


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_preview_sheet(reference, tmp_path):
    out = pattern_sheet(reference, tmp_path / "sheet.png", n=5)
    width, height = png_size(out)
    assert 1000 < width < 1600 and 150 < height < 600  # 4 patterns a row, 2 rows
    moved = pattern_sheet(reference, tmp_path / "moved.png", n=5, source=tmp_path / "gone")
    assert png_size(moved) == (width, height)  # the patterns alone when the source is not found


def test_cli(source, reference, tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["patterns", str(source), "--out", str(out), "--quiet", "--workers", "1",
                 "--max-disparity", "32"]) == 0
    printed = capsys.readouterr().out
    assert f"{out}: {N} patterns" in printed and "detected 9 (90.0%)" in printed and "pairs/s" in printed
    assert snapshot(out) == snapshot(reference) and png_size(out / "preview.png")[0] > 1000
    assert main(["patterns", str(source), "--out", str(out), "--quiet", "--max-disparity", "48"]) == 2
    assert "settings.stereo.max_disparity" in capsys.readouterr().err
    assert main(["patterns", str(tmp_path / "missing"), "--quiet"]) == 2
    assert main(["patterns", str(source), "--out", str(out), "--quiet", "--block-size", "4"]) == 2
    assert "block_size" in capsys.readouterr().err
    # Patterns of another refinement are other patterns: the dataset is not extended with them.
    assert main(["patterns", str(source), "--out", str(out), "--quiet", "--max-disparity", "32",
                 "--refine-method", "step"]) == 2
    assert 'settings.stereo.refine_method: "plane" vs "step"' in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        main(["patterns", str(source), "--crop", "sideways"])
    assert exit_info.value.code == 2


def test_cli_refuses_an_unknown_detector_before_reading_anything(tmp_path, capsys):
    from stereohead.cli import main

    out = tmp_path / "patterns"
    assert main(["patterns", str(tmp_path / "missing"), "--out", str(out), "--detector", "foo"]) == 2
    assert "unknown detector 'foo'" in capsys.readouterr().err
    assert not out.exists()
