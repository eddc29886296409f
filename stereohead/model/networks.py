"""The pose networks (inference side, no training code): three-layer perceptrons, a small CNN, PoseModel.

The perceptrons are those of Seemann et al. 2004, section 2.2.
A :class:`StackedMLP` holds ``G`` independent perceptrons with the same input:
``G = 3`` one-output nets (pan, tilt, roll; the paper's best) or ``G = 1`` joint net
with three outputs. Their first layers are the column blocks of one matrix, so the
three nets cost one matrix product; the second layers are a batched product. No
weight is shared and each output's loss only reaches its own net's weights, so the
nets train exactly as if trained one by one.

A net standardises its inputs with the training patterns' per-unit mean and
standard deviation (stored with the weights), has a tanh hidden layer and sigmoid
output units: the angle normalised to [0, 1] over its configured range. The
module's ``forward`` maps that back to degrees, so an exported graph returns
degrees too.

:class:`PoseCNN` is the option to compare against (``network="cnn"``): the same
inputs, standardisation and sigmoid outputs, with three convolution blocks in
place of the single hidden layer. It is one joint net with three outputs.

Training (:mod:`stereohead.train`) builds on these; a robot runs them without it.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from torch import nn

from stereohead.frontend.pattern import PATTERN_HEIGHT, PATTERN_WIDTH, check_kind
from stereohead.model.folder import CNN_WIDTHS, FORMAT, FORMAT_VERSION, NETWORKS
from stereohead.pose import ANGLES, MIRROR_SIGNS

__all__ = ["StackedMLP", "PoseCNN", "PoseEnsemble", "TestTimeAverage", "check_patterns", "describe_network",
           "network_from_metadata", "network_shape"]


def check_patterns(patterns: np.ndarray, kind: str) -> np.ndarray:
    """``patterns`` of input kind ``kind`` as a (N, C, 32, 24) float32 array.

    A single (C, 32, 24) pattern becomes a batch of one. Raises ValueError naming
    the expected and the actual shape (channel count or pattern size), a non-float
    dtype or non-finite values.
    """
    channels = check_kind(kind)
    patterns = np.asarray(patterns)
    if patterns.ndim == 3:
        patterns = patterns[None]
    expected = (len(channels), PATTERN_HEIGHT, PATTERN_WIDTH)
    if patterns.ndim != 4:
        raise ValueError(f"expected patterns of shape (N, {', '.join(map(str, expected))}) or {expected}, "
                         f"got shape {patterns.shape}")
    if patterns.shape[1] != expected[0]:
        raise ValueError(f"expected {kind!r} patterns with {expected[0]} channel(s) {channels}, "
                         f"got {patterns.shape[1]} channel(s) (shape {patterns.shape})")
    if patterns.shape[2:] != expected[1:]:
        raise ValueError(f"expected {PATTERN_HEIGHT}x{PATTERN_WIDTH} patterns (rows x columns), "
                         f"got {patterns.shape[2]}x{patterns.shape[3]}")
    if not np.issubdtype(patterns.dtype, np.floating):
        raise ValueError(f"patterns must be floats in [0, 1], got dtype {patterns.dtype}")
    patterns = patterns.astype(np.float32, copy=False)
    if not np.isfinite(patterns).all():
        raise ValueError("patterns contain NaN or infinite values")
    return patterns


def _register_scaling(module: nn.Module, n_inputs: int, input_mean: np.ndarray | None,
                      input_std: np.ndarray | None, ranges: np.ndarray) -> None:
    """Buffers of a net's input standardisation (saved) and angle normalisation (not saved)."""
    mean = np.zeros(n_inputs) if input_mean is None else np.asarray(input_mean, np.float64)
    std = np.ones(n_inputs) if input_std is None else np.asarray(input_std, np.float64)
    if mean.shape != (n_inputs,) or std.shape != (n_inputs,) or not np.all(std > 0):
        raise ValueError(f"input_mean and input_std must be ({n_inputs},) with std > 0")
    module.register_buffer("input_mean", torch.tensor(mean, dtype=torch.float32))
    module.register_buffer("input_scale", torch.tensor(1.0 / std, dtype=torch.float32))
    # The angle ranges live in model.json (the normalisation), not in the weights file.
    ranges = torch.as_tensor(np.asarray(ranges, np.float64), dtype=torch.float32)
    module.register_buffer("angle_low", ranges[:, 0].clone(), persistent=False)
    module.register_buffer("angle_span", (ranges[:, 1] - ranges[:, 0]).clone(), persistent=False)


