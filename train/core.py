"""Training the pose networks on plain arrays: identity-wise split, loop, evaluation.

The loop is plain back-propagation on the mean squared (or, as an option,
absolute) error of the angles, one loss per net, summed (each net's gradient
comes from its own loss only). Everything random (initial weights, validation
identities, batch order) comes from generators seeded by ``config.seed``, and
torch runs on ``config.threads`` threads during training, so a seed gives the
same weights on every run.
"""

from __future__ import annotations

import copy
import os
import time
from contextlib import contextmanager
from typing import Iterator, Sequence

import numpy as np
import torch
from tqdm.auto import tqdm

from stereohead.data import storage
from stereohead.errors import UserError
from stereohead.frontend.pattern import PATTERN_HEIGHT, PATTERN_WIDTH
from stereohead.model.loading import PoseModel
from stereohead.model.metrics import angle_errors, summarize_errors
from stereohead.model.networks import PoseCNN, StackedMLP, check_patterns, describe_network
from stereohead.pose import ANGLES, MIRROR_SIGNS
from stereohead.train.checkpoint import load_checkpoint, save_checkpoint, training_fingerprint
from stereohead.train.config import MIN_INPUT_STD, TrainConfig

__all__ = ["split_identities", "train_pose_model", "evaluate", "mirrored", "shifted", "resolve_device"]


def resolve_device(name: str) -> torch.device:
    """The torch device for ``TrainConfig.device``: ``auto`` is CUDA when torch sees a GPU, else the CPU.

    Raises
    ------
    ValueError
        ``cuda`` asked for where torch sees no CUDA GPU (CPU-only build, no driver, no GPU).
    """
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        build = "this torch build has no CUDA" if torch.version.cuda is None else "no CUDA GPU answers"
        raise UserError(f"device cuda was asked for but torch cannot use a GPU here ({build}); "
                         "use --device cpu or --device auto")
    if name not in ("cpu", "cuda"):
        raise UserError(f"unknown device {name!r}; choose one of auto, cpu, cuda")
    return torch.device(name)


