"""ONNX export: one graph, (N, C, 32, 24) float32 patterns -> (N, 3) pan, tilt, roll degrees."""

from __future__ import annotations

import os
from pathlib import Path

from stereohead.data import storage
from stereohead.model.loading import ONNX_INPUT as INPUT_NAME
from stereohead.model.loading import ONNX_OUTPUT as OUTPUT_NAME
from stereohead.model.loading import TOLERANCE_DEG, TOLERANCE_FLOAT32_DEG, OnnxMismatchError, PoseModel, onnx_graph
from stereohead.pose import ANGLES

__all__ = ["OnnxMismatchError", "export_onnx", "TOLERANCE_DEG", "TOLERANCE_FLOAT32_DEG"]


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
    import numpy as np
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.intra_op_num_threads = 1
    session = onnxruntime.InferenceSession(raw, options, providers=["CPUExecutionProvider"])
    return model.onnx_difference(
        lambda x: session.run([OUTPUT_NAME], {INPUT_NAME: x})[0].astype(np.float64), n, seed)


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
    raw = _with_metadata(onnx_graph(model, opset), model)
    difference = _max_difference(raw, model, n_check, seed) if check else None
    tolerance = model.onnx_tolerance_deg
    if difference is not None and not difference <= tolerance:
        raise OnnxMismatchError(f"onnxruntime and PyTorch predictions differ by up to {difference:.3g} deg "
                                f"(tolerance {tolerance} deg); nothing written")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    storage.atomic_write(out, raw, prefix=f".{out.name}.")
    return {"path": out, "max_abs_diff_deg": difference, "tolerance_deg": tolerance}
