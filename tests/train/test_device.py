"""`--device` of training: cpu is the former CPU training bit for bit; cuda is refused where there is no GPU."""

import pytest
import torch

from stereohead.cli import main
from stereohead.train.config import TrainConfig
from stereohead.train.core import resolve_device, train_pose_model
from stereohead.train.synthetic import synthetic_patterns


def _train(**kw):
    d = synthetic_patterns(300, n_identities=6, seed=2)
    config = TrainConfig(hidden=24, epochs=3, batch_size=32, lr=0.1, seed=1, **kw)
    return train_pose_model(d["patterns"], d["pose"], d["identity"], config)


@pytest.mark.parametrize("network", ["mlp", "cnn"])
def test_cpu_device_gives_the_same_weights_as_the_default(network):
    base = _train(network=network)  # no device named: auto, the CPU on a machine without a GPU
    cpu = _train(network=network, device="cpu")
    a, b = base.net.state_dict(), cpu.net.state_dict()
    assert list(a) == list(b) and all(torch.equal(a[k], b[k]) for k in a)
    assert cpu.metadata["training"]["device"] == "cpu"
    assert cpu.metadata["training"]["config"]["device"] == "cpu"
    assert all(v.device.type == "cpu" for v in cpu.net.state_dict().values()), "the model comes back on the CPU"


def test_auto_picks_what_torch_sees_and_unknown_devices_are_refused():
    assert resolve_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ValueError, match="tpu"):
        TrainConfig(device="tpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="a GPU is there: cuda is allowed")
def test_cuda_without_a_gpu_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(ValueError, match="device cuda"):
        _train(device="cuda")
    code = main(["train", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "m"), "--device", "cuda",
                 "--quiet"])
    assert code == 2
    err = capsys.readouterr().err
    assert "stereohead train: error: device cuda" in err and not (tmp_path / "m").exists()