class StackedMLP(nn.Module):
    """``groups`` independent tanh-hidden, sigmoid-output perceptrons evaluated together.

    Parameters
    ----------
    n_inputs : int
        Input units (768 for one channel, 1536 for depth+gray).
    hidden : int
        Hidden units of each net.
    groups, outputs_per_group : int
        3 and 1 (one net per angle) or 1 and 3 (joint net); ``groups *
        outputs_per_group`` must be 3, in the order pan, tilt, roll.
    ranges : (3, 2) array
        ``[low, high]`` degrees of pan, tilt and roll: the sigmoid's 0 and 1.
    generator : torch.Generator, optional
        Source of the initial weights (uniform +-1/sqrt(fan_in), PyTorch's
        ``nn.Linear`` default); zeros if omitted (weights to be loaded).
    input_mean, input_std : (n_inputs,) arrays, optional
        Input standardisation ``(x - mean) / std`` applied before the first layer
        (default 0 and 1: none). It is part of the model, saved and exported with it.
    """

    def __init__(self, n_inputs: int, hidden: int, groups: int, outputs_per_group: int,
                 ranges: np.ndarray, generator: torch.Generator | None = None,
                 input_mean: np.ndarray | None = None, input_std: np.ndarray | None = None):
        super().__init__()
        if groups * outputs_per_group != len(ANGLES):
            raise ValueError(f"groups x outputs_per_group must be {len(ANGLES)}, got {groups} x {outputs_per_group}")
        if n_inputs < 1 or hidden < 1:
            raise ValueError(f"need n_inputs >= 1 and hidden >= 1, got {n_inputs} and {hidden}")
        self.n_inputs, self.hidden, self.groups, self.outputs_per_group = n_inputs, hidden, groups, outputs_per_group
        # Column block g of w1 (and of b1) is the hidden layer of net g.
        self.w1 = nn.Parameter(torch.zeros(n_inputs, groups * hidden))
        self.b1 = nn.Parameter(torch.zeros(groups * hidden))
        self.w2 = nn.Parameter(torch.zeros(groups, hidden, outputs_per_group))
        self.b2 = nn.Parameter(torch.zeros(groups, outputs_per_group))
        _register_scaling(self, n_inputs, input_mean, input_std, ranges)
        if generator is not None:
            with torch.no_grad():
                for tensor, fan_in in ((self.w1, n_inputs), (self.b1, n_inputs), (self.w2, hidden), (self.b2, hidden)):
                    bound = 1.0 / math.sqrt(fan_in)
                    tensor.uniform_(-bound, bound, generator=generator)

    def normalized(self, x: torch.Tensor) -> torch.Tensor:
        """(N, n_inputs) flattened patterns -> (N, 3) sigmoid outputs in [0, 1]."""
        n = x.shape[0]
        h = torch.tanh(((x - self.input_mean) * self.input_scale) @ self.w1 + self.b1)
        h = h.reshape(n, self.groups, self.hidden)
        y = torch.bmm(h.transpose(0, 1), self.w2).transpose(0, 1) + self.b2   # (N, G, O)
        return torch.sigmoid(y).reshape(n, self.groups * self.outputs_per_group)

    def forward(self, patterns: torch.Tensor) -> torch.Tensor:
        """(N, C, 32, 24) patterns -> (N, 3) pan, tilt, roll in degrees."""
        return self.angle_low + self.angle_span * self.normalized(patterns.flatten(1))

    def group_slices(self, g: int) -> dict[str, tuple]:
        """Index of net ``g``'s entries in each parameter (for per-net snapshots)."""
        block = slice(g * self.hidden, (g + 1) * self.hidden)
        return {"w1": (slice(None), block), "b1": (block,), "w2": (g,), "b2": (g,)}


