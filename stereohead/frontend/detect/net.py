"""A small convolutional net that finds the head from the matcher's disparity and the gray image (robot side).

The disparity detector looks for a head in the confident features of the disparity; a real face's
smooth skin leaves few of them, and a head joined to its body or to a board held in front of it
comes out as one mass. The renderer labels every head pixel, so a net can learn the head's shape
from the matcher's whole disparity and the image together, on renders. This module holds the net's
inputs (:func:`net_inputs`: one source of truth for training and detection), the net
(:func:`head_net`), its weights' file (:func:`load_head_net`, :func:`save_head_net`) and the
detector (:class:`NetHeadDetector`): the head map thresholded, each blob checked at its stereo
depth as the disparity detector's heads are (a head's size, the band given), the nearest kept.

Inputs, on a grid :data:`GRID_HEIGHT` rows high (the frame's aspect kept, width a multiple of 8):
the gray image standardised per frame; the inverse depth of the matcher's disparity,
``INVERSE_DEPTH_SCALE / z`` clipped to 1 (0 where there is none); and where there is one.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import cv2
import numpy as np

from stereohead.frontend.detect.base import (
    HeadDetection,
    HeadSizeModel,
    check_band,
    check_inputs,
    clip_box,
    head_distance,
    in_band,
    median,
)
from stereohead.frontend.stereo import DisparityMap
from stereohead.rig import StereoRig

__all__ = ["GRID_HEIGHT", "INPUT_CHANNELS", "DEFAULT_WIDTHS", "head_net", "NetHeadDetector", "net_grid", "net_inputs",
           "load_head_net", "save_head_net", "DEFAULT_HEAD_NET"]

#: Rows of the grid the net sees; the frame is resized to it.
GRID_HEIGHT = 120
#: Inverse depth (1/m) that maps to 1: a head nearer than this saturates the channel.
INVERSE_DEPTH_SCALE = 0.4
#: The input channels, in order.
INPUT_CHANNELS = ("gray", "inverse_depth", "matched")
#: Channels of the net's levels (the stem's first).
DEFAULT_WIDTHS = (16, 32, 48, 64)
#: The shipped weights.
DEFAULT_HEAD_NET = Path(__file__).resolve().parents[2] / "pretrained" / "headnet"
_FORMAT = "stereohead-head-net"


def net_grid(width: int, height: int) -> tuple[int, int]:
    """The ``(width, height)`` of the net's grid for a ``width x height`` frame."""
    grid_w = max(8, int(round(width * GRID_HEIGHT / height / 8.0)) * 8)
    return grid_w, GRID_HEIGHT


def net_inputs(left: np.ndarray, dmap: DisparityMap, rig: StereoRig) -> np.ndarray:
    """The net's ``(3, GRID_HEIGHT, W)`` float32 inputs of one frame (see the module's docstring)."""
    grid = net_grid(rig.width, rig.height)
    gray = left if left.ndim == 2 else cv2.cvtColor(left, cv2.COLOR_RGB2GRAY)
    g = cv2.resize(gray, grid, interpolation=cv2.INTER_AREA).astype(np.float32)
    g = (g - g.mean()) / max(float(g.std()), 1.0)
    d = dmap.disparity
    matched = (d > 0).astype(np.float32)  # NaN compares False
    inverse = np.where(matched > 0, d, 0.0).astype(np.float32)
    inverse *= np.float32(INVERSE_DEPTH_SCALE / (rig.disparity_focal * rig.baseline))
    np.minimum(inverse, 1.0, out=inverse)
    # the mean over the matched pixels of each grid cell, not over the holes
    m = cv2.resize(matched, grid, interpolation=cv2.INTER_AREA)
    inv = cv2.resize(inverse, grid, interpolation=cv2.INTER_AREA) / np.maximum(m, 1e-3)
    return np.stack([g, np.where(m > 0.05, inv, 0.0), m]).astype(np.float32)


def _torch():
    import torch
    from torch import nn

    return torch, nn


