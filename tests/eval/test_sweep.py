"""Lighting sweeps: the config's grid, the content-keyed store, resuming, results and the Figure 3 pooling."""

import csv
import json

import numpy as np
import pytest

from stereohead.eval.store import Store, content_key
from stereohead.eval.sweep import (
    COG,
    METRIC_COLUMNS,
    RESULT_COLUMNS,
    SweepConfig,
    changed_lighting,
    list_presets,
    load_sweep,
    plan_sweep,
    run_sweep,
)

TINY = {
    "sweep": {"train_lighting": ["daylight"], "test_lighting": ["daylight", "neon"], "test_lux": [230, 35],
              "inputs": ["gray", "cog"], "n_train": 12, "n_test": 3, "train_identities": "0:4",
              "test_identities": "80:82", "seed": 7},
    "render": {"resolution": "160x120", "spp": 4, "head_detail": "test"},
    "train": {"epochs": 2, "hidden": 8, "val-identities": 0},
}


def _config(**sweep) -> SweepConfig:
    return SweepConfig.from_dict({**TINY, "sweep": {**TINY["sweep"], **sweep}}, name="tiny")


def test_content_key_ignores_key_order_and_tuples_but_not_values():
    a = content_key({"x": (1, 2), "y": {"b": 1, "a": 2}})
    assert a == content_key({"y": {"a": 2, "b": 1}, "x": [1, 2]})
    assert a != content_key({"x": [1, 3], "y": {"a": 2, "b": 1}})
    assert len(a) == 16


def test_grid_has_one_cell_per_model_and_one_row_per_test_light_and_lux():
    config = SweepConfig.from_dict({
        **TINY, "sweep": {**TINY["sweep"], "train_lighting": ["daylight", ["neon", "side-lamp"]],
                          "inputs": ["gray", "depth+gray", "cog"]},
        "axes": {"spp": [4, 8]}, "train": {"epochs": 2, "a": {"hidden": 8}, "b": {"hidden": 16}}})
    cells = config.cells()
    nets = [c for c in cells if c.inputs != COG]
    assert len(nets) == 2 * 2 * 2 * 2  # axes x training lights x recipes x kinds
    assert sum(c.inputs == COG for c in cells) == 2  # once per axes value: cog trains nothing
    assert {c.train_config().hidden for c in nets} == {8, 16}
    assert all(c.train_config().epochs == 2 for c in nets)  # the flat [train] keys are common
    mixed = next(c for c in nets if len(c.train_lighting) == 2)
    assert mixed.train_render_config().lighting == ["neon", "side-lamp"]
    assert mixed.columns("neon", 35.0)["train_lighting"] == "neon+side-lamp"
    assert config.axis_columns() == ("recipe", "spp")
    plan = plan_sweep(config)
    assert plan["cells"] == len(cells) * 2 * 2
    assert plan["training_sets"] == 2 * 2 and plan["test_sets"] == 2 * 2 * 2 and plan["trainings"] == 16
    # test sets are full frames of the test people, paired across lights (one seed); training sets follow [train_render]
    cell = nets[0]
    t = cell.test_render_config("neon", 35.0)
    assert t.window is None and t.identities == (80, 82) and t.lux == [35.0] and t.seed == config.seed + 1
    assert cell.test_render_config("daylight", 230.0).seed == t.seed


@pytest.mark.parametrize("change, words", [
    ({"test_identities": "2:6"}, ["overlap"]),
    ({"inputs": ["grey"]}, ["grey"]),
    ({"test_lighting": ["candle"]}, ["candle", "daylight"]),
    ({"n_test": 0}, ["n_test"]),
    ({"colour": 1}, ["colour"]),
    ({"test_lux": []}, ["test_lux"]),
])
def test_bad_sweep_settings_are_one_line_naming_the_problem(change, words):
    with pytest.raises(ValueError) as e:
        _config(**change)
    assert "\n" not in str(e.value)
    for w in words:
        assert w in str(e.value)


def test_bad_tables_name_the_key():
    for data, word in (({**TINY, "train": {"epoch": 2}}, "epoch"), ({**TINY, "render": {"lux": [1]}}, "lux"),
                       ({**TINY, "render": {"spp": "many"}}, "spp"), ({**TINY, "axes": {"spp": 4}}, "spp"),
                       ({**TINY, "extra": {}}, "extra")):
        with pytest.raises(ValueError, match=word):
            SweepConfig.from_dict(data)


def test_shipped_presets_load_and_share_their_data():
    presets = list_presets()
    assert {"changed-lighting", "changed-lighting-cnn", "lux", "harsh-lighting"} <= set(presets)
    assert all(presets.values())  # each says what it is
    configs = {name: load_sweep(name) for name in presets}
    lux = configs["lux"]
    assert min(lux.test_lux) <= 10 and {230.0, 110.0, 35.0} <= set(lux.test_lux)
    assert COG in lux.inputs
    paper, cnn = configs["changed-lighting"], configs["changed-lighting-cnn"]
    assert paper.train_lighting == (("daylight",),) and {"neon", "side-lamp"} <= set(paper.test_lighting)
    # the two recipes' training sets are one dataset, so a shared store renders it once
    a, b = paper.cells()[0], cnn.cells()[0]
    assert a.train_render_config().settings() == b.train_render_config().settings()
    assert a.train_config().network == "mlp" and b.train_config().network == "cnn"
    with pytest.raises(FileNotFoundError, match="changed-lighting"):
        load_sweep("no-such-sweep")


