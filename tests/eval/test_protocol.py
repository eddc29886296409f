"""The paper's protocols: who is trained and tested on what, the tables beside the paper's, and reuse."""

import json

import numpy as np
import pytest

from stereohead.eval.paper import PAPER
from stereohead.eval.protocol import COLLECTIONS, PROTOCOLS, run_protocol
from stereohead.eval.store import FrameSplit

TINY = {"resolution": "160x120", "spp": 4, "head_detail": "test"}


def test_frame_split_parts_are_disjoint_cover_the_frames_and_repeat():
    split = FrameSplit(0.2, seed=3)
    train, test = split.indices(50, "train"), split.indices(50, "test")
    assert len(test) == 10 and len(train) == 40
    assert not set(train) & set(test) and sorted({*train, *test}) == list(range(50))
    np.testing.assert_array_equal(test, FrameSplit(0.2, seed=3).indices(50, "test"))
    assert not np.array_equal(test, FrameSplit(0.2, seed=4).indices(50, "test"))
    with pytest.raises(ValueError, match="test_share"):
        FrameSplit(1.0)


def test_collections_follow_the_paper():
    portrait, robot = COLLECTIONS["portrait"], COLLECTIONS["robot"]
    assert (portrait.people, portrait.frames, portrait.scenario) == (10, 500, "portrait")
    assert len(portrait.lighting) == 2 and portrait.lighting[0] == "daylight"
    assert (robot.people, robot.frames, robot.scenario) == (6, 1000, "robot")
    assert set(PROTOCOLS) == {"multi-user", "new-user", "changed-lighting", "robot"}
    c = portrait.render_config(portrait.identities()[0], "side-lamp", 0.1)
    assert c.n == c.sequence_length == 50 and c.sampler == "sequence" and c.resolution == (640, 480)
    assert c.identities == (300, 301) and c.lighting == ["side-lamp"]
    # a person's two recordings are two motions, not one relit, and no two people make one motion
    # in one place
    from stereohead.render.recipe import sample_spec

    configs = [portrait.render_config(p, light, 0.1) for p in portrait.identities() for light in portrait.lighting]
    specs = [sample_spec(config, 7) for config in configs]
    assert len({config.seed for config in configs}) == len(configs)
    assert len({s.scene_seed for s in specs}) == len(specs)
    assert len({tuple(np.round(s.pose.as_array(), 6)) for s in specs}) == len(specs)
    robot_seeds = {robot.render_config(p, "neon", 0.05).seed for p in robot.identities()}
    assert len(robot_seeds) == robot.people and not robot_seeds & {config.seed for config in configs}
    with pytest.raises(ValueError, match="not one of portrait's people"):
        portrait.render_config(299, "daylight", 0.1)
    with pytest.raises(ValueError, match="identities"):
        portrait.render_config(300, "daylight", 0.1, {"identities": "0:2"})


def test_a_fraction_films_the_same_looking_around_at_a_lower_frame_rate():
    from stereohead.render.recipe import sample_spec

    portrait = COLLECTIONS["portrait"]
    full, tenth = portrait.render_config(300, "daylight", 1.0), portrait.render_config(300, "daylight", 0.1)
    assert tenth.n == 50 and tenth.frame_rate == pytest.approx(full.frame_rate / 10)
    # frame k of the tenth is frame 10 k of the paper's sequence: the same 20 s of poses, not its first 2 s
    for k in (0, 7, 23, 49):
        np.testing.assert_allclose(sample_spec(tenth, k).pose.as_array(), sample_spec(full, 10 * k).pose.as_array(),
                                   atol=1e-9)
    spread = np.ptp([sample_spec(tenth, k).pose.pan for k in range(50)])
    assert spread > 60  # a person looking around the room for 20 s, not holding one gaze


