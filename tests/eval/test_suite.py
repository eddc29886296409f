"""The default validation suite's definition, its per-set thresholds and the per-set gate (nothing rendered)."""

import json
from pathlib import Path

import numpy as np
import pytest

from stereohead.cli import main
from stereohead.errors import UserError
from stereohead.eval.frames import GROUPS, FrameRecords, summarize_frames
from stereohead.eval.gate import Thresholds, gate_failures, set_thresholds_from_toml, write_report
from stereohead.eval.suite import (
    SUITE_VERSION,
    default_suite_dir,
    random_pose_sets,
    render_suite,
    suite_sets,
    suite_thresholds,
    thresholds_file,
)
from stereohead.render.config import load_config
from stereohead.render.recipe import sample_spec
from stereohead.scenes.poses import SEQUENCE_SAMPLERS

TRAINING_IDS = set(range(0, 80))  # the default training range


def _configs(version):
    return {name: load_config(None, **settings, out=f"unused/{name}") for name, settings in suite_sets(version).items()}


def test_v4_is_the_default_and_its_sets_are_random_poses_but_one_sequence_set():
    assert SUITE_VERSION == 4
    configs = _configs(4)
    randoms = random_pose_sets(4)
    sequences = [name for name in configs if name not in randoms]
    assert len(sequences) == 1 and configs[sequences[0]].sampler in SEQUENCE_SAMPLERS
    assert all(configs[name].sampler == "random" for name in randoms)
    for name, c in configs.items():
        assert not TRAINING_IDS & set(range(*c.identities)), name
        assert c.distance is None, name  # each scenario's own band; the estimator at its defaults
    cases = {(c.scenario[0], c.resolution, c.camera) for name, c in configs.items() if name in randoms}
    assert cases == {("portrait", (640, 480), "ideal"), ("portrait", (320, 240), "ideal"),
                     ("robot", (640, 480), "ideal"), ("desk", (640, 480), "ideal"), ("desk", (320, 240), "ideal"),
                     ("portrait", (640, 480), "real")}
    assert all(len(c.scenario) == 1 for c in configs.values())  # a set is one case, so its row means one thing


def test_v4_sequences_are_of_ten_people_or_more():
    (name,) = [n for n in suite_sets(4) if n not in random_pose_sets(4)]
    c = _configs(4)[name]
    people = {}
    for i in range(c.n):
        spec = sample_spec(c, i)
        people.setdefault(spec.sequence, set()).add(spec.identity)
    assert all(len(ids) == 1 for ids in people.values())  # one person through a sequence
    assert len(people) >= 10 and len(set().union(*people.values())) == len(people)


def test_the_shipped_models_record_is_made_on_the_sets_of_v4():
    import stereohead

    record = json.loads((Path(stereohead.__file__).parent / "pretrained" / "recommended" / "validation.json")
                        .read_text())
    configs = _configs(4)
    assert [d["path"] for d in record["datasets"]] == list(configs)
    for d in record["datasets"]:
        c = configs[d["path"]]
        assert (d["n"], d["scenario"], d["identities"]) == (c.n, c.scenario, list(c.identities))
        assert (d["rig"]["width"], d["rig"]["height"]) == c.resolution
    assert suite_thresholds(3) is None  # v3 (the first model's record): one gate over all frames, the flags
    assert default_suite_dir(3).name == "validation-suite-v3" and default_suite_dir().name == "validation-suite-v4"


def test_the_v4_thresholds_file_names_exactly_the_random_pose_sets():
    gate = suite_thresholds(4)
    assert list(gate) == random_pose_sets(4)
    for t in gate.values():
        assert t.min_detection == 0.97 and t.max_false_detection == 0.02
    # a set at 640x480 is held to at least the limits of the same scenario at 320x240
    configs = _configs(4)
    for name, t in gate.items():
        smaller = [o for o in gate if configs[o].resolution < configs[name].resolution
                   and configs[o].scenario == configs[name].scenario and configs[o].camera == configs[name].camera]
        for o in smaller:
            assert t.max_pan_mae <= gate[o].max_pan_mae and t.max_tilt_mae <= gate[o].max_tilt_mae