def test_changed_lighting_pools_cells_by_their_frames():
    def row(kind, light, pan, n, answered, drr10, train="daylight"):
        return {"train_lighting": train, "test_lighting": light, "test_lux": 230.0, "inputs": kind, "pan_mae": pan,
                "tilt_mae": 1.0, "roll_mae": 1.0, "drr10": drr10, "drr20": 1.0, "detection_rate": 1.0, "n": n,
                "n_answered": answered}

    rows = [row("gray", "daylight", 5.0, 10, 10, 0.9), row("gray", "neon", 10.0, 10, 10, 0.5),
            row("gray", "side-lamp", 20.0, 10, 5, 0.2), row("gray", "neon", 99.0, 10, 10, 0.0, train="neon"),
            row(COG, "daylight", 30.0, 10, 10, 0.1, train=""), row(COG, "neon", 40.0, 10, 10, 0.1, train="")]
    entries = {e["inputs"]: e for e in changed_lighting(rows)}
    gray = entries["gray"]
    assert gray["trained"]["pan_mae"] == pytest.approx(5.0)
    assert gray["changed"]["pan_mae"] == pytest.approx((10 * 10 + 20 * 5) / 15)  # over answered frames
    assert gray["changed"]["drr10"] == pytest.approx((0.5 * 10 + 0.2 * 10) / 20)  # over all frames
    assert gray["changed_lights"] == ["neon", "side-lamp"] and gray["paper_pan"] == 13.9
    assert entries[COG]["changed"]["pan_mae"] == pytest.approx(40.0)  # the model trained under neon is left out


def test_sweep_runs_resumes_and_reuses_what_its_store_holds(tmp_path, mi):
    config = _config()
    out, store_dir = tmp_path / "out", tmp_path / "store"
    said = []

    def stop_after_two(line):
        said.append(line)
        if len(said) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(config, out, store_dir, progress=False, say=stop_after_two)
    partial = json.loads((out / "results.json").read_text())
    assert len(partial["rows"]) == 2  # each cell is written as soon as it is done

    doc = run_sweep(config, out, store_dir, progress=False, say=lambda line: None)
    rows = doc["rows"]
    assert len(rows) == plan_sweep(config)["cells"] == 8
    assert rows[:2] == partial["rows"]  # carried on: the first cells were reused, not redone
    assert doc["cost"]["this_run"]["steps"]["train"] == {"built": 0, "reused": 1, "seconds": 0.0, "renders": 0}
    assert [f.name for f in (store_dir / "models").iterdir() if not f.is_dir()] == []  # no training checkpoint left
    for r in rows:
        assert 0 <= r["detection_rate"] <= 1 and r["n"] == 3
        assert (r["train_lighting"] == "") == (r["inputs"] == COG)
        assert r["pan_mae"] is None or 0 <= r["pan_mae"] <= 180
        if r["inputs"] == COG:
            assert r["tilt_mae"] is None  # cog gives pan only
    with open(out / "results.csv") as fh:
        table = list(csv.DictReader(fh))
    assert list(table[0]) == [*RESULT_COLUMNS, *METRIC_COLUMNS]
    assert [(t["test_lighting"], t["test_lux"]) for t in table[:4]] == [
        ("daylight", "230"), ("daylight", "35"), ("neon", "230"), ("neon", "35")]
    for name in ("heatmap-gray.png", "heatmap-cog.png", "figure3.png", "lux.png"):
        assert (out / name).stat().st_size > 1000

    # a finished sweep run again builds nothing and gives the same rows
    again = run_sweep(config, out, store_dir, progress=False, say=lambda line: None)
    assert again["rows"] == rows
    assert all(s["built"] == 0 for s in again["cost"]["this_run"]["steps"].values())

    # the paired test sets: the same people in the same poses under each light
    from stereohead import open_dataset

    store = Store(store_dir, progress=False)
    day = open_dataset(store.dataset(config.cells()[0].test_render_config("daylight", 230.0)))
    neon = open_dataset(store.dataset(config.cells()[0].test_render_config("neon", 35.0)))
    assert all(s.reused for s in store.steps)
    np.testing.assert_allclose([s.pose for s in day], [s.pose for s in neon])
    assert [s.identity for s in day] == [s.identity for s in neon]
    assert {s.lighting for s in neon} == {"neon"}


