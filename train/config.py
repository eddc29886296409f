"""Hyper-parameters of the pose-network training (no torch import: the CLI reads the defaults)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from stereohead.errors import UserError
from stereohead.frontend.pattern import check_kind
from stereohead.model.folder import CNN_WIDTHS, MAX_SHIFT, NETWORKS, check_shift
from stereohead.pose import ANGLES
from stereohead.scenes.poses import PoseRanges

__all__ = ["TrainConfig", "RECIPES", "train_config_from",
           "DEVICES", "OPTIMIZERS", "SCHEDULES", "NETWORKS", "LOSSES", "LOSS_UNITS", "CNN_WIDTHS",
           "MAX_SHIFT", "MIN_INPUT_STD", "check_shift"]

OPTIMIZERS = ("sgd", "adam")
#: Where the nets train: the CPU, an NVIDIA GPU through CUDA, or the GPU when torch sees one.
DEVICES = ("auto", "cpu", "cuda")
SCHEDULES = ("none", "cosine", "step")
#: Per-output training losses on the normalised angles: squared error (the paper's
#: back-propagation) or absolute error (what the reported MAE measures).
LOSSES = ("mse", "l1")
#: What an output's error is measured in before the loss (see TrainConfig.loss_units).
LOSS_UNITS = ("normalised", "degrees")
#: Floor of the input standard deviations: pixels that are (nearly) always background
#: are not blown up into noise.
MIN_INPUT_STD = 0.05


#: Named training recipes, as TrainConfig fields on top of its defaults. ``paper``: the first
#: paper's perceptrons (one per angle, 80 hidden units, plain back-propagation; the defaults).
#: ``recommended``: the CNN recipe the recommended model was trained with (docs/training.md).
RECIPES = {
    "paper": {"network": "mlp", "hidden": 80},
    "recommended": {"network": "cnn", "hidden": 256, "optimizer": "adam", "lr": 0.002, "epochs": 60,
                    "schedule": "cosine", "loss": "l1", "loss_units": "degrees", "shift": 2, "mirror": True,
                    "mirror_average": True, "shift_average": 1},
}


@dataclass(frozen=True)
class TrainConfig:
    """Hyper-parameters of :func:`train_pose_model` (all recorded in ``model.json``).

    The defaults are the paper's set-up (three one-output nets, 80 hidden units,
    plain back-propagation with momentum) with an epoch count, batch size and
    learning rate picked so that 50,000 depth+gray patterns train in about a
    minute on two cores and converge (see ``benchmarks/train_speed.py``).

    Attributes
    ----------
    inputs : {"gray", "depth", "depth+gray"}
        Pattern kind (768 or 1536 input units).
    hidden : int
        Hidden units per net (the paper used 60 to 80).
    network : {"mlp", "cnn"}
        ``mlp``: the paper's three-layer perceptrons. ``cnn``: the small
        convolutional net of :class:`~stereohead.train.ensemble.PoseCNN` to compare
        against, always one joint net (``joint`` is set); ``hidden`` is then the
        width of its fully connected layer.
    conv_widths : tuple of 3 int
        Channels of the CNN's three convolution blocks (``network="cnn"`` only).
    joint : bool
        One net with three outputs instead of one net per angle.
    epochs, batch_size : int
    optimizer : {"sgd", "adam"}
        SGD with ``momentum`` is standard back-propagation; Adam ignores ``momentum``.
    lr, momentum, weight_decay : float
    loss : {"mse", "l1"}
        Each output's loss on its normalised angle, averaged over the batch and
        summed over the outputs: the squared error (standard back-propagation) or
        the absolute error, which trains for the mean absolute error reported and
        gives less pull to the few patterns whose pose the pattern cannot tell.
    loss_units : {"normalised", "degrees"}
        What each output's error is measured in: its normalised angle (a unit is
        the angle's whole range), or degrees, divided by the mean range of the
        three angles so that a learning rate means about the same. With degrees
        every degree of every angle counts alike, so a joint net does not spend
        its units on roll's narrow range at the cost of pan's wide one; for
        per-angle nets it only scales each net's loss.
    schedule : {"none", "cosine", "step"}
        Learning rate per epoch: constant, cosine decay to 0 over ``epochs``, or
        times ``step_gamma`` every ``step_size`` epochs (default ``epochs // 3``).
    early_stopping : int or None
        Patience in epochs: each net keeps its weights of its best validation
        epoch and training stops once no net has improved for this many epochs.
    val_identities : float or tuple of int
        Share of the identities held out for validation (whole identities, drawn
        with the seed), or the explicit identity ids; 0 or () trains on all.
    seed : int
    threads : int
        torch threads while training (results are reproducible for a fixed count).
    device : {"auto", "cpu", "cuda"}
        Where to train: ``cuda`` (refused when torch sees no CUDA GPU), ``cpu``, or
        ``auto``, the GPU when there is one. The trained model is returned on the
        CPU either way; on a GPU the weights agree with the CPU's within float
        tolerance, not bit for bit (the CUDA path has not been run in this project).
    ranges : PoseRanges
        Angle ranges mapped to the sigmoid's [0, 1]; poses outside are clipped.
    mirror : bool
        Also train on every training pattern mirrored left-right, labelled with
        pan and roll negated (a mirrored head at pan p, tilt t, roll r is a head at
        -p, t, -r). Doubles the training set for free; validation patterns are not
        mirrored.
    mirror_average : bool
        The model predicts with the mirror average: the angles of each pattern
        and, pan and roll negated, of its mirror image, averaged
        (:class:`~stereohead.train.ensemble.TestTimeAverage`). Exactly left-right
        symmetric predictions for twice the inference cost; recorded in
        ``model.json`` and built into the ONNX graph. Best with ``mirror``, which
        teaches the net both halves.
    shift_average : int
        The model also averages its angles over the pattern moved by every whole
        number of pattern pixels in [-shift_average, shift_average] along each
        axis ((2 n + 1)**2 forward passes, twice that with ``mirror_average``).
        Best with a ``shift`` augmentation at least as large. 0 (default) is off.
    shift : int
        Augmentation: each training pattern, in every epoch, is moved by a random
        whole number of pattern pixels in [-shift, shift] along each axis (the
        empty border is background), drawn with the seed. Teaches the nets that
        a detector's box is not exact; 0 (default) is off.
    standardize : bool
        Standardise each input unit with the training patterns' mean and standard
        deviation (floored at :data:`MIN_INPUT_STD`), stored in the model. Plain
        [0, 1] inputs (False, the paper's) train several times slower: most
        pixels are positive and correlated, which back-propagation handles badly.
    """

    inputs: str = "depth+gray"
    network: str = "mlp"
    hidden: int = 80
    conv_widths: tuple[int, ...] = CNN_WIDTHS
    joint: bool = False
    epochs: int = 30
    batch_size: int = 64
    optimizer: str = "sgd"
    lr: float = 0.1
    loss: str = "mse"
    loss_units: str = "normalised"
    momentum: float = 0.9
    weight_decay: float = 0.0
    schedule: str = "none"
    step_size: int | None = None
    step_gamma: float = 0.1
    early_stopping: int | None = None
    val_identities: float | tuple[int, ...] = 0.2
    seed: int = 0
    threads: int = 1
    device: str = "auto"
    ranges: PoseRanges = field(default_factory=PoseRanges)
    mirror: bool = False
    mirror_average: bool = False
    shift_average: int = 0
    shift: int = 0
    standardize: bool = True

    def __post_init__(self) -> None:
        check_kind(self.inputs)
        if self.network not in NETWORKS:
            raise UserError(f"unknown network {self.network!r}; choose one of {', '.join(NETWORKS)}")
        if self.network == "cnn":
            object.__setattr__(self, "joint", True)
        widths = tuple(self.conv_widths)
        if len(widths) != 3 or not all(isinstance(w, int) and not isinstance(w, bool) and w > 0 for w in widths):
            raise UserError(f"TrainConfig.conv_widths must be three positive whole numbers, got {self.conv_widths!r}")
        object.__setattr__(self, "conv_widths", widths)
        check_shift(self.shift, "TrainConfig.shift")
        check_shift(self.shift_average, "TrainConfig.shift_average")
        positive = {"hidden": self.hidden, "epochs": self.epochs, "batch_size": self.batch_size,
                    "threads": self.threads, "lr": self.lr}
        for name, value in positive.items():
            if not value > 0:
                raise UserError(f"TrainConfig.{name} must be > 0, got {value}")
        if self.device not in DEVICES:
            raise UserError(f"unknown device {self.device!r}; choose one of {', '.join(DEVICES)}")
        if self.optimizer not in OPTIMIZERS:
            raise UserError(f"unknown optimizer {self.optimizer!r}; choose one of {', '.join(OPTIMIZERS)}")
        if self.loss not in LOSSES:
            raise UserError(f"unknown loss {self.loss!r}; choose one of {', '.join(LOSSES)}")
        if self.loss_units not in LOSS_UNITS:
            raise UserError(f"unknown loss units {self.loss_units!r}; choose one of {', '.join(LOSS_UNITS)}")
        if self.schedule not in SCHEDULES:
            raise UserError(f"unknown schedule {self.schedule!r}; choose one of {', '.join(SCHEDULES)}")
        if not 0 <= self.momentum < 1 or self.weight_decay < 0:
            raise UserError(f"need 0 <= momentum < 1 and weight_decay >= 0, got {self.momentum}, {self.weight_decay}")
        if self.step_size is not None and self.step_size < 1:
            raise UserError(f"TrainConfig.step_size must be >= 1, got {self.step_size}")
        if self.early_stopping is not None and self.early_stopping < 1:
            raise UserError(f"TrainConfig.early_stopping (patience) must be >= 1, got {self.early_stopping}")
        if isinstance(self.val_identities, (int, float)) and not isinstance(self.val_identities, bool):
            if not 0 <= self.val_identities < 1:
                raise UserError(f"val_identities share must be in [0, 1), got {self.val_identities}")
        else:
            object.__setattr__(self, "val_identities", tuple(int(i) for i in self.val_identities))
        if self.early_stopping is not None and not self.val_identities:
            raise UserError("early stopping needs a validation split (val_identities is empty)")

    def to_dict(self) -> dict:
        """JSON-able form (ranges as ``{angle: [low, high]}``)."""
        out = asdict(self)
        out["ranges"] = {a: list(r) for a, r in zip(ANGLES, self.ranges.as_array().tolist())}
        out["val_identities"] = (list(self.val_identities) if isinstance(self.val_identities, tuple)
                                 else self.val_identities)
        return out


def train_config_from(options: dict, inputs: str) -> TrainConfig:
    """A :class:`~stereohead.train.config.TrainConfig` from ``stereohead train`` settings (dashes or underscores).

    ``recipe`` names a :data:`~stereohead.train.config.RECIPES` entry that the other settings
    change; ``pan``, ``tilt`` and ``roll`` take ``"LO:HI"`` or ``[lo, hi]``; everything else
    is a TrainConfig field of the same name.
    """
    known = {f.name for f in fields(TrainConfig)} - {"inputs", "ranges"}
    values, ranges = {}, {}
    options = dict(options)
    if "recipe" in options:
        name = options.pop("recipe")
        if name not in RECIPES:
            raise UserError(f"unknown recipe {name!r}; choose one of {', '.join(RECIPES)}")
        options = {**RECIPES[name], **options}
    for key, value in options.items():
        name = key.replace("-", "_")
        if name in ("pan", "tilt", "roll"):
            ranges[name] = tuple(float(v) for v in (value.split(":") if isinstance(value, str) else value))
        elif name in known:
            values[name] = tuple(value) if isinstance(value, list) else value
        else:
            raise UserError(f"unknown training setting {key!r}; known: {', '.join(sorted(known | set(ranges)))}, "
                             "pan, tilt, roll")
    try:
        return TrainConfig(inputs=inputs, ranges=PoseRanges(**ranges), **values)
    except TypeError as exc:
        raise UserError(f"training settings: {exc}") from None