def test_robot_protocol_holds_out_people_and_frames_and_reuses_its_work(tmp_path, mi):
    from stereohead import load_model

    lines = []
    doc = run_protocol("robot", tmp_path, fraction=0.01, inputs=("gray",), render=TINY, progress=False,
                       say=lines.append)
    people = COLLECTIONS["robot"].identities()
    new = doc["results"]["new-user"]["paper"]["gray"]
    assert [f["identity"] for f in new["folds"]] == people  # each person left out once
    assert new["pan_mae"] == pytest.approx(np.mean([f["pan_mae"] for f in new["folds"]]))  # mean over the folds
    multi = doc["results"]["multi-user"]["paper"]["gray"]
    assert multi["n"] == 6 * 2  # a fifth of each person's 10 frames
    for f in (multi, new):
        assert 0 <= f["drr10"] <= f["drr20"] <= 1 and 0 <= f["detection_rate"] <= 1
    # the new-user models never saw the person they are tested on
    models = sorted((tmp_path / "store" / "models").iterdir())
    assert len(models) == 6 + 1
    trained_on = [set(load_model(m).metadata["training"]["train_identities"])
                  | set((load_model(m).metadata["training"]["validation"] or {}).get("identities", []))
                  for m in models]
    assert sum(ids == set(people) for ids in trained_on) == 1  # the multi-user model: everyone
    left_out = [set(people) - ids for ids in trained_on if ids != set(people)]
    assert all(len(d) == 1 for d in left_out) and sorted(min(d) for d in left_out) == people
    stats = doc["poses"]
    assert stats["n"] == 60 and sum(stats["histogram"]["pan"]) == 60
    tables = (tmp_path / "tables.md").read_text()
    paper = PAPER[("robot", "new-user")]["gray"]
    assert f"{paper[0]:.1f} / {paper[1]:.1f}" in tables and "Tables 3 and 4" in tables
    assert json.loads((tmp_path / "tables.json").read_text())["robot"]["results"] == doc["results"]
    # run again: nothing is rendered, built, trained or scored anew
    again = run_protocol("robot", tmp_path, fraction=0.01, inputs=("gray",), render=TINY, progress=False,
                         say=lambda line: None)
    assert again["results"] == doc["results"]
    assert all(s["built"] == 0 for s in again["cost"]["this_run"].values())
    # another input kind joins the earlier figures in the same tables, which are kept
    more = run_protocol("robot", tmp_path, fraction=0.01, inputs=("depth",), render=TINY, progress=False,
                        say=lambda line: None)
    assert more["inputs"] == ["gray", "depth"] and more["results"]["new-user"]["paper"]["gray"] == new
    assert "depth" in more["results"]["new-user"]["paper"] and more["cost"]["built"]["train"]["count"] == 14
    # other settings would replace those tables: refused before any work, the tables kept
    before = (tmp_path / "results" / "robot.json").read_text()
    with pytest.raises(ValueError, match="other anchor; give another --out"):
        run_protocol("robot", tmp_path, fraction=0.01, inputs=("gray",), anchor="percentile", render=TINY,
                     progress=False, say=lambda line: None)
    assert (tmp_path / "results" / "robot.json").read_text() == before

    # the renderer's exact depth behind the same crops, scored on the test frames' patterns
    exact = run_protocol("robot", tmp_path / "exact", fraction=0.01, inputs=("gray",), render=TINY,
                         depth="exact", scoring="patterns", store_dir=tmp_path / "store", progress=False,
                         say=lambda line: None)
    assert exact["cost"]["this_run"]["render"]["built"] == 0  # the same renders
    e = exact["results"]["multi-user"]["paper"]["gray"]
    assert e["n"] == 12 and 0 <= e["detection_rate"] <= 1 and e["drr10"] <= e["n_answered"] / e["n"]
    assert "exact depth" in (tmp_path / "exact" / "tables.md").read_text()
    with pytest.raises(ValueError, match="stereo"):
        run_protocol("robot", tmp_path / "x", depth="exact")


def test_bad_protocol_arguments_are_one_line(tmp_path):
    for kwargs, word in (({"fraction": 0}, "fraction"), ({"recipes": ("cnn",)}, "recipe"),
                         ({"inputs": ("rgb",)}, "rgb"), ({"anchor": "nose"}, "anchor")):
        with pytest.raises(ValueError, match=word):
            run_protocol("new-user", tmp_path / "x", **kwargs)
    with pytest.raises(ValueError, match="multi-user"):
        run_protocol("portrait", tmp_path / "x")
    assert not (tmp_path / "x").exists()


def test_the_command_lists_protocols_and_names_bad_input(tmp_path, capsys):
    from stereohead.cli import main

    assert main(["protocol", "--list"]) == 0
    assert "Tables 3 and 4" in capsys.readouterr().out
    assert main(["protocol", "new-user", "--out", str(tmp_path / "o"), "--render", "spp"]) == 2
    assert "KEY=VALUE" in capsys.readouterr().err
    assert main(["protocol", "new-user", "--out", str(tmp_path / "o"), "--render", "spp=many"]) == 2
    err = capsys.readouterr().err.strip()
    assert "spp" in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_key_value_flags_become_typed_settings():
    from stereohead.cli.experiments import settings

    parsed = settings(["spp=4", "lux=35.5", "head-detail=test", "denoise=False", "seed=1", "seed=2"], "--render")
    assert parsed == {"spp": 4, "lux": 35.5, "head_detail": "test", "denoise": False, "seed": 2}
    assert [type(parsed[k]) for k in ("spp", "lux", "head_detail", "denoise")] == [int, float, str, bool]
    assert settings([], "--train") == {}
    for bad in ("spp", "=4"):
        with pytest.raises(ValueError, match=r"--train takes KEY=VALUE"):
            settings([bad], "--train")