def test_a_dataset_rendered_by_hand_with_the_same_settings_is_found(tmp_path, mi):
    from stereohead.render.runner import render_dataset

    store = Store(tmp_path / "store", progress=False)
    config = _config(n_test=2).cells()[0].test_render_config("neon", 35.0)
    render_dataset(config.replace(out=str(tmp_path / "store" / "renders" / "my-own-name")), progress=False)
    found = store.dataset(config)
    assert found.name == "my-own-name" and store.steps[-1].reused
    other = store.dataset(config.replace(n=3))  # another size is another dataset
    assert other.name != "my-own-name" and not store.steps[-1].reused


def test_a_larger_dataset_starts_from_the_shards_of_a_smaller_one(tmp_path, mi):
    from stereohead import open_dataset

    store = Store(tmp_path / "store", progress=False)
    config = _config(n_test=2).cells()[0].test_render_config("daylight", 230.0).replace(shard_size=1)
    small = store.dataset(config)
    large = store.dataset(config.replace(n=3))
    assert store.steps[-1].renders == 1  # only the new sample was rendered
    for k in (0, 1):  # the same files, linked, not copied
        name = f"shards/shard-{k:06d}.npz"
        assert (small / name).stat().st_ino == (large / name).stat().st_ino
    a, b = open_dataset(small), open_dataset(large)
    assert len(b) == 3 and a.manifest["n"] == 2  # the smaller one is untouched
    np.testing.assert_array_equal(a[1].left, b[1].left)
    # and it renders like a dataset made at its size in one go
    whole = Store(tmp_path / "other", progress=False).dataset(config.replace(n=3))
    np.testing.assert_array_equal(open_dataset(whole)[2].left, b[2].left)


def test_a_folder_of_another_sweep_is_refused(tmp_path, mi):
    config = _config(inputs=["cog"], test_lighting=["daylight"], test_lux=[230], n_test=1)
    run_sweep(config, tmp_path / "out", progress=False, plots=False, say=lambda line: None)
    before = (tmp_path / "out" / "results.json").read_text()
    with pytest.raises(ValueError, match="another sweep"):
        run_sweep(_config(inputs=["cog"], test_lighting=["daylight"], test_lux=[230], n_test=2), tmp_path / "out",
                  progress=False, say=lambda line: None)
    assert (tmp_path / "out" / "results.json").read_text() == before  # nothing written is lost


def test_the_command_lists_presets_and_refuses_a_bad_file_in_one_line(tmp_path, capsys):
    from stereohead.cli import main

    assert main(["sweep", "--list"]) == 0
    listed = capsys.readouterr().out
    assert "changed-lighting" in listed and "lux" in listed
    assert main(["sweep", "changed-lighting", "--plan"]) == 0
    assert "12 cells" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text('[sweep]\ntrain_lighting = ["daylight"]\ntest_lighting = ["neon"]\ntest_lux = [230]\n'
                   'inputs = ["gray"]\ntrain_identities = "0:20"\ntest_identities = "10:30"\n')
    assert main(["sweep", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "overlap" in err and "bad.toml" in err
    assert not (tmp_path / "out").exists()


def test_given_models_are_scored_beside_and_never_on_their_own_people(tmp_path, mi, model_dir):
    data = {"sweep": {"test_lighting": ["daylight"], "test_lux": [230], "n_test": 2, "test_identities": "80:82"},
            "render": TINY["render"], "models": {"mine": str(model_dir)}}
    config = SweepConfig.from_dict(data)
    assert plan_sweep(config)["trainings"] == 0 and plan_sweep(config)["training_sets"] == 0
    doc = run_sweep(config, tmp_path / "out", progress=False, plots=False, say=lambda line: None)
    (row,) = doc["rows"]
    assert row["train_lighting"] == "model mine" and row["inputs"] == "depth+gray" and row["n"] == 2
    assert doc["cost"]["this_run"]["steps"].get("train") is None  # nothing trained
    with pytest.raises(ValueError, match="never saw"):
        SweepConfig.from_dict({**data, "sweep": {**data["sweep"], "test_identities": "0:4"}})
    with pytest.raises(FileNotFoundError, match="nowhere"):
        SweepConfig.from_dict({**data, "models": {"x": str(tmp_path / "nowhere")}})


def test_a_recipe_spelled_another_way_is_the_same_sweep(tmp_path):
    from stereohead.eval.sweep import _check_out

    spelled = _config()
    named = SweepConfig.from_dict({**TINY, "train": {"recipe": "paper", "epochs": 2, "hidden": 8,
                                                      "val-identities": 0}}, name="tiny")
    doc = {"sweep": {k: v for k, v in spelled.to_dict().items() if k != "models"}}  # written before [models]
    (tmp_path / "results.json").write_text(json.dumps(doc))
    _check_out(tmp_path, named)  # the same TrainConfig: the same sweep
    other = SweepConfig.from_dict({**TINY, "train": {"epochs": 3, "hidden": 8, "val-identities": 0}}, name="tiny")
    with pytest.raises(ValueError, match="another sweep"):
        _check_out(tmp_path, other)
