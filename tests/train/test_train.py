"""Pose networks: learning, identity-wise split, determinism, storage, refusals, ONNX, CLI."""

import importlib.util
import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from stereohead.cli import main
from stereohead.data.patterns import open_patterns
from stereohead.model.folder import ModelFormatError
from stereohead.model.loading import load_model
from stereohead.pose import ANGLES
from stereohead.train.config import TrainConfig
from stereohead.train.core import evaluate, split_identities, train_pose_model
from stereohead.train.export import export_onnx
from stereohead.train.io import save_model
from stereohead.train.synthetic import synthetic_patterns


def fast(**overrides) -> TrainConfig:
    """Small and quick, but the paper's design: per-angle tanh/sigmoid nets, SGD with momentum."""
    return TrainConfig(**{"hidden": 24, "epochs": 4, "batch_size": 32, "lr": 0.1, **overrides})


@pytest.fixture(scope="module")
def data():
    return synthetic_patterns(3000, n_identities=60, seed=0)


@pytest.fixture(scope="module")
def model(data):
    config = TrainConfig(hidden=32, epochs=12, batch_size=32, lr=0.05, val_identities=0.25)
    return train_pose_model(data["patterns"], data["pose"], data["identity"], config)


def tiny(n=300, **kw):
    return synthetic_patterns(n, n_identities=6, seed=2, **kw)


def weights(m):
    return {k: v.detach().clone() for k, v in m.net.named_parameters()}


def test_learns_pose_of_unseen_identities(model):
    # New people: another seed draws other head proportions, features, skin and hair.
    unseen = synthetic_patterns(600, n_identities=10, seed=7)
    result = evaluate(model, unseen["patterns"], unseen["pose"])
    # Guessing the range centre gives a mean error of a quarter of each range: 45, 20, 10 deg.
    assert result["n"] == 600
    assert result["mae"]["pan"] < 18 and result["mae"]["tilt"] < 8 and result["mae"]["roll"] < 8, result
    assert all(result["rmse"][a] >= result["mae"][a] for a in ANGLES)
    history = model.metadata["training"]["history"]
    assert history[-1]["train_loss"] < 0.5 * history[0]["train_loss"]
    validation = model.metadata["training"]["validation"]
    assert validation["mae"]["pan"] < 18 and len(validation["identities"]) == 15


def test_identity_split_holds_out_whole_identities(data):
    ids = data["identity"]
    train_ids, val_ids = split_identities(ids, 0.25, seed=3)
    assert len(val_ids) == 15 and np.intersect1d(train_ids, val_ids).size == 0
    assert sorted(np.concatenate([train_ids, val_ids]).tolist()) == list(range(60))
    assert not np.array_equal(val_ids, split_identities(ids, 0.25, seed=4)[1])  # the seed draws them
    np.testing.assert_array_equal(split_identities(ids, [5, 1], seed=3)[1], [1, 5])
    with pytest.raises(ValueError, match=r"validation identities \[99\]"):
        split_identities(ids, [1, 99])
    with pytest.raises(ValueError, match="no training identity"):
        split_identities(np.array([3, 3, 3]), 0.5)
    # Training uses exactly the patterns of the training identities.
    d = tiny()
    m = train_pose_model(d["patterns"], d["pose"], d["identity"], fast(epochs=1, val_identities=(0, 4)))
    info = m.metadata["training"]
    assert info["train_identities"] == [1, 2, 3, 5] and info["validation"]["identities"] == [0, 4]
    assert info["n_val"] == int(np.isin(d["identity"], [0, 4]).sum()) and info["n_train"] + info["n_val"] == 300


def test_same_seed_same_weights_other_seed_other_weights():
    d = tiny()
    run = lambda seed: weights(train_pose_model(d["patterns"], d["pose"], d["identity"],  # noqa: E731
                                                fast(seed=seed)))
    a, b, c = run(1), run(1), run(2)
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["w1"], c["w1"])


def test_angle_nets_are_independent():
    # Other tilt and roll labels must leave the pan net's weights as they were: separate nets, separate losses.
    d = tiny()
    other = d["pose"].copy()
    other[:, 1:] = np.random.default_rng(0).uniform(-20, 20, (len(other), 2))
    config = fast()
    a = train_pose_model(d["patterns"], d["pose"], d["identity"], config)
    b = train_pose_model(d["patterns"], other, d["identity"], config)
    wa, wb = weights(a), weights(b)
    for name, index in a.net.group_slices(0).items():
        np.testing.assert_allclose(wa[name][index].numpy(), wb[name][index].numpy(), rtol=0, atol=1e-6)
    assert not torch.allclose(wa["w2"][1], wb["w2"][1])


