"""Training the head net: it learns a head from the inputs, its examples come from renders, the command's refusals."""

import numpy as np
import pytest

from stereohead.cli import main
from stereohead.frontend.detect.net import GRID_HEIGHT, INPUT_CHANNELS, load_head_net, net_grid
from stereohead.train.headnet import HeadNetConfig, head_examples, head_map_scores, train_head_net


def _synthetic(n: int, seed: int):
    """Frames of the net's inputs: a near head-sized ellipse on a far wall, and a near board beside it (not a head)."""
    rng = np.random.default_rng(seed)
    w, h = 64, 48
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    x = np.zeros((n, len(INPUT_CHANNELS), h, w), np.float32)
    y = np.zeros((n, h, w), np.float32)
    for k in range(n):
        cx, cy = rng.uniform(12, 52), rng.uniform(10, 38)
        head = ((u - cx) / 5.0) ** 2 + ((v - cy) / 6.5) ** 2 <= 1.0
        bx = (cx + 20) % 64
        board = (np.abs(u - bx) <= 6) & (np.abs(v - cy) <= 6) & ~head
        x[k, 0] = rng.normal(0, 1, (h, w))
        x[k, 1] = 0.15
        x[k, 1][head] = 0.6 + 0.15 * (1 - ((u - cx) / 5.0) ** 2 - ((v - cy) / 6.5) ** 2)[head]  # round
        x[k, 1][board] = 0.6  # as near, but flat
        x[k, 2] = 1.0
        y[k] = head
    return x, y, np.arange(n) % 10


def test_the_head_net_learns_to_tell_a_round_head_from_a_flat_board():
    pytest.importorskip("torch")
    x, y, ids = _synthetic(160, seed=0)
    config = HeadNetConfig(epochs=12, batch_size=16, lr=5e-3, widths=(8, 16), board_share=0.0, hole_share=0.0,
                           margin_share=0.0, speckle_share=0.0, threads=1)
    net, curve = train_head_net(x, y, ids, val_identities=(8, 9), config=config, report=lambda line: None)
    assert len(curve) == 12 and curve[-1]["loss"] < curve[0]["loss"]
    assert curve[-1]["val_iou"] > 0.5 and curve[-1]["val_precision"] > 0.6
    assert net.info["training"]["val_frames"] == 32 and net.info["training"]["val_identities"] == [8, 9]
    with pytest.raises(ValueError, match="every identity is held out"):
        train_head_net(x, y, ids, val_identities=range(10), config=config, report=lambda line: None)


def test_head_map_scores_count_the_head_cells():
    target = np.zeros((1, 4, 4))
    target[0, :2, :2] = 1
    prob = np.zeros((1, 4, 4))
    prob[0, :2, :] = 0.9
    assert head_map_scores(prob, target) == {"iou": 0.5, "recall": 1.0, "precision": 0.5}


def test_examples_of_rendered_frames_hold_the_head_mask_on_the_nets_grid(render_small, tmp_path):
    ds = render_small(tmp_path / "frames", n=2, shard_size=2)
    x, y, ids = head_examples([str(ds)], report=lambda line: None)
    grid_w, grid_h = net_grid(160, 120)
    assert x.shape == (2, len(INPUT_CHANNELS), GRID_HEIGHT, grid_w) and y.shape == (2, grid_h, grid_w)
    assert ((y >= 0) & (y <= 1)).all() and (y > 0.5).any(axis=(1, 2)).all()  # the head is in every frame
    # the head lies where the inverse depth is larger than the room's
    head, room = x[:, 1][y > 0.5], x[:, 1][(y == 0) & (x[:, 2] > 0.5)]
    assert np.median(head) > np.median(room)
    assert ids.dtype == np.int64 and ((0 <= ids) & (ids < 80)).all()


def test_train_detector_writes_a_net_the_detector_loads_and_refuses_bad_input(render_small, tmp_path, capsys):
    ds = render_small(tmp_path / "frames", n=2, shard_size=2)
    out = tmp_path / "net"
    assert main(["train-detector", str(ds), "--out", str(out), "--epochs", "1", "--threads", "1"]) == 0
    assert (out / "curve.png").stat().st_size > 0 and load_head_net(out).info["training"]["frames"] == 2
    assert main(["train-detector", str(tmp_path / "none"), "--out", str(out)]) == 2
    assert "not a rendered dataset" in capsys.readouterr().err
    assert main(["train-detector", str(ds), "--out", str(out), "--epochs", "0"]) == 2
    windows = render_small(tmp_path / "windows", n=1, shard_size=1, window="head")
    assert main(["train-detector", str(windows), "--out", str(out)]) == 2
    assert "head windows" in capsys.readouterr().err