def head_net(widths: tuple[int, ...] = DEFAULT_WIDTHS):
    """A new small U-Net (torch, imported here only): ``(N, 3, H, W)`` inputs -> ``(N, 1, H, W)`` head logits.

    A stride-2 stem, then one encoder level per width (max-pooled between them), a decoder back to
    the stem's half-size grid with the encoder's features beside it, and the logits resized to the
    input's size: the head is found at half the grid's size, which keeps the net a few milliseconds.
    """
    torch, nn = _torch()

    def conv(i, o, stride=1):
        return nn.Sequential(nn.Conv2d(i, o, 3, stride=stride, padding=1, bias=False), nn.BatchNorm2d(o),
                             nn.ReLU(inplace=True))

    class _HeadNet(nn.Module):
        def __init__(self):
            super().__init__()
            self.widths = tuple(int(w) for w in widths)
            w = self.widths
            self.stem = conv(len(INPUT_CHANNELS), w[0], stride=2)
            deeper = [nn.Sequential(conv(w[k], w[k + 1]), conv(w[k + 1], w[k + 1])) for k in range(len(w) - 1)]
            self.down = nn.ModuleList([conv(w[0], w[0])] + deeper)
            self.up = nn.ModuleList([conv(w[k + 1] + w[k], w[k]) for k in range(len(w) - 1)])
            self.out = nn.Conv2d(w[0], 1, 1)

        def forward(self, x):
            size = x.shape[-2:]
            x = self.stem(x)
            skips = []
            for k, layer in enumerate(self.down):
                x = layer(x if k == 0 else nn.functional.max_pool2d(x, 2))
                skips.append(x)
            for k in range(len(self.up) - 1, -1, -1):
                x = nn.functional.interpolate(x, size=skips[k].shape[-2:], mode="nearest")
                x = self.up[k](torch.cat([x, skips[k]], dim=1))
            return nn.functional.interpolate(self.out(x), size=size, mode="bilinear", align_corners=False)

    return _HeadNet()


def save_head_net(net, folder: str | Path, info: dict) -> Path:
    """Write ``net``'s weights (safetensors) and ``model.json`` (its widths, inputs and ``info``) into ``folder``."""
    from safetensors.torch import save_file

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    save_file({k: v.detach().contiguous() for k, v in net.state_dict().items()}, str(folder / "model.safetensors"))
    meta = {"format": _FORMAT, "widths": list(net.widths), "inputs": list(INPUT_CHANNELS),
            "grid_height": GRID_HEIGHT, "inverse_depth_scale": INVERSE_DEPTH_SCALE, **info}
    (folder / "model.json").write_text(json.dumps(meta, indent=1) + "\n")
    return folder


def load_head_net(folder: str | Path = DEFAULT_HEAD_NET):
    """The net of a folder :func:`save_head_net` wrote, in evaluation mode; its ``model.json`` as ``net.info``."""
    from safetensors.torch import load_file

    folder = Path(folder)
    path = folder / "model.json"
    if not path.is_file():
        raise ValueError(f"{folder} holds no head net (no model.json)")
    meta = json.loads(path.read_text())
    if meta.get("format") != _FORMAT or meta.get("inputs") != list(INPUT_CHANNELS) or \
            meta.get("grid_height") != GRID_HEIGHT or meta.get("inverse_depth_scale") != INVERSE_DEPTH_SCALE:
        raise ValueError(f"{path} is not a head net of this version's inputs")
    net = head_net(tuple(meta["widths"]))
    net.load_state_dict(load_file(str(folder / "model.safetensors")))
    net.eval()
    net.info = meta
    return net