def test_options_joint_adam_schedules_and_early_stopping():
    d = tiny()
    joint = train_pose_model(d["patterns"], d["pose"], d["identity"],
                             fast(joint=True, optimizer="adam", lr=1e-3))
    assert joint.metadata["network"]["layout"] == "joint" and joint.net.w2.shape == (1, 24, 3)
    assert joint.predict(d["patterns"][:5]).shape == (5, 3)
    cosine = train_pose_model(d["patterns"], d["pose"], d["identity"], fast(epochs=6, schedule="cosine"))
    lrs = [row["lr"] for row in cosine.metadata["training"]["history"]]
    assert lrs[0] == pytest.approx(0.1) and all(np.diff(lrs) < 0) and lrs[-1] < 0.01
    step = train_pose_model(d["patterns"], d["pose"], d["identity"], fast(epochs=6, schedule="step", step_size=2))
    assert [row["lr"] for row in step.metadata["training"]["history"]] == pytest.approx([0.1, 0.1, 0.01, 0.01,
                                                                                        0.001, 0.001])
    # Each net keeps the weights of its best validation epoch.
    early = train_pose_model(d["patterns"], d["pose"], d["identity"],
                             fast(epochs=60, lr=2.0, early_stopping=2))
    info = early.metadata["training"]
    assert info["epochs_run"] < 60
    for angle in ANGLES:
        best = min(row["val_mae"][angle] for row in info["history"])
        assert info["validation"]["mae"][angle] == pytest.approx(best, abs=1e-4)
        assert info["history"][info["best_epoch"][angle] - 1]["val_mae"][angle] == pytest.approx(best)
    with pytest.raises(ValueError, match="early stopping needs a validation split"):
        TrainConfig(early_stopping=3, val_identities=0)
    with pytest.raises(ValueError, match="unknown optimizer 'rmsprop'"):
        TrainConfig(optimizer="rmsprop")