def split_identities(identities: np.ndarray, val: float | Sequence[int],
                     seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Split identity ids into training and validation ids, whole identities only.

    Parameters
    ----------
    identities : (N,) int array
        Identity of each sample (repeats allowed).
    val : float or sequence of int
        Share of the distinct identities to hold out (rounded, at least one when
        > 0), drawn with ``seed``; or the explicit validation ids.
    seed : int

    Returns
    -------
    train_ids, val_ids : sorted int64 arrays, disjoint, together all distinct ids.
    """
    ids = np.unique(np.asarray(identities, dtype=np.int64))
    if isinstance(val, (int, float)) and not isinstance(val, bool):
        if not 0 <= val < 1:
            raise UserError(f"validation share must be in [0, 1), got {val}")
        n_val = 0 if val == 0 else max(1, int(round(val * len(ids))))
        chosen = np.random.default_rng([seed, 0x5A11]).permutation(ids)[:n_val]
    else:
        chosen = np.unique(np.asarray(list(val), dtype=np.int64))
        unknown = np.setdiff1d(chosen, ids)
        if unknown.size:
            raise UserError(f"validation identities {unknown.tolist()} are not in the data "
                             f"(ids {ids.min()}..{ids.max()})")
    val_ids = np.sort(chosen)
    train_ids = np.setdiff1d(ids, val_ids)
    if train_ids.size == 0:
        raise UserError(f"no training identity left: all {len(ids)} identities are held out for validation")
    return train_ids, val_ids


def _errors(predicted: np.ndarray, poses: np.ndarray) -> dict:
    summary = summarize_errors(angle_errors(predicted, poses))
    return {"n": summary["n"],
            "mae": {a: summary[f"{a}_mae"] for a in ANGLES},
            "rmse": {a: summary[f"{a}_rmse"] for a in ANGLES}}


def evaluate(model: PoseModel, patterns: np.ndarray, poses: np.ndarray) -> dict:
    """Mean absolute and root-mean-square error per angle, degrees.

    Parameters
    ----------
    model : PoseModel
    patterns : (N, C, 32, 24) float array
    poses : (N, 3) array
        True pan, tilt, roll in degrees.

    Returns
    -------
    dict
        ``{"n": N, "mae": {"pan": .., "tilt": .., "roll": ..}, "rmse": {...}}``.
    """
    poses = np.asarray(poses, np.float64)
    predicted = model.predict(patterns)
    if poses.shape != predicted.shape:
        raise ValueError(f"poses must be ({len(predicted)}, 3) pan, tilt, roll, got shape {poses.shape}")
    if len(poses) == 0:
        raise ValueError("cannot evaluate on zero patterns")
    return _errors(predicted, poses)


@contextmanager
def _torch_threads(n: int) -> Iterator[None]:
    """Run with ``n`` torch threads, restoring the caller's setting afterwards."""
    previous = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(previous)


def _input_statistics(x: torch.Tensor, standardize: bool) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Per-input mean and floored standard deviation of the training patterns (None, None: off)."""
    if not standardize:
        return None, None
    total, squares = np.zeros(x.shape[1]), np.zeros(x.shape[1])
    for start in range(0, len(x), 8192):  # float64 sums without a float64 copy of all patterns
        chunk = x[start:start + 8192].double()
        total += chunk.sum(0).numpy()
        squares += (chunk * chunk).sum(0).numpy()
    mean = total / len(x)
    return mean, np.maximum(np.sqrt(np.maximum(squares / len(x) - mean ** 2, 0.0)), MIN_INPUT_STD)


def _optimizer(net: StackedMLP, config: TrainConfig) -> tuple[torch.optim.Optimizer, object]:
    if config.optimizer == "sgd":
        opt = torch.optim.SGD(net.parameters(), lr=config.lr, momentum=config.momentum,
                              weight_decay=config.weight_decay)
    else:
        opt = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    if config.schedule == "cosine":
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=config.epochs)
    elif config.schedule == "step":
        schedule = torch.optim.lr_scheduler.StepLR(opt, step_size=config.step_size or max(1, config.epochs // 3),
                                                   gamma=config.step_gamma)
    else:
        schedule = None
    return opt, schedule


def shifted(x: torch.Tensor, shift: int, generator: torch.Generator) -> torch.Tensor:
    """Flattened patterns each moved by random whole pattern pixels in [-shift, shift] per axis.

    The vacated border is background (0); ``x`` is (N, C * 32 * 24).
    """
    n = len(x)
    images = x.reshape(n, -1, PATTERN_HEIGHT, PATTERN_WIDTH)
    padded = torch.nn.functional.pad(images, (shift, shift, shift, shift))
    dy, dx = torch.randint(0, 2 * shift + 1, (2, n), generator=generator)
    rows = (dy[:, None] + torch.arange(PATTERN_HEIGHT))[:, :, None]       # (N, 32, 1)
    cols = (dx[:, None] + torch.arange(PATTERN_WIDTH))[:, None, :]        # (N, 1, 24)
    moved = padded[torch.arange(n)[:, None, None], :, rows, cols]         # (N, 32, 24, C)
    return moved.permute(0, 3, 1, 2).reshape(n, -1)


def _run_epoch(net: StackedMLP | PoseCNN, opt: torch.optim.Optimizer, x: torch.Tensor, targets: torch.Tensor,
               batch_size: int, generator: torch.Generator, shift: int = 0, loss_name: str = "mse",
               loss_units: str = "normalised") -> float:
    """One pass of back-propagation over the shuffled training set; the mean loss."""
    span = net.angle_span.detach()
    scale = span / span.mean() if loss_units == "degrees" else torch.ones_like(span)
    net.train()
    order = torch.randperm(len(x), generator=generator)
    total = 0.0
    for start in range(0, len(order), batch_size):
        batch = order[start:start + batch_size]
        inputs = shifted(x[batch], shift, generator) if shift else x[batch]
        # One loss per output unit, summed: each net's gradient comes from its own loss only.
        error = (net.normalized(inputs) - targets[batch]) * scale
        loss = (error.abs() if loss_name == "l1" else error ** 2).mean(dim=0).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        total += loss.item() * len(batch)
    net.eval()
    return total / len(order)


def _validation_mae(net: StackedMLP, x: torch.Tensor, poses: np.ndarray) -> tuple[dict, np.ndarray]:
    """Validation MAE per angle (deg) and each net's monitored MAE (its angle's; the mean for a joint net)."""
    with torch.no_grad():
        predicted = torch.cat([net(x[i:i + 8192]) for i in range(0, len(x), 8192)]).double().cpu().numpy()
    mae = _errors(predicted, poses)["mae"]
    per_output = np.array([mae[a] for a in ANGLES])
    return mae, per_output.reshape(net.groups, net.outputs_per_group).mean(axis=1)


def _copy_net(src: StackedMLP | PoseCNN, dst: StackedMLP | PoseCNN, g: int) -> None:
    """Copy net ``g``'s weights (only) from ``src`` to ``dst``."""
    if src.groups == 1:  # the one net: everything, batch-norm statistics included
        dst.load_state_dict(src.state_dict())
        return
    with torch.no_grad():
        src_params, dst_params = dict(src.named_parameters()), dict(dst.named_parameters())
        for name, index in src.group_slices(g).items():
            dst_params[name][index] = src_params[name][index]


