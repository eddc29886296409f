"""Training the head net (:mod:`stereohead.frontend.detect.net`) on rendered full frames.

Each frame of a rendered dataset goes through the front end's matcher as the estimator runs it
(:class:`~stereohead.frontend.pipeline.FrontEnd`, with the scenario's camera-to-head band or the
whole working space, drawn per frame), and becomes the net's inputs
(:func:`~stereohead.frontend.detect.net.net_inputs`) with the rendered head mask on the same grid as
its target. Training: Adam on binary cross-entropy plus a soft Dice term (a head covers a small
share of a frame), frames mirrored at random, the gray channel's contrast varied, blobs of the
disparity knocked out (a real matcher leaves holes on smooth skin that renders rarely have) and
wrong matches scattered over it, flat boards pasted over the frame at random depths (the renders
hold no tablet, board or monitor, which real rooms and calibration recordings are full of; a board
hides what is behind it), and the border blacked out as rectification leaves it::

    from stereohead.train.headnet import head_examples, train_head_net
    x, y, ids = head_examples(["data/frames"])
    net, curve = train_head_net(x, y, ids, val_identities=range(56, 64))
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Callable, Sequence

import cv2
import numpy as np

from stereohead.data.renders import open_dataset
from stereohead.errors import UserError
from stereohead.frontend.detect.net import DEFAULT_WIDTHS, head_net, net_grid, net_inputs
from stereohead.frontend.pipeline import FrontEnd
from stereohead.patterns.build import source_distance_band

__all__ = ["HeadNetConfig", "head_examples", "train_head_net", "head_map_scores"]

#: The whole working space, one of the two bands a frame is matched with.
WHOLE_BAND = (0.4, 4.5)


@dataclass(frozen=True)
class HeadNetConfig:
    """The head net's training settings."""

    epochs: int = 30
    batch_size: int = 16
    lr: float = 2e-3
    widths: tuple[int, ...] = DEFAULT_WIDTHS
    dice_weight: float = 1.0
    hole_share: float = 0.5
    board_share: float = 0.5
    margin_share: float = 0.3
    speckle_share: float = 0.5
    seed: int = 0
    threads: int = 2


