"""A stopped training goes on from its checkpoint and ends with the weights of an uninterrupted run."""

import pytest
import torch

import stereohead.train.core as core
from stereohead.cli import main
from stereohead.errors import UserError
from stereohead.train.checkpoint import CHECKPOINT_NAME
from stereohead.train.config import TrainConfig
from stereohead.train.core import train_pose_model
from stereohead.train.synthetic import synthetic_patterns


def _data():
    return synthetic_patterns(300, n_identities=6, seed=2)


def _stop_after(monkeypatch, epochs: int) -> None:
    """Make the training loop fail (as a closed session stops it) in epoch ``epochs + 1``."""
    real, calls = core._run_epoch, {"n": 0}

    def run_epoch(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] > epochs:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(core, "_run_epoch", run_epoch)


@pytest.mark.parametrize("config", [
    TrainConfig(hidden=16, epochs=5, batch_size=32, lr=0.1, shift=1, mirror=True),
    TrainConfig(network="cnn", hidden=16, conv_widths=(4, 8, 8), epochs=4, batch_size=64, optimizer="adam",
                lr=0.002, schedule="cosine", loss="l1", loss_units="degrees", early_stopping=3),
], ids=["paper-mlp", "cnn-recipe"])
def test_a_stopped_training_resumes_to_the_uninterrupted_weights(config, tmp_path, monkeypatch):
    d = _data()
    whole = train_pose_model(d["patterns"], d["pose"], d["identity"], config)
    checkpoint = tmp_path / CHECKPOINT_NAME
    with monkeypatch.context() as m:
        _stop_after(m, 2)
        with pytest.raises(KeyboardInterrupt):
            train_pose_model(d["patterns"], d["pose"], d["identity"], config, checkpoint=checkpoint)
    assert checkpoint.is_file()
    resumed = train_pose_model(d["patterns"], d["pose"], d["identity"], config, checkpoint=checkpoint)
    a, b = whole.net.state_dict(), resumed.net.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    h1, h2 = whole.metadata["training"]["history"], resumed.metadata["training"]["history"]
    assert [r["train_loss"] for r in h1] == [r["train_loss"] for r in h2] and len(h2) == config.epochs
    assert resumed.metadata["training"]["validation"] == whole.metadata["training"]["validation"]


def test_a_checkpoint_of_other_settings_or_data_is_refused(tmp_path, monkeypatch):
    d = _data()
    config = TrainConfig(hidden=8, epochs=3, batch_size=32, lr=0.1)
    checkpoint = tmp_path / CHECKPOINT_NAME
    with monkeypatch.context() as m:
        _stop_after(m, 1)
        with pytest.raises(KeyboardInterrupt):
            train_pose_model(d["patterns"], d["pose"], d["identity"], config, checkpoint=checkpoint)
    with pytest.raises(UserError, match="another training"):
        train_pose_model(d["patterns"], d["pose"], d["identity"], TrainConfig(hidden=8, epochs=3, lr=0.2),
                         checkpoint=checkpoint)
    other = d["pose"].copy()
    other[0, 0] += 1.0
    with pytest.raises(UserError, match="another training"):
        train_pose_model(d["patterns"], other, d["identity"], config, checkpoint=checkpoint)
    checkpoint.write_bytes(b"not a checkpoint")
    with pytest.raises(UserError, match="not a readable training checkpoint"):
        train_pose_model(d["patterns"], d["pose"], d["identity"], config, checkpoint=checkpoint)


def test_cli_train_goes_on_with_the_same_command(tmp_path, monkeypatch, capsys, write_pattern_dataset):
    write_pattern_dataset(tmp_path / "p")
    out = tmp_path / "model"
    argv = ["train", "--data", str(tmp_path / "p"), "--out", str(out), "--inputs", "depth+gray", "--epochs", "4",
            "--hidden", "8", "--quiet"]
    with monkeypatch.context() as m:
        _stop_after(m, 2)
        assert main(argv) == 130  # as Ctrl-C stops it
    assert sorted(f.name for f in out.iterdir()) == [CHECKPOINT_NAME]
    assert main(argv) == 0
    assert "going on with the training stopped in it" in capsys.readouterr().out
    assert (out / "model.json").is_file() and not (out / CHECKPOINT_NAME).exists()
    assert main(["train", "--data", str(tmp_path / "p"), "--out", str(tmp_path / "ref"), "--inputs", "depth+gray",
                 "--epochs", "4", "--hidden", "8", "--quiet"]) == 0
    assert (out / "model.safetensors").read_bytes() == (tmp_path / "ref" / "model.safetensors").read_bytes()
    # --overwrite starts a stopped training again instead of going on with it
    other = tmp_path / "other"
    with monkeypatch.context() as m:
        _stop_after(m, 1)
        assert main(argv[:4] + [str(other)] + argv[5:]) == 130
    capsys.readouterr()
    assert main(argv[:4] + [str(other)] + argv[5:] + ["--overwrite"]) == 0
    assert "going on" not in capsys.readouterr().out
    assert (other / "model.safetensors").read_bytes() == (tmp_path / "ref" / "model.safetensors").read_bytes()
