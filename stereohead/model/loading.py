"""Trained pose models on the robot: read a model folder, predict angles (PyTorch or onnxruntime).

``load_model(MODEL_DIR)`` gives a :class:`PoseModel`; :meth:`PoseModel.predict`
runs its networks with PyTorch, :meth:`PoseModel.onnx_predictor` builds the same
graph for onnxruntime (checked against PyTorch when built). The folder format is
in :mod:`stereohead.model.folder`; training (:mod:`stereohead.train`) writes it.
"""

from __future__ import annotations

import copy
import io
import os
import warnings
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from safetensors.torch import load_file

from stereohead.data.files import sha256_file
from stereohead.distance import check_distance
from stereohead.errors import InputNotFoundError
from stereohead.frontend.pattern import PATTERN_HEIGHT, PATTERN_WIDTH, check_kind
from stereohead.model.folder import (
    MAX_RAY_SHARE,
    MAX_SHIFT,
    METADATA_NAME,
    ModelFormatError,
    check_ray_share,
    check_shift,
    read_metadata,
)
from stereohead.model.networks import (
    PoseCNN,
    StackedMLP,
    TestTimeAverage,
    check_patterns,
    network_from_metadata,
    network_shape,
)
from stereohead.pose import ANGLES

__all__ = ["PoseModel", "load_model", "ModelFormatError", "onnx_graph", "OnnxMismatchError",
           "TOLERANCE_DEG", "TOLERANCE_FLOAT32_DEG", "ONNX_INPUT", "ONNX_OUTPUT"]

#: Largest accepted difference between onnxruntime and PyTorch predictions (float64 graph).
TOLERANCE_DEG = 1e-4
#: The same for float32 graphs (the CNN: onnxruntime has no float64 convolution), whose
#: summation-order differences reach ~5e-5 deg.
TOLERANCE_FLOAT32_DEG = 1e-3
ONNX_INPUT, ONNX_OUTPUT = "patterns", "pose_deg"


class OnnxMismatchError(ValueError):
    """The ONNX graph's predictions differ from PyTorch's by more than the tolerance."""