class PoseCNN(nn.Module):
    """Three convolution blocks and a hidden layer: one joint net for pan, tilt and roll.

    Each block is a 3x3 convolution (padding 1), batch normalisation, ReLU and 2x2
    max-pooling, so the 32x24 pattern becomes ``widths[-1]`` maps of 4x3; a ReLU
    layer of ``hidden`` units and three sigmoid outputs follow.

    Parameters
    ----------
    channels : int
        Pattern channels (1, or 2 for depth+gray).
    hidden : int
        Units of the fully connected hidden layer.
    ranges : (3, 2) array
        ``[low, high]`` degrees of pan, tilt and roll: the sigmoid's 0 and 1.
    generator : torch.Generator, optional
        Source of the initial weights (PyTorch's default initialisation, drawn
        under a seed taken from it); PyTorch's global generator if omitted.
    input_mean, input_std : (channels * 768,) arrays, optional
        Per-unit input standardisation, as for :class:`StackedMLP`.
    widths : tuple of 3 int
        Channels of the convolution blocks.
    """

    groups, outputs_per_group = 1, len(ANGLES)

    def __init__(self, channels: int, hidden: int, ranges: np.ndarray, generator: torch.Generator | None = None,
                 input_mean: np.ndarray | None = None, input_std: np.ndarray | None = None,
                 widths: tuple[int, ...] = CNN_WIDTHS):
        super().__init__()
        if channels < 1 or hidden < 1 or len(widths) != 3 or min(widths) < 1:
            raise ValueError("need channels >= 1, hidden >= 1 and three positive widths, "
                             f"got {channels}, {hidden}, {widths}")
        self.channels, self.hidden, self.widths = channels, hidden, tuple(int(w) for w in widths)
        self.n_inputs = channels * PATTERN_HEIGHT * PATTERN_WIDTH
        seed = None if generator is None else int(torch.randint(0, 2 ** 62, (1,), generator=generator))
        with torch.random.fork_rng(devices=[]):
            if seed is not None:
                torch.manual_seed(seed)
            blocks, previous = [], channels
            for width in self.widths:
                blocks += [nn.Conv2d(previous, width, 3, padding=1), nn.BatchNorm2d(width), nn.ReLU(), nn.MaxPool2d(2)]
                previous = width
            self.features = nn.Sequential(*blocks)
            cells = (PATTERN_HEIGHT // 8) * (PATTERN_WIDTH // 8)
            self.head = nn.Sequential(nn.Flatten(), nn.Linear(previous * cells, hidden), nn.ReLU(),
                                      nn.Linear(hidden, len(ANGLES)))
        _register_scaling(self, self.n_inputs, input_mean, input_std, ranges)

    def normalized(self, x: torch.Tensor) -> torch.Tensor:
        """(N, n_inputs) flattened patterns -> (N, 3) sigmoid outputs in [0, 1]."""
        z = ((x - self.input_mean) * self.input_scale).reshape(-1, self.channels, PATTERN_HEIGHT, PATTERN_WIDTH)
        return torch.sigmoid(self.head(self.features(z)))

    def forward(self, patterns: torch.Tensor) -> torch.Tensor:
        """(N, C, 32, 24) patterns -> (N, 3) pan, tilt, roll in degrees."""
        return self.angle_low + self.angle_span * self.normalized(patterns.flatten(1))


class PoseEnsemble(nn.Module):
    """Several trained pose nets for the same patterns and angle ranges, their angles averaged.

    Nets trained with other seeds (or data, or settings) err differently; the mean
    of their angles errs less than each of them (see the README's benchmarks).

    Parameters
    ----------
    members : sequence of StackedMLP or PoseCNN
        At least two, with equal input sizes and angle ranges.
    """

    groups, outputs_per_group = 1, len(ANGLES)

    def __init__(self, members: Sequence[nn.Module]):
        super().__init__()
        if len(members) < 2:
            raise ValueError(f"an ensemble needs at least two nets, got {len(members)}")
        if len({m.n_inputs for m in members}) != 1:
            raise ValueError(f"ensemble members take different inputs: {[m.n_inputs for m in members]} units")
        low, span = members[0].angle_low, members[0].angle_span
        if not all(torch.equal(m.angle_low, low) and torch.equal(m.angle_span, span) for m in members):
            raise ValueError("ensemble members were trained for different angle ranges")
        self.members = nn.ModuleList(members)
        self.n_inputs = members[0].n_inputs
        self.register_buffer("angle_low", low.clone(), persistent=False)
        self.register_buffer("angle_span", span.clone(), persistent=False)

    def forward(self, patterns: torch.Tensor) -> torch.Tensor:
        """(N, C, 32, 24) patterns -> (N, 3) pan, tilt, roll in degrees: the members' mean."""
        return torch.stack([m(patterns) for m in self.members]).mean(dim=0)


class TestTimeAverage(nn.Module):
    """A pose net's angles averaged over mirror images and small moves of each pattern.

    For every pattern the net sees the pattern moved by each whole number of
    pattern pixels ``(dy, dx)`` in ``[-shift, shift]`` (the vacated border is
    background, as in the ``shift`` augmentation) and, with ``mirror``, each of
    those mirrored left-right, its angles then turned back with pan and roll
    negated (:data:`~stereohead.pose.MIRROR_SIGNS`); the angles are averaged.
    Mirroring makes the predictions left-right symmetric; the moves average out
    the net's sensitivity to where the box puts the head. The cost is one forward
    pass per variant, ``(2 shift + 1)**2`` times 2 with ``mirror``. It is a module,
    so the exported ONNX graph averages too.

    Parameters
    ----------
    net : nn.Module
        (N, C, 32, 24) patterns -> (N, 3) degrees.
    mirror : bool
    shift : int
        Largest move in pattern pixels along each axis (0: none).
    """

    def __init__(self, net: nn.Module, mirror: bool, shift: int):
        super().__init__()
        self.net, self.mirror, self.shift = net, bool(mirror), int(shift)
        self.moves = [(dy, dx) for dy in range(-self.shift, self.shift + 1)
                      for dx in range(-self.shift, self.shift + 1)]
        self.register_buffer("columns", torch.arange(PATTERN_WIDTH - 1, -1, -1), persistent=False)
        self.register_buffer("signs", torch.tensor(MIRROR_SIGNS, dtype=torch.float32), persistent=False)

    @property
    def variants(self) -> int:
        """Forward passes per pattern."""
        return len(self.moves) * (2 if self.mirror else 1)

    def forward(self, patterns: torch.Tensor) -> torch.Tensor:
        """(N, C, 32, 24) patterns -> (N, 3) pan, tilt, roll in degrees."""
        s = self.shift
        padded = nn.functional.pad(patterns, (s, s, s, s)) if s else patterns
        # Moved by (dy, dx): row r of the result is row r - dy of the pattern.
        views = [padded[:, :, s - dy:s - dy + PATTERN_HEIGHT, s - dx:s - dx + PATTERN_WIDTH] for dy, dx in self.moves]
        if self.mirror:
            views += [v.index_select(3, self.columns) for v in views]
        angles = self.net(torch.cat(views)).reshape(len(views), -1, len(ANGLES))
        if self.mirror:
            half = len(self.moves)
            angles = torch.cat([angles[:half], angles[half:] * self.signs])
        return angles.mean(dim=0)


def network_shape(net: nn.Module) -> str:
    """A one-line description of the layer sizes of ``net`` (an MLP, a CNN or an ensemble of them)."""
    if isinstance(net, PoseEnsemble):
        return f"ensemble of {len(net.members)} [" + "; ".join(network_shape(m) for m in net.members) + "]"
    if isinstance(net, PoseCNN):
        return f"cnn {net.channels}x32x24-{'-'.join(map(str, net.widths))}-{net.hidden}-3"
    layout = "joint" if net.groups == 1 else "per-angle"
    return f"{layout}, {net.n_inputs}-{net.hidden}-{net.outputs_per_group} x {net.groups}"


def describe_network(net: StackedMLP | PoseCNN | PoseEnsemble, kind: str) -> dict:
    """The ``inputs``, ``outputs`` and ``network`` sections of ``model.json`` for ``net``."""
    low = net.angle_low.double().numpy()
    high = low + net.angle_span.double().numpy()
    return {
        "format": FORMAT, "version": FORMAT_VERSION,
        "inputs": {"kind": kind, "channels": list(check_kind(kind)), "height": PATTERN_HEIGHT,
                   "width": PATTERN_WIDTH, "layout": "(N, C, height, width) float32 in [0, 1], "
                   "flattened in C order to the input units"},
        "outputs": {"angles": list(ANGLES), "unit": "deg",
                    "ranges": {a: [float(lo), float(hi)] for a, lo, hi in zip(ANGLES, low, high)},
                    "normalisation": "angle = low + (high - low) * sigmoid output"},
        "network": _network_section(net),
    }


def _network_section(net: StackedMLP | PoseCNN | PoseEnsemble) -> dict:
    if isinstance(net, PoseEnsemble):
        return {"type": "ensemble", "n_inputs": net.n_inputs, "combination": "mean of the members' angles",
                "members": [_network_section(m) for m in net.members]}
    common = {"layout": "joint" if net.groups == 1 else "per-angle", "n_inputs": net.n_inputs,
              "hidden": net.hidden, "groups": net.groups, "outputs_per_group": net.outputs_per_group,
              "input_standardisation": "(x - input_mean) * input_scale, per input unit"}
    if isinstance(net, PoseCNN):
        return {"type": "cnn", **common, "channels": net.channels, "conv_widths": list(net.widths),
                "blocks": "conv 3x3 (padding 1), batch norm, ReLU, max-pool 2x2",
                "hidden_activation": "relu", "output_activation": "sigmoid"}
    return {"type": "mlp", **common, "hidden_activation": "tanh", "output_activation": "sigmoid"}


def network_from_metadata(metadata: dict) -> StackedMLP | PoseCNN | PoseEnsemble:
    """An untrained network shaped as ``metadata`` describes (weights to be loaded)."""
    network, ranges = metadata["network"], metadata["outputs"]["ranges"]
    kind = network.get("type", "mlp")  # models saved before the CNN option are perceptrons
    if kind not in (*NETWORKS, "ensemble"):
        raise ValueError(f"unknown network type {kind!r}; this package knows {', '.join(NETWORKS)} and ensemble")
    if kind == "ensemble":
        return PoseEnsemble([network_from_metadata({**metadata, "network": member}) for member in network["members"]])
    if kind == "cnn":
        return PoseCNN(int(network["channels"]), int(network["hidden"]),
                       np.array([ranges[a] for a in ANGLES], np.float64), widths=tuple(network["conv_widths"]))
    return StackedMLP(int(network["n_inputs"]), int(network["hidden"]), int(network["groups"]),
                      int(network["outputs_per_group"]), np.array([ranges[a] for a in ANGLES], np.float64))
