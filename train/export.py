"""ONNX export: one graph, (N, C, 32, 24) float32 patterns -> (N, 3) pan, tilt, roll degrees."""

from __future__ import annotations

import io
import os
import warnings
from pathlib import Path

import numpy as np
import torch

from stereohead import storage
from stereohead.patterns import PATTERN_HEIGHT, PATTERN_WIDTH
from stereohead.pose import ANGLES

from .model import PoseModel

__all__ = ["OnnxMismatchError", "export_onnx", "TOLERANCE_DEG", "TOLERANCE_FLOAT32_DEG"]

#: Largest accepted difference between onnxruntime and PyTorch predictions (float64 graph).
TOLERANCE_DEG = 1e-4
#: The same for float32 graphs (the CNN: onnxruntime has no float64 convolution), whose
#: summation-order differences reach ~5e-5 deg.
TOLERANCE_FLOAT32_DEG = 1e-3
INPUT_NAME, OUTPUT_NAME = "patterns", "pose_deg"


class OnnxMismatchError(ValueError):
    """The exported graph's predictions differ from PyTorch's by more than the tolerance."""


class _Graph(torch.nn.Module):
    """float32 patterns in, float32 degrees out, computed in ``dtype`` (as :meth:`PoseModel.predict`)."""

    def __init__(self, net: torch.nn.Module, dtype: torch.dtype):
        super().__init__()
        self.net, self.dtype = net, dtype

    def forward(self, patterns: torch.Tensor) -> torch.Tensor:
        return self.net(patterns.to(self.dtype)).float()


def _onnx_bytes(model: PoseModel, opset: int) -> bytes:
    net = _Graph(model.inference_net, model.dtype).eval()
    example = torch.zeros(2, len(model.channels), PATTERN_HEIGHT, PATTERN_WIDTH)
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        # The TorchScript exporter announces its own deprecation; it needs no onnxscript.
        warnings.simplefilter("ignore", category=DeprecationWarning)
        warnings.simplefilter("ignore", category=FutureWarning)
        # The test-time average's slices cannot all be folded into constants; harmless.
        warnings.filterwarnings("ignore", message="Constant folding", category=UserWarning)
        torch.onnx.export(net, (example,), buffer, dynamo=False, input_names=[INPUT_NAME],
                          output_names=[OUTPUT_NAME], opset_version=opset,
                          dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}})
    return buffer.getvalue()


def _with_metadata(raw: bytes, model: PoseModel) -> bytes:
    """Record the input kind and output meaning in the graph, for users without model.json."""
    import onnx

    graph = onnx.load_from_string(raw)
    ranges = model.metadata["outputs"]["ranges"]
    props = {"stereohead_inputs": model.inputs, "stereohead_channels": ",".join(model.channels),
             "stereohead_outputs": ",".join(f"{a}_deg" for a in ANGLES),
             "stereohead_ranges": ";".join(f"{a}:{ranges[a][0]}:{ranges[a][1]}" for a in ANGLES)}
    for key, value in props.items():
        entry = graph.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(graph)
    return graph.SerializeToString()


def _max_difference(raw: bytes, model: PoseModel, n: int, seed: int) -> float:
    import onnxruntime

    rng = np.random.default_rng(seed)
    patterns = rng.random((n, len(model.channels), PATTERN_HEIGHT, PATTERN_WIDTH), dtype=np.float32)
    patterns[0] = 0.0  # an empty pattern: every sigmoid near its bias
    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = 1
    session = onnxruntime.InferenceSession(raw, options, providers=["CPUExecutionProvider"])
    onnx_deg = session.run([OUTPUT_NAME], {INPUT_NAME: patterns})[0].astype(np.float64)
    return float(np.max(np.abs(onnx_deg - model.predict(patterns))))


def export_onnx(model: PoseModel, out: str | os.PathLike, *, check: bool = True, n_check: int = 256,
                seed: int = 0, opset: int = 17) -> dict:
    """Write the model's networks as one ONNX graph with a dynamic batch axis.

    Parameters
    ----------
    model : PoseModel
    out : path
        ``.onnx`` file, replaced atomically.
    check : bool
        Run the graph with onnxruntime on ``n_check`` random patterns (seeded by
        ``seed``) and compare with :meth:`PoseModel.predict`; nothing is written
        if they differ by more than :data:`TOLERANCE_DEG` (perceptrons) or
        :data:`TOLERANCE_FLOAT32_DEG` (the CNN).
    opset : int
        ONNX opset.

    Returns
    -------
    dict
        ``path``, ``max_abs_diff_deg`` (None without the check) and the
        ``tolerance_deg`` it was held to.

    Raises
    ------
    OnnxMismatchError
        The check failed.
    ModuleNotFoundError
        onnx (or, for the check, onnxruntime) is not installed.
    """
    raw = _with_metadata(_onnx_bytes(model, opset), model)
    difference = _max_difference(raw, model, n_check, seed) if check else None
    tolerance = TOLERANCE_DEG if model.dtype == torch.float64 else TOLERANCE_FLOAT32_DEG
    if difference is not None and not difference <= tolerance:
        raise OnnxMismatchError(f"onnxruntime and PyTorch predictions differ by up to {difference:.3g} deg "
                                f"(tolerance {tolerance} deg); nothing written")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    storage.atomic_write(out, raw, prefix=f".{out.name}.")
    return {"path": out, "max_abs_diff_deg": difference, "tolerance_deg": tolerance}