class NetHeadDetector:
    """The head as the nearest blob of the head net's map that has a head's size at its stereo depth.

    Parameters
    ----------
    rig : StereoRig
    net_folder : path
        Weights (:func:`load_head_net`); default the shipped ones.
    threshold : float
        Head probability a grid cell needs.
    size_model : HeadSizeModel
    max_size_sigma : float
        Blobs whose box's real size lies further from ``size_model`` (Mahalanobis, with the
        grid's pixel error) are dropped.
    band : (lo, hi), optional
        Camera-to-head band, metres (:func:`~stereohead.frontend.detect.base.in_band`).
    max_depth : float
        Farthest head looked for without a band.
    fallback : bool
        Where the net's map holds no plausible head, the disparity detector's answer
        (:class:`~stereohead.frontend.detect.disparity.DisparityHeadDetector` for the same band).
    """

    name = "net"
    searches_windows = False
    _nets: dict = {}

    def __init__(self, rig: StereoRig, *, net_folder: str | Path = DEFAULT_HEAD_NET, threshold: float = 0.5,
                 size_model: HeadSizeModel = HeadSizeModel(), max_size_sigma: float = 3.0,
                 band: tuple[float, float] | None = None, max_depth: float = 6.0, fallback: bool = False):
        if not isinstance(rig, StereoRig):
            raise ValueError(f"rig must be a StereoRig, not {type(rig).__name__}")
        if not (0.0 < threshold < 1.0):
            raise ValueError(f"threshold must lie in (0, 1), not {threshold!r}")
        self.rig, self.threshold, self.size_model = rig, float(threshold), size_model
        self.max_size_sigma, self.max_depth, self.band = float(max_size_sigma), float(max_depth), check_band(band)
        key = str(Path(net_folder).resolve())
        if key not in NetHeadDetector._nets:
            NetHeadDetector._nets[key] = load_head_net(net_folder)
        self.net = NetHeadDetector._nets[key]
        self.fallback = None
        if fallback:
            from stereohead.frontend.detect.disparity import DisparityHeadDetector

            options = DisparityHeadDetector.band_options(self.band) if self.band is not None else {}
            self.fallback = DisparityHeadDetector(rig, **options)

    @staticmethod
    def band_options(distance: tuple[float, float]) -> dict:
        """Constructor options for heads ``distance = (lo, hi)`` m from the camera."""
        lo, hi = (float(d) for d in distance)
        return {"band": (lo, hi), "max_depth": hi + 1.0}

    def reset(self) -> None:
        """Nothing to forget: the method keeps no state between frames."""

    def head_map(self, left: np.ndarray, dmap: DisparityMap) -> np.ndarray:
        """Head probability on the net's grid, ``(GRID_HEIGHT, W)`` float32."""
        torch, _ = _torch()
        x = torch.from_numpy(net_inputs(left, dmap, self.rig))[None]
        with torch.inference_mode():
            return torch.sigmoid(self.net(x))[0, 0].numpy()

    def _blob_depth(self, dmap: DisparityMap, blob: np.ndarray, x0: int, y0: int, rows: int) -> float:
        """Depth (m) of the median disparity of the blob's first ``rows`` rows; NaN with too few matched."""
        d = dmap.disparity[y0:y0 + rows, x0:x0 + blob.shape[1]][blob[:rows]]
        d = d[d > 0]  # NaN compares False
        return self.rig.disparity_to_depth(median(d)) if d.size >= 8 else math.nan

    def head_of_blob(self, dmap: DisparityMap, blob: np.ndarray, x0: int, y0: int
                     ) -> tuple[np.ndarray, float, np.ndarray]:
        """The head box, depth and mask of one blob of the map (its pixels ``blob`` in the frame from ``x0, y0``).

        The head is the top of the blob, as the disparity detector's is the top of a mass: a net
        that marks a near torso with the head (a person filling the frame) gives one blob of both,
        and the head is its first head height of rows (the size model's mean at the blob's depth,
        the depth of those rows).
        """
        rig = self.rig
        depth = self._blob_depth(dmap, blob, x0, y0, blob.shape[0])
        for _ in range(2):  # the rows from the depth, the depth from the rows
            if not math.isfinite(depth):
                break
            rows = max(1, min(blob.shape[0], int(round(rig.fy * self.size_model.height_mean / depth))))
            depth = self._blob_depth(dmap, blob, x0, y0, rows)
        if not math.isfinite(depth):
            return np.zeros(4, np.int32), math.nan, blob
        top = blob[:rows]
        cols = np.flatnonzero(top.any(axis=0))
        box = clip_box(x0 + cols[0], y0, x0 + cols[-1] + 1, y0 + rows, rig.width, rig.height)
        return box, depth, top

    def detect(self, left_rgb: np.ndarray, dmap: DisparityMap) -> HeadDetection:
        """Find the head in one frame; ``found=False`` when no blob is a plausible head."""
        check_inputs(left_rgb, dmap, self.rig, need_colour=False)
        rig = self.rig
        prob = self.head_map(left_rgb, dmap)
        grid_h, grid_w = prob.shape
        sx, sy = rig.width / grid_w, rig.height / grid_h
        n, labels, stats, _ = cv2.connectedComponentsWithStats((prob >= self.threshold).view(np.uint8), 8)
        best = None
        for label in range(1, n):
            gx, gy, gw, gh, area = (int(v) for v in stats[label])
            if area < 2:
                continue
            x0, y0, x1, y1 = (int(v) for v in clip_box(gx * sx, gy * sy, (gx + gw) * sx, (gy + gh) * sy,
                                                       rig.width, rig.height))
            blob = cv2.resize((labels[gy:gy + gh, gx:gx + gw] == label).view(np.uint8), (x1 - x0, y1 - y0),
                              interpolation=cv2.INTER_NEAREST).astype(bool)
            box, depth, head = self.head_of_blob(dmap, blob, x0, y0)
            if not math.isfinite(depth) or depth > self.max_depth:
                continue
            if not in_band(head_distance(depth, box, rig), self.band):
                continue
            measured = self.size_model.with_pixel_error(depth, rig, max(sx, sy))
            width_m, height_m = (box[2] - box[0]) * depth / rig.fx, (box[3] - box[1]) * depth / rig.fy
            if measured.distance(width_m, height_m) > self.max_size_sigma:
                continue
            if best is None or depth < best[1]:
                mask = np.zeros(dmap.disparity.shape, bool)
                mask[y0:y0 + head.shape[0], x0:x1] = head
                best = (box, depth, measured.log_likelihood(width_m, height_m), mask)
        if best is None:
            if self.fallback is not None:
                return dataclasses.replace(self.fallback.detect(left_rgb, dmap), method=self.name)
            return HeadDetection.none(self.name)
        box, depth, score, mask = best
        return HeadDetection(True, box, mask, float(depth), float(score), self.name)