class PoseModel:
    """Trained pose networks with the metadata needed to use them.

    Parameters
    ----------
    net : StackedMLP or PoseCNN
    metadata : dict
        The ``model.json`` content (see :mod:`stereohead.model.folder`); ``inputs.kind``
        tells the pattern kind the nets were trained on.

    Attributes
    ----------
    net : StackedMLP or PoseCNN
        The trained float32 networks (what is saved).
    inference_net : StackedMLP, PoseCNN or TestTimeAverage
        The copy that :meth:`predict` runs: float64 for perceptrons, float32 for
        the CNN (as its ONNX graph: onnxruntime has no float64 convolution),
        wrapped in :class:`TestTimeAverage` when :attr:`mirror_average` or
        :attr:`shift_average` asks for it.
    mirror_average : bool
        Predictions average each pattern with its mirror image.
    shift_average : int
        Predictions average each pattern moved by up to this many pattern pixels.
        Both are ``model.json``'s ``inference`` section, set by the TrainConfig
        fields of the same names.
    ray_share : (float, float)
        The shares of the head's azimuth and elevation that the nets report into pan and
        tilt (``inference.ray_share``, fitted on validation renders by ``stereohead
        ray-share``; (0, 0) where none is recorded). The estimator takes them off
        (:func:`~stereohead.frontend.aim.remove_ray_share`); :meth:`predict` gives the
        nets' own answer.
    inputs : str
        The input kind: "gray", "depth" or "depth+gray".
    channels : tuple of str
        Pattern channels in input order.
    """

    def __init__(self, net: StackedMLP | PoseCNN, metadata: dict):
        self.net = net.eval()
        # Perceptron predictions run in float64 so that they do not depend on the summation
        # order of the float32 matrix products (PyTorch and onnxruntime then agree to ~1e-6 deg).
        self.dtype = torch.float32 if any(isinstance(m, PoseCNN) for m in net.modules()) else torch.float64
        self.metadata = metadata
        inference = metadata.get("inference", {})
        self.mirror_average = bool(inference.get("mirror_average", False))
        self.shift_average = int(inference.get("shift_average", 0))
        self.ray_share = check_ray_share(inference.get("ray_share", {}))
        inference_net = copy.deepcopy(net)
        if self.mirror_average or self.shift_average:
            inference_net = TestTimeAverage(inference_net, self.mirror_average, self.shift_average)
        self.inference_net = inference_net.to(self.dtype).eval()
        self.inputs = metadata["inputs"]["kind"]
        self._onnx_predictors: dict = {}
        self.channels = check_kind(self.inputs)
        if net.n_inputs != len(self.channels) * PATTERN_HEIGHT * PATTERN_WIDTH:
            raise ValueError(f"network has {net.n_inputs} inputs but kind {self.inputs!r} patterns have "
                             f"{len(self.channels) * PATTERN_HEIGHT * PATTERN_WIDTH}")

    def __repr__(self) -> str:
        shape = network_shape(self.net)
        averaged = (["mirror"] if self.mirror_average else []) + ([f"shifts +-{self.shift_average}"]
                                                                   if self.shift_average else [])
        share = (f", ray share {self.ray_share[0]:+.2f} / {self.ray_share[1]:+.2f}" if any(self.ray_share)
                 else "")
        return (f"PoseModel(inputs={self.inputs!r}, {shape}"
                f"{', averaged over ' + ' and '.join(averaged) if averaged else ''}{share})")

    def with_inference(self, mirror_average: bool | None = None, shift_average: int | None = None,
                       distance: tuple[float, float] | None = None,
                       ray_share: tuple[float, float] | None = None) -> "PoseModel":
        """The same trained nets run another way (None: keep the model's).

        Test-time averaging; ``distance``: the camera-to-head band (m) the estimator
        searches when given none, recorded where the model was validated beyond its
        training renders' band (:attr:`TrainedCamera.band <stereohead.runtime.coverage.TrainedCamera.band>`);
        ``ray_share``: (pan, tilt) shares of the ray's angles the estimator takes off
        (:attr:`ray_share`). None touches the weights, so each can be tried on (and saved with
        :func:`~stereohead.train.io.save_model` for) a trained model.
        """
        inference = {**self.metadata.get("inference", {}),
                     "mirror_average": self.mirror_average if mirror_average is None else bool(mirror_average),
                     "shift_average": self.shift_average if shift_average is None
                     else check_shift(shift_average, "shift_average")}
        if distance is not None:
            inference["distance"] = list(check_distance(distance))
        if ray_share is not None:
            pan, tilt = check_ray_share({"pan": ray_share[0], "tilt": ray_share[1]})
            inference["ray_share"] = {"pan": pan, "tilt": tilt}
        return PoseModel(self.net, {**self.metadata, "inference": inference})

    def predict(self, patterns: np.ndarray, batch_size: int = 8192) -> np.ndarray:
        """Head pose of each pattern.

        Parameters
        ----------
        patterns : (N, C, 32, 24) or (C, 32, 24) float array
            As :meth:`PatternDataset.arrays` gives them, with the model's channels.
        batch_size : int
            Net inputs per forward pass (bounds the memory); a test-time average
            counts each of its variants.

        Returns
        -------
        (N, 3) float64
            Pan, tilt, roll in degrees (one row for a single pattern).
        """
        x = torch.from_numpy(np.ascontiguousarray(check_patterns(patterns, self.inputs)))
        batch_size = max(1, batch_size // getattr(self.inference_net, "variants", 1))
        with torch.inference_mode():
            out = [self.inference_net(x[i:i + batch_size].to(self.dtype)) for i in range(0, len(x), batch_size)]
        return torch.cat(out).double().numpy() if out else np.zeros((0, len(ANGLES)))


    @property
    def onnx_tolerance_deg(self) -> float:
        """Largest accepted onnxruntime-PyTorch difference for this model's graph."""
        return TOLERANCE_DEG if self.dtype == torch.float64 else TOLERANCE_FLOAT32_DEG

    def onnx_predictor(self, threads: int = 1, n_check: int = 64, seed: int = 0
                       ) -> Callable[[np.ndarray], np.ndarray]:
        """The model as an onnxruntime session, checked against :meth:`predict`.

        Parameters
        ----------
        threads : int
            onnxruntime intra-op threads.
        n_check : int
            Random patterns (seeded by ``seed``) compared with PyTorch's
            predictions before the session is handed out.

        Returns
        -------
        callable
            ``patterns (N, C, 32, 24) -> (N, 3)`` degrees, like :meth:`predict`.

        Raises
        ------
        OnnxMismatchError
            The graph's angles differ from PyTorch's by more than :attr:`onnx_tolerance_deg`.

        Notes
        -----
        Predictors are kept per setting: exporting and checking the graph takes
        about 1.6 s, and a validation builds one estimator per dataset from the
        same model. The weights never change after construction, so a kept
        predictor stays right.
        """
        key = (threads, n_check, seed)
        if key not in self._onnx_predictors:
            self._onnx_predictors[key] = self._new_onnx_predictor(threads, n_check, seed)
        return self._onnx_predictors[key]

    def _new_onnx_predictor(self, threads: int, n_check: int, seed: int) -> Callable[[np.ndarray], np.ndarray]:
        import onnxruntime

        options = onnxruntime.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        session = onnxruntime.InferenceSession(onnx_graph(self), options, providers=["CPUExecutionProvider"])
        inputs = self.inputs

        def predict(patterns: np.ndarray) -> np.ndarray:
            x = check_patterns(patterns, inputs)
            return session.run([ONNX_OUTPUT], {ONNX_INPUT: x})[0].astype(np.float64)

        if n_check:
            difference = self.onnx_difference(predict, n_check, seed)
            if not difference <= self.onnx_tolerance_deg:
                raise OnnxMismatchError(f"onnxruntime and PyTorch predictions differ by up to {difference:.3g} deg "
                                        f"(tolerance {self.onnx_tolerance_deg} deg)")
        return predict

    def onnx_difference(self, predict: Callable[[np.ndarray], np.ndarray], n: int = 64, seed: int = 0) -> float:
        """Largest |angle difference| (deg) between ``predict`` and :meth:`predict` on random patterns."""
        rng = np.random.default_rng(seed)
        patterns = rng.random((n, len(self.channels), PATTERN_HEIGHT, PATTERN_WIDTH), dtype=np.float32)
        patterns[0] = 0.0  # an empty pattern: every sigmoid near its bias
        return float(np.max(np.abs(predict(patterns) - self.predict(patterns))))


class _Graph(torch.nn.Module):
    """float32 patterns in, float32 degrees out, computed in ``dtype`` (as :meth:`PoseModel.predict`)."""

    def __init__(self, net: torch.nn.Module, dtype: torch.dtype):
        super().__init__()
        self.net, self.dtype = net, dtype

    def forward(self, patterns: torch.Tensor) -> torch.Tensor:
        return self.net(patterns.to(self.dtype)).float()


def onnx_graph(model: PoseModel, opset: int = 17) -> bytes:
    """The model's networks (with its test-time averaging) as ONNX bytes with a dynamic batch axis."""
    net = _Graph(model.inference_net, model.dtype).eval()
    example = torch.zeros(2, len(model.channels), PATTERN_HEIGHT, PATTERN_WIDTH)
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        # The TorchScript exporter announces its own deprecation; it needs no onnxscript.
        warnings.simplefilter("ignore", category=DeprecationWarning)
        warnings.simplefilter("ignore", category=FutureWarning)
        # The test-time average's slices cannot all be folded into constants; harmless.
        warnings.filterwarnings("ignore", message="Constant folding", category=UserWarning)
        torch.onnx.export(net, (example,), buffer, dynamo=False, input_names=[ONNX_INPUT],
                          output_names=[ONNX_OUTPUT], opset_version=opset,
                          dynamic_axes={ONNX_INPUT: {0: "batch"}, ONNX_OUTPUT: {0: "batch"}})
    return buffer.getvalue()


def load_model(model_dir: str | os.PathLike) -> PoseModel:
    """Read a model folder written by :func:`save_model`, checking it.

    Raises
    ------
    FileNotFoundError
        The folder, ``model.json`` or the weights file is missing.
    ModelFormatError
        Unknown format or version, a weights file that does not match its recorded
        SHA-256, tensors of the wrong shape, or a pattern spec this package does
        not produce.
    """
    folder = Path(model_dir)
    metadata = read_metadata(folder)
    inputs = metadata["inputs"]
    try:
        channels = check_kind(inputs.get("kind") if isinstance(inputs, dict) else None)
    except ValueError as exc:
        raise ModelFormatError(f"{folder / METADATA_NAME}: {exc}") from None
    spec = (list(channels), PATTERN_HEIGHT, PATTERN_WIDTH)
    if (inputs.get("channels"), inputs.get("height"), inputs.get("width")) != spec:
        raise ModelFormatError(f"{folder}: model made for {inputs.get('channels')} patterns of "
                               f"{inputs.get('height')}x{inputs.get('width')}; this package makes {spec[0]} "
                               f"patterns of {PATTERN_HEIGHT}x{PATTERN_WIDTH}")
    recorded = metadata["weights"]
    if not isinstance(recorded, dict) or not isinstance(recorded.get("file"), str) or "sha256" not in recorded:
        raise ModelFormatError(f"{folder / METADATA_NAME}: the weights section needs a file name and its sha256")
    weights = folder / recorded["file"]
    if not weights.is_file():
        raise InputNotFoundError(f"{folder}: weights file {weights.name} is missing")
    if sha256_file(weights) != recorded["sha256"]:
        raise ModelFormatError(f"{weights} does not match the SHA-256 recorded in {METADATA_NAME}: "
                               "the file is corrupt or was replaced")
    inference = metadata.get("inference", {})
    try:
        if not isinstance(inference, dict) or not isinstance(inference.get("mirror_average", False), bool):
            raise ValueError("mirror_average must be true or false")
        check_shift(inference.get("shift_average", 0), "shift_average")
        check_ray_share(inference.get("ray_share", {}))
    except ValueError as exc:
        raise ModelFormatError(f"{folder / METADATA_NAME}: the inference section must be an object with a "
                               f"true/false mirror_average, a shift_average of 0 to {MAX_SHIFT} and ray_share "
                               f"shares within +-{MAX_RAY_SHARE}, got "
                               f"{inference!r} ({exc})") from None
    try:
        net = network_from_metadata(metadata)
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFormatError(f"{folder / METADATA_NAME}: bad network description ({exc})") from None
    tensors = load_file(weights)
    expected = {name: tuple(t.shape) for name, t in net.state_dict().items()}
    got = {name: tuple(t.shape) for name, t in tensors.items()}
    if got != expected:
        raise ModelFormatError(f"{weights}: tensors {got} do not match the network in {METADATA_NAME} "
                               f"(expected {expected})")
    net.load_state_dict(tensors)
    try:
        return PoseModel(net, metadata)
    except ValueError as exc:
        raise ModelFormatError(f"{folder}: {exc}") from None