def head_examples(paths: Sequence[str], seed: int = 0, report: Callable[[str], None] = print
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The net's inputs, target head masks and identities of every full frame of the datasets ``paths``.

    Returns ``(x (N, 3, H, W) float32, y (N, H, W) float32, identity (N,) int64)``; each frame is
    matched with its scenario's band or :data:`WHOLE_BAND`, drawn from ``seed`` and its index.
    """
    rng = np.random.default_rng(seed)
    xs, ys, ids = [], [], []
    for path in paths:
        ds = open_dataset(path)
        if ds.manifest.get("window") is not None:
            raise UserError(f"{path} holds head windows; the head net learns from full frames")
        # only the matcher is used: the detector's face cue (two face detectors) stays unloaded
        fronts = {"whole": FrontEnd(ds.rig, distance=WHOLE_BAND, face_cue=False)}
        band = source_distance_band(ds)
        fronts["scenario"] = (FrontEnd(ds.rig, distance=band, face_cue=False) if band is not None
                              else fronts["whole"])
        grid = net_grid(ds.rig.width, ds.rig.height)
        start = time.perf_counter()
        for i, s in enumerate(ds):
            front = fronts["whole" if rng.random() < 0.5 else "scenario"]
            dmap = front.disparity(s.left, s.right)
            xs.append(net_inputs(s.left, dmap, ds.rig))
            ys.append(cv2.resize(s.mask.astype(np.float32), grid, interpolation=cv2.INTER_AREA))
            ids.append(int(s.identity))
            if (i + 1) % 200 == 0:
                report(f"{path}: {i + 1}/{len(ds)} frames ({(i + 1) / (time.perf_counter() - start):.1f}/s)")
    return np.stack(xs), np.stack(ys), np.asarray(ids, np.int64)


def _holes(x, rng: np.random.Generator, share: float):
    """Knock out blobs of the disparity channels of a share of the frames (in place)."""
    n, _, h, w = x.shape
    for k in np.flatnonzero(rng.random(n) < share):
        hole = np.zeros((h, w), np.uint8)
        for _ in range(int(rng.integers(1, 6))):
            cx, cy = int(rng.integers(0, w)), int(rng.integers(0, h))
            axes = (int(rng.integers(2, max(3, w // 8))), int(rng.integers(2, max(3, h // 8))))
            cv2.ellipse(hole, (cx, cy), axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        keep = 1.0 - hole.astype(np.float32)
        x[k, 1] *= keep
        x[k, 2] *= keep


def _boards(x, y, rng: np.random.Generator, share: float):
    """Paste one or two flat boards (a checkerboard or a plain face, a slight slant) into a share of the frames."""
    n, _, h, w = x.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    for k in np.flatnonzero(rng.random(n) < share):
        for _ in range(int(rng.integers(1, 3))):
            side = rng.uniform(0.15, 0.5) * h
            size = (side * rng.uniform(0.6, 1.7), side)
            centre = (rng.uniform(0, w), rng.uniform(0, h))
            corners = cv2.boxPoints((centre, size, float(rng.uniform(-40, 40)))).astype(np.int32)
            board = np.zeros((h, w), np.uint8)
            cv2.fillConvexPoly(board, corners, 1)
            inside = board.astype(bool)
            if not inside.any():
                continue
            inverse = rng.uniform(0.1, 1.0) * (1.0 + rng.uniform(-0.003, 0.003) * (u - centre[0])
                                               + rng.uniform(-0.003, 0.003) * (v - centre[1]))
            if rng.random() < 0.6:
                cell = rng.uniform(1.5, 5.0)
                pattern = ((np.floor(u / cell) + np.floor(v / cell)) % 2) * 2.0 - 1.0
                gray = pattern * rng.uniform(0.8, 2.0)
            else:
                gray = np.full((h, w), rng.uniform(-2.0, 2.0), np.float32)
            x[k, 0][inside] = gray[inside]
            x[k, 1][inside] = np.clip(inverse, 0.0, 1.0)[inside]
            x[k, 2][inside] = 1.0
            y[k][inside] = 0.0


def _margins(x, rng: np.random.Generator, share: float):
    """Black out the border of a share of the frames, as rectifying with all source pixels kept leaves it."""
    n, _, h, w = x.shape
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    for k in np.flatnonzero(rng.random(n) < share):
        # content: a rounded region (a rectified image's valid pixels bulge or pinch at the corners)
        ax, ay = w * rng.uniform(0.45, 0.75), h * rng.uniform(0.45, 0.75)
        power = rng.uniform(2.5, 8.0)
        cx, cy = w / 2 + rng.uniform(-0.1, 0.1) * w, h / 2 + rng.uniform(-0.1, 0.1) * h
        outside = (np.abs((u - cx) / ax) ** power + np.abs((v - cy) / ay) ** power) > 1.0
        x[k, 0][outside] = x[k, 0].min()
        x[k, 1][outside] = 0.0
        x[k, 2][outside] = 0.0


def _speckle(x, rng: np.random.Generator, share: float):
    """Scatter wrong matches over the disparity of a share of the frames: a real matcher's outliers."""
    n, _, h, w = x.shape
    for k in np.flatnonzero(rng.random(n) < share):
        wrong = rng.random((h, w)) < rng.uniform(0.01, 0.08)
        x[k, 1][wrong] = rng.uniform(0.0, 1.0, int(wrong.sum()))
        x[k, 2][wrong] = 1.0


def head_map_scores(prob: np.ndarray, target: np.ndarray, threshold: float = 0.5) -> dict:
    """IoU of the thresholded head maps with the targets (over all frames' head cells), and recall/precision."""
    p, t = prob >= threshold, target >= 0.5
    inter, union = float((p & t).sum()), float((p | t).sum())
    return {"iou": inter / max(union, 1.0), "recall": inter / max(float(t.sum()), 1.0),
            "precision": inter / max(float(p.sum()), 1.0)}


def train_head_net(x: np.ndarray, y: np.ndarray, identity: np.ndarray, val_identities=(),
                   config: HeadNetConfig = HeadNetConfig(), report: Callable[[str], None] = print):
    """Train a head net on ``head_examples``' arrays; frames of ``val_identities`` are held out and scored.

    Returns ``(net, curve)``: the net (evaluation mode) and one dict per epoch (loss, and the
    held-out head-map scores of :func:`head_map_scores`).
    """
    import torch
    from torch import nn

    torch.manual_seed(config.seed)
    torch.set_num_threads(config.threads)
    rng = np.random.default_rng(config.seed)
    held = np.isin(identity, np.asarray(list(val_identities), np.int64))
    train_idx, val_idx = np.flatnonzero(~held), np.flatnonzero(held)
    if train_idx.size == 0:
        raise UserError("no training frames: every identity is held out")
    net = head_net(config.widths)
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    steps = config.epochs * math.ceil(train_idx.size / config.batch_size)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=config.lr, total_steps=steps)
    bce = nn.BCEWithLogitsLoss()
    x_val, y_val = x[val_idx], y[val_idx]
    curve = []
    start = time.perf_counter()
    for epoch in range(config.epochs):
        net.train()
        order = rng.permutation(train_idx)
        total = 0.0
        for b in range(0, order.size, config.batch_size):
            idx = order[b:b + config.batch_size]
            xb, yb = x[idx].copy(), y[idx].copy()
            flip = rng.random(idx.size) < 0.5
            xb[flip], yb[flip] = xb[flip][..., ::-1], yb[flip][..., ::-1]
            xb[:, 0] *= rng.uniform(0.6, 1.4, (idx.size, 1, 1)).astype(np.float32)
            _boards(xb, yb, rng, config.board_share)
            _holes(xb, rng, config.hole_share)
            _speckle(xb, rng, config.speckle_share)
            _margins(xb, rng, config.margin_share)
            xt, yt = torch.from_numpy(np.ascontiguousarray(xb)), torch.from_numpy(np.ascontiguousarray(yb))[:, None]
            logits = net(xt)
            p = torch.sigmoid(logits)
            dice = 1.0 - (2.0 * (p * yt).sum((1, 2, 3)) + 1.0) / (p.sum((1, 2, 3)) + yt.sum((1, 2, 3)) + 1.0)
            loss = bce(logits, yt) + config.dice_weight * dice.mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item() * idx.size
        row = {"epoch": epoch + 1, "loss": total / train_idx.size}
        if val_idx.size:
            row.update({f"val_{k}": v for k, v in head_map_scores(predict_maps(net, x_val), y_val).items()})
        curve.append(row)
        eta = (time.perf_counter() - start) / (epoch + 1) * (config.epochs - epoch - 1)
        report(" ".join(f"{k} {v:.4f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items())
               + f" (ETA {eta / 60:.1f} min)")
    net.eval()
    net.info = {"training": {**asdict(config), "frames": int(train_idx.size), "val_frames": int(val_idx.size),
                             "val_identities": sorted(int(i) for i in set(identity[held].tolist()))},
                "curve": curve}
    return net, curve


def predict_maps(net, x: np.ndarray, batch: int = 64) -> np.ndarray:
    """Head probabilities ``(N, H, W)`` of inputs ``x``."""
    import torch

    was_training = net.training
    net.eval()
    out = []
    with torch.inference_mode():
        for b in range(0, len(x), batch):
            out.append(torch.sigmoid(net(torch.from_numpy(x[b:b + batch])))[:, 0].numpy())
    net.train(was_training)
    return np.concatenate(out)

