"""The pose networks: three-layer perceptrons (Seemann et al. 2004, section 2.2) and PoseModel.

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
"""

from __future__ import annotations

import copy
import math

import numpy as np
import torch
from torch import nn

from stereohead.patterns import PATTERN_HEIGHT, PATTERN_WIDTH, check_kind
from stereohead.pose import ANGLES

__all__ = ["StackedMLP", "PoseModel", "check_patterns", "describe_network", "network_from_metadata"]

FORMAT = "stereohead-pose-model"
FORMAT_VERSION = 1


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
        mean = np.zeros(n_inputs) if input_mean is None else np.asarray(input_mean, np.float64)
        std = np.ones(n_inputs) if input_std is None else np.asarray(input_std, np.float64)
        if mean.shape != (n_inputs,) or std.shape != (n_inputs,) or not np.all(std > 0):
            raise ValueError(f"input_mean and input_std must be ({n_inputs},) with std > 0")
        self.register_buffer("input_mean", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("input_scale", torch.tensor(1.0 / std, dtype=torch.float32))
        # The angle ranges live in model.json (the normalisation), not in the weights file.
        ranges = torch.as_tensor(np.asarray(ranges, np.float64), dtype=torch.float32)
        self.register_buffer("angle_low", ranges[:, 0].clone(), persistent=False)
        self.register_buffer("angle_span", (ranges[:, 1] - ranges[:, 0]).clone(), persistent=False)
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


class PoseModel:
    """Trained pose networks with the metadata needed to use them.

    Parameters
    ----------
    net : StackedMLP
    metadata : dict
        The ``model.json`` content (see :mod:`stereohead.train.io`); ``inputs.kind``
        tells the pattern kind the nets were trained on.

    Attributes
    ----------
    net : StackedMLP
        The trained float32 networks (what is saved).
    inference_net : StackedMLP
        Their float64 copy that :meth:`predict` runs.
    inputs : str
        The input kind: "gray", "depth" or "depth+gray".
    channels : tuple of str
        Pattern channels in input order.
    """

    def __init__(self, net: StackedMLP, metadata: dict):
        self.net = net.eval()
        # Predictions run in float64 so that they do not depend on the summation order of
        # the float32 matrix products (PyTorch and onnxruntime then agree to ~1e-6 deg).
        self.inference_net = copy.deepcopy(net).double().eval()
        self.metadata = metadata
        self.inputs = metadata["inputs"]["kind"]
        self.channels = check_kind(self.inputs)
        if net.n_inputs != len(self.channels) * PATTERN_HEIGHT * PATTERN_WIDTH:
            raise ValueError(f"network has {net.n_inputs} inputs but kind {self.inputs!r} patterns have "
                             f"{len(self.channels) * PATTERN_HEIGHT * PATTERN_WIDTH}")

    def __repr__(self) -> str:
        net = self.net
        layout = "joint" if net.groups == 1 else "per-angle"
        return f"PoseModel(inputs={self.inputs!r}, {layout}, {net.n_inputs}-{net.hidden}-{net.outputs_per_group} x {net.groups})"

    def predict(self, patterns: np.ndarray, batch_size: int = 8192) -> np.ndarray:
        """Head pose of each pattern.

        Parameters
        ----------
        patterns : (N, C, 32, 24) or (C, 32, 24) float array
            As :meth:`PatternDataset.arrays` gives them, with the model's channels.
        batch_size : int
            Patterns per forward pass (bounds the memory).

        Returns
        -------
        (N, 3) float64
            Pan, tilt, roll in degrees (one row for a single pattern).
        """
        x = torch.from_numpy(np.ascontiguousarray(check_patterns(patterns, self.inputs)))
        with torch.inference_mode():
            out = [self.inference_net(x[i:i + batch_size].double()) for i in range(0, len(x), batch_size)]
        return torch.cat(out).numpy() if out else np.zeros((0, len(ANGLES)))


def describe_network(net: StackedMLP, kind: str) -> dict:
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
        "network": {"layout": "joint" if net.groups == 1 else "per-angle", "n_inputs": net.n_inputs,
                    "hidden": net.hidden, "groups": net.groups, "outputs_per_group": net.outputs_per_group,
                    "input_standardisation": "(x - input_mean) * input_scale, per input unit",
                    "hidden_activation": "tanh", "output_activation": "sigmoid"},
    }


def network_from_metadata(metadata: dict) -> StackedMLP:
    """An untrained (zero) :class:`StackedMLP` shaped as ``metadata`` describes."""
    network, ranges = metadata["network"], metadata["outputs"]["ranges"]
    return StackedMLP(int(network["n_inputs"]), int(network["hidden"]), int(network["groups"]),
                      int(network["outputs_per_group"]), np.array([ranges[a] for a in ANGLES], np.float64))