def test_bad_suites_and_thresholds_files_are_one_line_errors(tmp_path, capsys):
    for call in (lambda: suite_sets(9), lambda: render_suite(tmp_path, version=9), lambda: default_suite_dir(9)):
        with pytest.raises(UserError, match="no validation suite version 9; known: 3, 4"):
            call()
    own = thresholds_file(4).read_text()
    odd = tmp_path / "odd.toml"
    odd.write_text(own + "\n[studio640-random]\nmax_pan_mae = 1.0\n")
    with pytest.raises(UserError, match=r"unknown set\(s\) studio640-random; the suite's random-pose sets: portrait"):
        suite_thresholds(4, odd)
    odd.write_text(own.replace("[desk320-random]", "[desk320-sequence]"))
    with pytest.raises(UserError, match="unknown set"):
        suite_thresholds(4, odd)
    short = tmp_path / "short.toml"
    short.write_text("[portrait640-random]\nmax_pan_mae = 4.0\n")
    with pytest.raises(UserError, match="gives no thresholds for portrait320-random"):
        suite_thresholds(4, short)
    assert set(set_thresholds_from_toml(short)) == {"portrait640-random"}  # no names given: any sets
    short.write_text("[portrait640-random]\nmax_pan = 4.0\n")
    with pytest.raises(UserError, match=r"\[portrait640-random\]: unknown threshold\(s\) max_pan"):
        set_thresholds_from_toml(short)
    short.write_text("[portrait640-random]\nmax_false_detection = 2\n")
    with pytest.raises(UserError, match="max_false_detection is a share"):
        set_thresholds_from_toml(short)
    for argv, message in ((["--suite", "9"], "no validation suite version 9"),
                          (["--max-pan-mae", "8"], "suite v4 gates each set by its own thresholds"),
                          (["--data", str(tmp_path), "--suite", "4"], "--suite picks the default suite")):
        assert main(["validate", *argv, "--suite-dir", str(tmp_path), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1


def _records(per_set: dict) -> FrameRecords:
    """Frames of datasets ``name -> (pan errors, found, iou, is_sequence)``, the truth all zero."""
    pan = np.concatenate([np.asarray(v[0], float) for v in per_set.values()])
    n = len(pan)
    names = np.concatenate([[k] * len(v[0]) for k, v in per_set.items()])
    estimate = np.stack([pan, np.ones(n), np.zeros(n)], axis=1)
    labels = {g: names if g == "dataset" else np.array(["x"] * n) for g in GROUPS}
    return FrameRecords(truth=np.zeros((n, 3)), estimate=estimate, raw=estimate.copy(),
                        found=np.concatenate([v[1] for v in per_set.values()]), predicted=np.zeros(n, bool),
                        iou=np.concatenate([v[2] for v in per_set.values()]), ray=np.zeros((n, 2)),
                        ms=np.full(n, 10.0),
                        timings={"network": np.full(n, 10.0)}, labels=labels, sequence=np.arange(n),
                        is_sequence=np.concatenate([[v[3]] * len(v[0]) for v in per_set.values()]),
                        datasets=list(per_set))


def test_each_set_meets_its_own_thresholds_and_sequences_are_apart(tmp_path):
    ok = np.ones(100, bool)
    rec = _records({"near": ([3.0] * 100, ok, np.full(100, 0.8), False),
                    "far": ([5.0] * 97 + [50.0] * 3, ok, np.r_[np.full(97, 0.8), np.full(3, 0.1)], False),
                    "seq": ([90.0] * 20, np.zeros(20, bool), np.zeros(20), True)})
    m = summarize_frames(rec)
    assert m["random_poses"]["n_frames"] == 200 and "seq" in m["groups"]["dataset"]
    loose = {"near": Thresholds(max_pan_mae=4, max_tilt_mae=3.5, min_detection=0.97, max_false_detection=0.02),
             "far": Thresholds(max_pan_mae=8, max_tilt_mae=4.5, min_detection=0.97, max_false_detection=0.05)}
    assert gate_failures(m, loose) == []  # the sequences find nothing and are not gated
    strict = {**loose, "near": Thresholds(max_pan_mae=2.5), "far": Thresholds(max_false_detection=0.02)}
    # far's false boxes, diluted among all random poses, would pass the limit that far alone misses
    assert Thresholds(max_false_detection=0.02).failures(m["random_poses"]) == []
    failures = gate_failures(m, strict)
    assert [f.split(" ")[:2] for f in failures] == [["near:", "pan_mae"], ["far:", "false_detection_rate"]]
    out = write_report(rec, m, tmp_path, "model", strict, failures, suite=4)
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["suite"] == 4 and not doc["passed"] and doc["thresholds"]["near"]["max_pan_mae"] == 2.5
    assert doc["sets"]["far"] == {"passed": False, "failures": [failures[1].removeprefix("far: ")]}
    report = (out / "report.md").read_text()
    headline = report[report.index("## Random poses"):report.index("## Reported apart")]
    assert [line.split(" | ")[0] for line in headline.splitlines() if line.startswith("| ") and "---" not in line][1:] \
        == ["| near", "| far", "| all random poses"]
    assert "| **fail** |" in headline and "| seq |" in report[report.index("## Reported apart"):]