def mirrored(patterns: np.ndarray, targets: np.ndarray, ranges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Patterns plus their left-right mirror images, with normalised targets of pan and roll negated.

    ``targets`` are the angles normalised over ``ranges`` ((3, 2) rows of low, high);
    the mirrored targets are the normalised values of ``(-pan, tilt, -roll)``.
    """
    lo, hi = ranges[:, 0], ranges[:, 1]
    angles = lo + targets * (hi - lo)
    flipped = angles * MIRROR_SIGNS
    return (np.concatenate([patterns, np.ascontiguousarray(patterns[..., ::-1])]),
            np.concatenate([targets, (flipped - lo) / (hi - lo)]))


def train_pose_model(patterns: np.ndarray, poses: np.ndarray, identities: np.ndarray,
                     config: TrainConfig = TrainConfig(), *, sources: list[dict] | None = None,
                     progress: bool = False, checkpoint: str | os.PathLike | None = None) -> PoseModel:
    """Train the pan, tilt and roll networks.

    Parameters
    ----------
    patterns : (N, C, 32, 24) float array
        Patterns of kind ``config.inputs`` in [0, 1] (detected heads only).
    poses : (N, 3) array
        Pan, tilt, roll in degrees.
    identities : (N,) int array
        Identity of each pattern; the validation split holds out whole identities.
    config : TrainConfig
    sources : list of dict, optional
        Provenance of the data (path, manifest SHA-256, patterns used), stored in
        the metadata as given.
    progress : bool
        tqdm bar over the epochs with the training loss and validation MAE.
    checkpoint : path, optional
        File that holds the loop's state after every epoch
        (:mod:`~stereohead.train.checkpoint`): where it holds one of this training (the same
        config and data), the training goes on from it and ends with the weights an
        uninterrupted run gives; one of another training is a UserError. Left in place at the
        end (the caller removes it once the model is saved).

    Returns
    -------
    PoseModel
        ``metadata["training"]`` holds the config, split, history (loss, learning
        rate and validation MAE per epoch), epochs run, best epochs, validation
        figures and seconds.
    """
    t0 = time.perf_counter()
    patterns = check_patterns(patterns, config.inputs)
    poses = np.asarray(poses, np.float64)
    identities = np.asarray(identities)
    if poses.shape != (len(patterns), 3) or identities.shape != (len(patterns),):
        raise ValueError(f"need poses ({len(patterns)}, 3) and identities ({len(patterns)},) for "
                         f"{len(patterns)} patterns, got {poses.shape} and {identities.shape}")
    if len(patterns) == 0:
        raise UserError("no patterns to train on")
    if not np.isfinite(poses).all():
        raise ValueError("poses contain NaN or infinite values")
    train_ids, val_ids = split_identities(identities, config.val_identities, config.seed)
    is_val = np.isin(identities, val_ids)
    ranges = config.ranges.as_array()
    targets = (poses - ranges[:, 0]) / (ranges[:, 1] - ranges[:, 0])
    clipped = int(np.sum((targets < 0) | (targets > 1)))
    x_train, t_train = patterns[~is_val], targets[~is_val]
    if config.mirror:
        x_train, t_train = mirrored(x_train, t_train, ranges)
    x_train = torch.from_numpy(x_train.reshape(len(x_train), -1))
    t_train = torch.from_numpy(np.clip(t_train, 0, 1).astype(np.float32))
    x_val = torch.from_numpy(patterns[is_val].reshape(int(np.sum(is_val)), int(np.prod(patterns.shape[1:]))))
    pose_val = poses[is_val]

    device = resolve_device(config.device)  # before any work: a refused device costs nothing
    generator = torch.Generator().manual_seed(config.seed)  # on the CPU: the same draws on every device
    groups, outputs = (1, 3) if config.joint else (3, 1)
    with _torch_threads(config.threads):
        mean, std = _input_statistics(x_train, config.standardize)
        if config.network == "cnn":
            net = PoseCNN(patterns.shape[1], config.hidden, ranges, generator=generator,
                          input_mean=mean, input_std=std, widths=config.conv_widths)
        else:
            net = StackedMLP(x_train.shape[1], config.hidden, groups, outputs, ranges, generator=generator,
                             input_mean=mean, input_std=std)
        # Weights are drawn on the CPU, then moved: a seed gives the same start on every device.
        # A convolution net trains in the channels-last layout, which oneDNN's kernels run faster;
        # it goes back to the plain layout when trained.
        net = net.to(device, memory_format=torch.channels_last) if config.network == "cnn" else net.to(device)
        x_train, t_train, x_val = x_train.to(device), t_train.to(device), x_val.to(device)
        opt, schedule = _optimizer(net, config)
        best, best_mae, best_epoch = copy.deepcopy(net), np.full(groups, np.inf), np.zeros(groups, dtype=int)
        history, spent = [], 0.0
        fingerprint = (training_fingerprint(config.to_dict(), patterns, poses, identities)
                       if checkpoint is not None else None)
        state = load_checkpoint(checkpoint, fingerprint) if checkpoint is not None else None
        if state is not None:
            net.load_state_dict(state["net"])
            best.load_state_dict(state["best"])
            opt.load_state_dict(state["optimizer"])
            if schedule is not None:
                schedule.load_state_dict(state["schedule"])
            generator.set_state(state["generator"])
            best_mae, best_epoch = np.array(state["best_mae"]), np.array(state["best_epoch"], dtype=int)
            history, spent = list(state["history"]), float(state["seconds"])
        t_resumed = time.perf_counter()
        bar = tqdm(range(len(history), config.epochs), desc="train", unit="epoch", disable=not progress,
                   dynamic_ncols=True, initial=len(history), total=config.epochs)
        stopped = bool(history) and _stops_early(config, len(history), best_epoch)
        for epoch in ([] if stopped else bar):
            row = {"epoch": epoch + 1, "lr": opt.param_groups[0]["lr"],
                   "train_loss": _run_epoch(net, opt, x_train, t_train, config.batch_size, generator,
                                             config.shift, config.loss, config.loss_units)}
            if schedule is not None:
                schedule.step()
            postfix = f"loss {row['train_loss']:.4f}"
            if len(x_val):
                row["val_mae"], monitored = _validation_mae(net, x_val, pose_val)
                for g in np.flatnonzero(monitored < best_mae):
                    best_mae[g], best_epoch[g] = monitored[g], epoch + 1
                    _copy_net(net, best, g)
                postfix += " val MAE " + " ".join(f"{a} {v:.2f}" for a, v in row["val_mae"].items())
            bar.set_postfix_str(postfix)
            history.append(row)
            if checkpoint is not None:
                save_checkpoint(checkpoint, fingerprint, {
                    "net": net.state_dict(), "best": best.state_dict(), "optimizer": opt.state_dict(),
                    "schedule": schedule.state_dict() if schedule is not None else None,
                    "generator": generator.get_state(), "best_mae": best_mae.tolist(),
                    "best_epoch": best_epoch.tolist(), "history": history,
                    "seconds": spent + time.perf_counter() - t_resumed})
            if _stops_early(config, epoch + 1, best_epoch):
                break
        bar.close()
    # the model is used and saved on the CPU, in the plain layout
    net, best = (m.cpu().to(memory_format=torch.contiguous_format) for m in (net, best))
    metadata = describe_network(net, config.inputs)
    metadata["inference"] = {"mirror_average": config.mirror_average, "shift_average": config.shift_average}
    metadata["training"] = {
        "config": config.to_dict(), "seed": config.seed, "data": list(sources or []),
        "device": str(device), "n_train": int(len(x_train)), "n_val": int(len(x_val)),
        "train_identities": train_ids.tolist(),
        "validation": None, "targets_clipped": clipped, "epochs_run": len(history),
        "best_epoch": (dict(zip(["all"] if config.joint else ANGLES, best_epoch.tolist()))
                       if config.early_stopping else None),
        "history": history,
    }
    metadata["versions"] = {**storage.package_versions("safetensors"), "torch": torch.__version__}
    model = PoseModel(best if config.early_stopping else net, metadata)
    if len(x_val):
        metadata["training"]["validation"] = {"identities": val_ids.tolist(),
                                              **evaluate(model, patterns[is_val], pose_val)}
    metadata["training"]["seconds"] = round(spent + time.perf_counter() - t0, 3)
    return model


def _stops_early(config: TrainConfig, epochs_run: int, best_epoch: np.ndarray) -> bool:
    """Whether early stopping ends the training after ``epochs_run`` epochs."""
    return bool(config.early_stopping) and bool(np.all(epochs_run - best_epoch >= config.early_stopping))