def test_save_load_roundtrip_and_folder_safety(model, data, tmp_path):
    out = save_model(model, tmp_path / "m")
    assert sorted(p.name for p in out.iterdir()) == ["learning_curve.png", "model.json", "model.safetensors"]
    loaded = load_model(out)
    np.testing.assert_array_equal(loaded.predict(data["patterns"]), model.predict(data["patterns"]))
    meta = json.loads((out / "model.json").read_text())
    assert meta["format"] == "stereohead-pose-model" and meta["inputs"]["kind"] == "depth+gray"
    assert (meta["inputs"]["channels"] == ["depth", "gray"]
            and (meta["inputs"]["height"], meta["inputs"]["width"]) == (32, 24))
    assert meta["outputs"]["ranges"] == {"pan": [-90.0, 90.0], "tilt": [-40.0, 40.0], "roll": [-20.0, 20.0]}
    assert meta["training"]["config"]["hidden"] == 32 and meta["training"]["seed"] == 0
    assert meta["training"]["epochs_run"] == 12 and len(meta["weights"]["sha256"]) == 64
    assert {"torch", "numpy", "stereohead"} <= set(meta["versions"])
    # Never silently replace: a model needs overwrite, and a non-model folder is never replaced.
    with pytest.raises(ValueError, match="not empty.*--overwrite"):
        save_model(model, out)
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "thesis.txt").write_text("precious")
    with pytest.raises(ValueError, match="not a model folder"):
        save_model(model, tmp_path / "notes", overwrite=True)
    assert (tmp_path / "notes" / "thesis.txt").read_text() == "precious"
    save_model(model, out, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m", "notes"]  # no temporary leftovers


def test_corrupt_or_missing_model_files_are_clear_errors(model, tmp_path):
    out = save_model(model, tmp_path / "m")
    meta = json.loads((out / "model.json").read_text())
    (out / "model.json").write_text(json.dumps({**meta, "inputs": {**meta["inputs"], "height": 30}}))
    with pytest.raises(ModelFormatError, match="patterns of 30x24; this package makes"):
        load_model(out)
    (out / "model.json").write_text(json.dumps({**meta, "version": 99}))
    with pytest.raises(ModelFormatError, match="version 99"):
        load_model(out)
    (out / "model.json").write_text(json.dumps(meta))
    weights_file = out / "model.safetensors"
    raw = bytearray(weights_file.read_bytes())
    raw[-1] ^= 0xFF
    weights_file.write_bytes(bytes(raw))
    with pytest.raises(ModelFormatError, match="SHA-256"):
        load_model(out)
    weights_file.unlink()
    with pytest.raises(FileNotFoundError, match="model.safetensors is missing"):
        load_model(out)
    (out / "model.json").write_text("{not json")
    with pytest.raises(ModelFormatError, match="not valid JSON"):
        load_model(out)
    (out / "model.json").unlink()
    with pytest.raises(FileNotFoundError, match="no model.json"):
        load_model(out)
    with pytest.raises(FileNotFoundError, match="no model folder"):
        load_model(tmp_path / "nothing")


def test_wrong_kind_and_size_are_refused(tmp_path):
    d = tiny(kind="gray")
    gray = train_pose_model(d["patterns"], d["pose"], d["identity"], fast(inputs="gray", epochs=1))
    gray = load_model(save_model(gray, tmp_path / "gray"))
    assert gray.inputs == "gray"
    assert gray.predict(d["patterns"][0]).shape == (1, 3)          # one (C, 32, 24) pattern
    assert gray.predict(d["patterns"][:7]).dtype == np.float64
    both = tiny(kind="depth+gray")["patterns"]
    with pytest.raises(ValueError, match=r"'gray' patterns with 1 channel.*got 2 channel"):
        gray.predict(both)
    with pytest.raises(ValueError, match=r"32x24 patterns.*got 30x24"):
        gray.predict(np.zeros((2, 1, 30, 24), np.float32))
    with pytest.raises(ValueError, match="NaN"):
        gray.predict(np.full((1, 1, 32, 24), np.nan, np.float32))
    with pytest.raises(ValueError, match="2 channel"):
        train_pose_model(both, d["pose"], d["identity"], TrainConfig(inputs="gray"))


def test_onnx_export_matches_pytorch(model, data, tmp_path):
    ort = pytest.importorskip("onnxruntime", reason="onnxruntime is not installed: pip install onnxruntime")
    result = export_onnx(model, tmp_path / "m.onnx")
    assert result["max_abs_diff_deg"] <= 1e-4
    session = ort.InferenceSession(str(tmp_path / "m.onnx"), providers=["CPUExecutionProvider"])
    for n in (1, 37):  # dynamic batch axis
        got = session.run(None, {"patterns": data["patterns"][:n]})[0]
        assert got.shape == (n, 3)
        np.testing.assert_allclose(got, model.predict(data["patterns"][:n]), rtol=0, atol=1e-4)
    meta = session.get_modelmeta().custom_metadata_map
    assert meta["stereohead_inputs"] == "depth+gray" and meta["stereohead_outputs"] == "pan_deg,tilt_deg,roll_deg"


def test_cli_train_and_export(tmp_path, capsys, write_pattern_dataset):
    detected_b = write_pattern_dataset(tmp_path / "b", seed=6)
    detected = write_pattern_dataset(tmp_path / "a") + detected_b
    out = tmp_path / "model"
    argv = ["train", "--data", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(out), "--inputs", "depth+gray",
            "--epochs", "2", "--hidden", "8", "--seed", "3", "--val-identities", "2,5", "--quiet"]
    assert main(argv) == 0
    meta = json.loads((out / "model.json").read_text())
    sources = meta["training"]["data"]
    assert [s["path"] for s in sources] == ["a", "b"]  # names below the folder they share, no machine path
    assert sum(s["n_used"] for s in sources) == detected == meta["training"]["n_train"] + meta["training"]["n_val"]
    assert all(len(s["manifest_sha256"]) == 64 for s in sources)
    assert meta["training"]["validation"]["identities"] == [2, 5] and meta["training"]["config"]["seed"] == 3
    assert "validation" in capsys.readouterr().out
    assert main(argv) == 2 and "--overwrite" in capsys.readouterr().err          # no silent replacement
    assert main(argv + ["--overwrite"]) == 0
    if importlib.util.find_spec("onnxruntime") is None:  # the check cannot run: a clear error, no file
        assert main(["export", str(out)]) == 2 and "onnxruntime" in capsys.readouterr().err
    else:
        assert main(["export", str(out)]) == 0
        assert (out / "model.onnx").is_file() and "max difference" in capsys.readouterr().out
    # Evaluation, with the model's test-time averaging or another.
    assert main(["evaluate", str(out), "--data", str(tmp_path / "b"), "--out", str(tmp_path / "ev")]) == 0
    plain = json.loads((tmp_path / "ev" / "report.json").read_text())
    assert plain["inference"] == {"mirror_average": False, "shift_average": 0}
    assert plain["rows"][0]["n"] == detected_b
    assert main(["evaluate", str(out), "--data", str(tmp_path / "b"), "--out", str(tmp_path / "ev2"),
                 "--mirror-average", "on", "--shift-average", "1"]) == 0
    averaged = json.loads((tmp_path / "ev2" / "report.json").read_text())
    assert averaged["inference"] == {"mirror_average": True, "shift_average": 1}
    assert averaged["rows"][0]["pan_mae"] != plain["rows"][0]["pan_mae"]
    assert (tmp_path / "ev2" / "errors.png").is_file()
    capsys.readouterr()
    assert main(["evaluate", str(out), "--data", str(tmp_path / "b"), "--shift-average", "9"]) == 2
    assert "shift_average must be" in capsys.readouterr().err
    # A model trained for gray refuses depth+gray patterns of the same dataset.
    assert main(["train", "--data", str(tmp_path / "a"), "--out", str(tmp_path / "g"), "--inputs", "gray",
                 "--epochs", "1", "--hidden", "4", "--quiet"]) == 0
    with pytest.raises(ValueError, match="1 channel"):
        load_model(tmp_path / "g").predict(open_patterns(tmp_path / "a").arrays()["patterns"])
    assert main(["export", str(tmp_path / "missing")]) == 2
    assert main(["train", "--data", str(tmp_path / "a"), "--out", str(tmp_path / "x"), "--early-stopping", "2",
                 "--val-identities", "0", "--quiet"]) == 2


def test_mirror_augmentation_flips_columns_and_negates_pan_and_roll():
    from stereohead.train.core import mirrored

    ranges = np.array([[-90.0, 90.0], [-40.0, 40.0], [-30.0, 10.0]])  # an asymmetric roll range too
    poses = np.array([[30.0, 10.0, 5.0], [-80.0, -35.0, -20.0]])
    targets = (poses - ranges[:, 0]) / (ranges[:, 1] - ranges[:, 0])
    patterns = np.arange(2 * 2 * 32 * 24, dtype=np.float32).reshape(2, 2, 32, 24)
    x, t = mirrored(patterns, targets, ranges)
    assert x.shape == (4, 2, 32, 24)
    np.testing.assert_array_equal(x[:2], patterns)
    np.testing.assert_array_equal(x[2:, :, :, 0], patterns[:, :, :, -1])
    back = ranges[:, 0] + t[2:] * (ranges[:, 1] - ranges[:, 0])
    np.testing.assert_allclose(back, poses * [-1, 1, -1])


def test_l1_loss_resists_patterns_whose_label_is_wrong(data):
    # A fifth of the training labels replaced by random poses: the absolute error's pull
    # does not grow with the size of the error, so the nets stay nearer the true poses.
    rng = np.random.default_rng(0)
    poses = data["pose"].copy()
    wrong = rng.random(len(poses)) < 0.2
    poses[wrong] = rng.uniform([-90, -40, -20], [90, 40, 20], (int(wrong.sum()), 3))
    unseen = synthetic_patterns(600, n_identities=10, seed=7)
    mae = {}
    for loss in ("mse", "l1"):
        config = TrainConfig(hidden=32, epochs=12, batch_size=32, lr=0.05, val_identities=0, loss=loss)
        m = train_pose_model(data["patterns"], poses, data["identity"], config)
        assert m.metadata["training"]["config"]["loss"] == loss
        mae[loss] = evaluate(m, unseen["patterns"], unseen["pose"])["mae"]
    assert mae["l1"]["pan"] < 0.9 * mae["mse"]["pan"] and mae["l1"]["tilt"] < mae["mse"]["tilt"], mae
    with pytest.raises(ValueError, match="unknown loss 'huber'"):
        TrainConfig(loss="huber")


@pytest.mark.parametrize("loss", ["mse", "l1"])
def test_loss_units_degrees_count_every_degree_alike(loss):
    # With a learning rate of ~0 the first epoch's loss is that of the initial weights.
    d = tiny()
    config = fast(joint=True, epochs=1, lr=1e-12, val_identities=0, loss=loss)
    losses = {}
    for units in ("normalised", "degrees"):
        m = train_pose_model(d["patterns"], d["pose"], d["identity"], replace(config, loss_units=units))
        losses[units] = m.metadata["training"]["history"][0]["train_loss"]
    ranges = config.ranges.as_array()
    span = ranges[:, 1] - ranges[:, 0]
    with torch.no_grad():
        predicted = m.net.normalized(torch.from_numpy(d["patterns"].reshape(len(d["patterns"]), -1))).double().numpy()
    error = predicted - (d["pose"] - ranges[:, 0]) / span
    power = 2 if loss == "mse" else 1
    expected_degrees = (np.abs(error * span / span.mean()) ** power).sum(axis=1).mean()
    assert losses["degrees"] == pytest.approx(expected_degrees, rel=1e-5)
    assert losses["normalised"] == pytest.approx((np.abs(error) ** power).sum(axis=1).mean(), rel=1e-5)
    with pytest.raises(ValueError, match="unknown loss units 'radians'"):
        TrainConfig(loss_units="radians")


def moved(patterns, dy, dx):
    """Patterns moved down by dy and right by dx pattern pixels, background (0) behind."""
    out = np.zeros_like(patterns)
    h, w = patterns.shape[-2:]
    out[..., max(dy, 0):h + min(dy, 0), max(dx, 0):w + min(dx, 0)] = \
        patterns[..., max(-dy, 0):h - max(dy, 0), max(-dx, 0):w - max(dx, 0)]
    return out


def test_mirror_average_gives_symmetric_predictions(tmp_path):
    from stereohead.model.loading import PoseModel
    from stereohead.pose import MIRROR_SIGNS

    d = tiny(kind="depth+gray")
    config = fast(mirror=True, mirror_average=True, val_identities=(0,))
    m = train_pose_model(d["patterns"], d["pose"], d["identity"], config)
    assert m.mirror_average and "averaged over mirror" in repr(m)
    x, mirror_images = d["patterns"][:50], np.ascontiguousarray(d["patterns"][:50, ..., ::-1])
    # Symmetric to rounding: the mirror image's variants reach the mean in another order, and float sums
    # depend on their order in the last bit (seen on an AVX-512 machine).
    np.testing.assert_allclose(m.predict(mirror_images), m.predict(x) * MIRROR_SIGNS, rtol=0, atol=1e-9)
    # It is the mean of the plain net's angles for the pattern and for its mirror image.
    plain = PoseModel(m.net, {**m.metadata, "inference": {"mirror_average": False}})
    assert not np.allclose(plain.predict(mirror_images), plain.predict(x) * MIRROR_SIGNS, atol=1e-3)
    np.testing.assert_allclose(m.predict(x), 0.5 * (plain.predict(x) + plain.predict(mirror_images) * MIRROR_SIGNS),
                               rtol=0, atol=1e-9)
    loaded = load_model(save_model(m, tmp_path / "m"))
    assert loaded.mirror_average
    np.testing.assert_array_equal(loaded.predict(x), m.predict(x))
    if importlib.util.find_spec("onnxruntime") is not None:          # the graph averages too
        assert export_onnx(loaded, tmp_path / "m.onnx")["max_abs_diff_deg"] <= 1e-4
    meta_path = tmp_path / "m" / "model.json"
    meta = json.loads(meta_path.read_text())
    for bad in ({"mirror_average": "yes"}, {"shift_average": 9}, []):
        meta["inference"] = bad
        meta_path.write_text(json.dumps(meta))
        with pytest.raises(ModelFormatError, match="inference section"):
            load_model(tmp_path / "m")


def test_shift_average_is_the_mean_over_moved_patterns(tmp_path):
    from stereohead.model.loading import PoseModel
    from stereohead.pose import MIRROR_SIGNS

    d = tiny(kind="gray")
    config = fast(inputs="gray", network="cnn", hidden=8, conv_widths=(4, 4, 8), epochs=1, optimizer="adam",
                  lr=1e-3, mirror=True, shift=1, mirror_average=True, shift_average=1, val_identities=(0,))
    m = train_pose_model(d["patterns"], d["pose"], d["identity"], config)
    assert m.shift_average == 1 and "shifts +-1" in repr(m)
    x = d["patterns"][:40]
    plain = PoseModel(m.net, {**m.metadata, "inference": {}})
    expected = np.mean([plain.predict(moved(x, dy, dx)) for dy in (-1, 0, 1) for dx in (-1, 0, 1)]
                       + [plain.predict(np.ascontiguousarray(moved(x, dy, dx)[..., ::-1])) * MIRROR_SIGNS
                          for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)
    np.testing.assert_allclose(m.predict(x), expected, rtol=0, atol=1e-4)
    np.testing.assert_allclose(m.predict(np.ascontiguousarray(x[..., ::-1])), m.predict(x) * MIRROR_SIGNS,
                               rtol=0, atol=1e-4)
    np.testing.assert_allclose(m.predict(x, batch_size=7), m.predict(x), rtol=0, atol=1e-5)  # nor the chunks
    loaded = load_model(save_model(m, tmp_path / "m"))
    np.testing.assert_array_equal(loaded.predict(x), m.predict(x))
    if importlib.util.find_spec("onnxruntime") is not None:
        assert export_onnx(loaded, tmp_path / "m.onnx")["max_abs_diff_deg"] <= 1e-3
    with pytest.raises(ValueError, match="shift_average must be"):
        TrainConfig(shift_average=9)


def test_ensemble_predicts_the_mean_of_its_members(tmp_path, capsys):
    from stereohead.scenes.poses import PoseRanges
    from stereohead.train.ensemble import ensemble_models

    d = tiny(kind="depth+gray")
    a = train_pose_model(d["patterns"], d["pose"], d["identity"], fast(seed=1))
    b = train_pose_model(d["patterns"], d["pose"], d["identity"], fast(seed=2, joint=True, hidden=16))
    both = ensemble_models([a, b], sources=["a", "b"])
    assert "ensemble of 2" in repr(both) and both.dtype == torch.float64
    x = d["patterns"][:30]
    np.testing.assert_allclose(both.predict(x), 0.5 * (a.predict(x) + b.predict(x)), rtol=0, atol=1e-9)
    members = both.metadata["training"]["members"]
    assert [m["source"] for m in members] == ["a", "b"] and members[1]["config"]["joint"]
    loaded = load_model(save_model(both, tmp_path / "e"))
    np.testing.assert_array_equal(loaded.predict(x), both.predict(x))
    if importlib.util.find_spec("onnxruntime") is not None:
        assert export_onnx(loaded, tmp_path / "e.onnx")["max_abs_diff_deg"] <= 1e-4
    # Test-time averaging applies to the mean.
    symmetric = ensemble_models([a, b], mirror_average=True)
    mirror_images = np.ascontiguousarray(x[..., ::-1])
    np.testing.assert_allclose(symmetric.predict(x), 0.5 * (both.predict(x) + both.predict(mirror_images)
                                                            * [-1, 1, -1]), rtol=0, atol=1e-9)
    with pytest.raises(ValueError, match="at least two"):
        ensemble_models([a])
    gray = train_pose_model(tiny(kind="gray")["patterns"], d["pose"], d["identity"], fast(inputs="gray"))
    with pytest.raises(ValueError, match="different inputs"):
        ensemble_models([a, gray])
    narrow = train_pose_model(d["patterns"], d["pose"], d["identity"],
                              fast(ranges=PoseRanges(pan=(-60.0, 60.0))))
    with pytest.raises(ValueError, match="different angle ranges"):
        ensemble_models([a, narrow])
    with pytest.raises(ValueError, match="differ in mirror_average"):
        ensemble_models([a, symmetric])
    # The command line: folders in, one folder out; a folder twice is refused.
    save_model(a, tmp_path / "a")
    save_model(b, tmp_path / "b")
    assert main(["ensemble", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "ab")]) == 0
    np.testing.assert_array_equal(load_model(tmp_path / "ab").predict(x), both.predict(x))
    assert main(["ensemble", str(tmp_path / "a"), str(tmp_path / "a"), "--out", str(tmp_path / "aa")]) == 2
    assert "twice" in capsys.readouterr().err and not (tmp_path / "aa").exists()


def test_shift_moves_each_pattern_by_whole_pixels_with_a_background_border():
    from stereohead.train.core import shifted

    patterns = torch.rand(64, 2, 32, 24) + 0.5                    # no zero inside
    out = shifted(patterns.flatten(1), 2, torch.Generator().manual_seed(0)).reshape(64, 2, 32, 24)
    moves = set()
    for before, after in zip(patterns, out):
        found = [(dy, dx) for dy in range(-2, 3) for dx in range(-2, 3)
                 if torch.equal(after[:, max(dy, 0):32 + min(dy, 0), max(dx, 0):24 + min(dx, 0)],
                                before[:, max(-dy, 0):32 - max(dy, 0), max(-dx, 0):24 - max(dx, 0)])]
        assert len(found) == 1                                       # a pure translation, both channels alike
        dy, dx = found[0]
        assert (after > 0).sum() == 2 * (32 - abs(dy)) * (24 - abs(dx))   # the vacated border is background
        moves.add(found[0])
    assert len(moves) > 10                                           # drawn per pattern
    with pytest.raises(ValueError, match="shift"):
        TrainConfig(shift=-1)


def test_cnn_option_learns_saves_and_exports(data, tmp_path):
    config = TrainConfig(network="cnn", hidden=32, epochs=3, batch_size=64, optimizer="adam", lr=2e-3,
                         shift=1, val_identities=0.25)
    assert config.joint                                              # a CNN is one joint net
    cnn = train_pose_model(data["patterns"], data["pose"], data["identity"], config)
    again = train_pose_model(data["patterns"], data["pose"], data["identity"], config)
    np.testing.assert_array_equal(cnn.predict(data["patterns"][:20]), again.predict(data["patterns"][:20]))
    unseen = synthetic_patterns(400, n_identities=8, seed=7)
    result = evaluate(cnn, unseen["patterns"], unseen["pose"])
    assert result["mae"]["pan"] < 20 and result["mae"]["tilt"] < 9, result   # guessing: 45 and 20 deg
    assert cnn.metadata["network"]["type"] == "cnn" and "cnn" in repr(cnn)
    assert all(t.is_contiguous() for t in cnn.net.state_dict().values())  # trained channels-last, kept plain
    save_model(cnn, tmp_path / "cnn")
    loaded = load_model(tmp_path / "cnn")
    np.testing.assert_array_equal(loaded.predict(unseen["patterns"][:50]), cnn.predict(unseen["patterns"][:50]))
    with pytest.raises(ValueError, match="1 channel"):
        loaded.predict(unseen["patterns"][:5, :1])
    if importlib.util.find_spec("onnxruntime") is not None:
        assert export_onnx(loaded, tmp_path / "cnn.onnx")["max_abs_diff_deg"] <= 1e-3
    with pytest.raises(ValueError, match="unknown network 'rnn'"):
        TrainConfig(network="rnn")
    # Other convolution widths are built, recorded and read back.
    d = tiny(kind="depth+gray")
    narrow = train_pose_model(d["patterns"], d["pose"], d["identity"],
                              replace(config, conv_widths=(4, 8, 12), epochs=1))
    assert narrow.metadata["network"]["conv_widths"] == [4, 8, 12] and "4-8-12" in repr(narrow)
    reloaded = load_model(save_model(narrow, tmp_path / "narrow"))
    np.testing.assert_array_equal(reloaded.predict(d["patterns"][:9]), narrow.predict(d["patterns"][:9]))
    with pytest.raises(ValueError, match="conv_widths must be three positive"):
        TrainConfig(network="cnn", conv_widths=(8, 16))


def test_what_is_made_from_the_shipped_model_lands_beside_the_user_not_in_the_package(tmp_path, monkeypatch, capsys,
                                                                                    write_pattern_dataset):
    from stereohead.runtime.estimator import RECOMMENDED_MODEL

    write_pattern_dataset(tmp_path / "b", seed=6)
    monkeypatch.chdir(tmp_path)
    inside = RECOMMENDED_MODEL / "eval"
    existed = inside.exists()
    assert main(["evaluate", str(RECOMMENDED_MODEL), "--data", str(tmp_path / "b")]) == 0
    assert (tmp_path / "recommended-eval" / "report.json").is_file()
    assert inside.exists() == existed  # nothing written into the installed package
    if importlib.util.find_spec("onnxruntime") is not None:
        had_onnx = (RECOMMENDED_MODEL / "model.onnx").exists()
        assert main(["export", str(RECOMMENDED_MODEL)]) == 0
        assert (tmp_path / "recommended.onnx").is_file()
        assert (RECOMMENDED_MODEL / "model.onnx").exists() == had_onnx
    capsys.readouterr()
