"""The validation gate: thresholds, the identity check, the report and the model's ``validation.json``.

::

    from stereohead.eval.gate import Thresholds, validate_model
    result = validate_model("models/dg", ["data/val-portrait", "data/val-robot"], "reports/dg")
    result.passed, result.failures, result.metrics["pan_mae"]
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Sequence

import numpy as np

from stereohead.data import storage
from stereohead.data.files import relative_names
from stereohead.errors import InputNotFoundError, UserError
from stereohead.eval.frames import GROUPS, FrameRecords, run_estimator_on, summarize_frames
from stereohead.model.folder import VALIDATION_NAME, read_metadata
from stereohead.model.validation import VALIDATION_FORMAT, VALIDATION_VERSION
from stereohead.pose import ANGLES

__all__ = ["Thresholds", "ValidationResult", "validate_model", "training_identities", "check_identities",
           "write_report"]


@dataclass(frozen=True)
class Thresholds:
    """What a model must reach on the validation data to pass.

    Attributes
    ----------
    max_pan_mae, max_tilt_mae : float
        Largest mean absolute error, degrees, over the frames with an answer.
    min_detection : float
        Smallest share of frames whose head was found (IoU >= 0.5 with the true head).
    """

    max_pan_mae: float = 12.0
    max_tilt_mae: float = 8.0
    min_detection: float = 0.90

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise UserError(f"threshold {f.name} must be a number >= 0, got {v!r}")
        if self.min_detection > 1:
            raise UserError(f"threshold min_detection is a share in [0, 1], got {self.min_detection}")

    @classmethod
    def from_toml(cls, path: str | os.PathLike, **overrides) -> "Thresholds":
        """Thresholds from a TOML file's ``[thresholds]`` table (or its top level); ``overrides`` win."""
        from stereohead.toml import tomllib

        path = Path(path)
        if not path.is_file():
            raise InputNotFoundError(f"no thresholds file {path}")
        try:
            data = tomllib.loads(path.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise UserError(f"{path} is not valid TOML ({exc})") from None
        table = data.get("thresholds", data)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise UserError(f"{path}: unknown threshold(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return cls(**{**table, **{k: v for k, v in overrides.items() if v is not None}})

    def failures(self, metrics: dict) -> list[str]:
        """One line per threshold that ``metrics`` misses (empty: passed)."""
        out = []
        for key, limit, worse in (("pan_mae", self.max_pan_mae, lambda v, t: v > t),
                                  ("tilt_mae", self.max_tilt_mae, lambda v, t: v > t),
                                  ("detection_rate", self.min_detection, lambda v, t: v < t)):
            value = metrics.get(key, math.nan)
            if not math.isfinite(value) or worse(value, limit):
                bound = "at most" if key.endswith("mae") else "at least"
                out.append(f"{key} {value:.3f} (needs {bound} {limit:g})")
        return out


@dataclass
class ValidationResult:
    """What :func:`validate_model` found."""

    passed: bool
    failures: list
    metrics: dict
    records: FrameRecords
    report_dir: Path
    record_path: Path | None


def training_identities(metadata: dict) -> set[int]:
    """Every identity a model was trained or model-selected on (ensemble members' too)."""
    training = metadata.get("training", {}) or {}
    ids = set(int(i) for i in training.get("train_identities", []) or [])
    validation = training.get("validation") or {}
    ids |= set(int(i) for i in validation.get("identities", []) or [])
    for member in training.get("members", []) or []:
        ids |= training_identities({"training": member})
    return ids


def dataset_identities(ds) -> set[int]:
    """The identities a rendered dataset draws from (its manifest's ``identities`` range)."""
    lo, hi = ds.manifest["settings"]["identities"]
    return set(range(int(lo), int(hi)))


def check_identities(metadata: dict, datasets: Sequence) -> None:
    """ValueError when a validation dataset's people overlap the model's training people."""
    known = training_identities(metadata)
    if not known:
        raise UserError("the model records no training identities, so validation on unseen people cannot be "
                         "checked; retrain it with this stereohead")
    for ds in datasets:
        overlap = sorted(known & dataset_identities(ds))
        if overlap:
            shown = ", ".join(map(str, overlap[:8])) + (" ..." if len(overlap) > 8 else "")
            raise UserError(f"{ds.path}: its identities overlap the model's training identities ({shown}); a "
                             "validation on known people proves nothing: render people the model never saw "
                             "(e.g. --identities 1000:1020)")


def _format_row(name: str, m: dict) -> str:
    return (f"| {name} | {m['n_frames']} | {m['detection_rate']:.1%} | {m['false_detection_rate']:.1%} | "
            + " | ".join(f"{m[a + '_mae']:.2f}" for a in ANGLES) + f" | {m['drr10']:.1%} | {m['drr20']:.1%} |")


def _markdown(model_dir, metrics: dict, thresholds: Thresholds, failures: list[str], datasets: list[str]) -> str:
    head = ("| | frames | detected | false | pan MAE | tilt MAE | roll MAE | pan < 10 deg | pan < 20 deg |\n"
            "|---|---|---|---|---|---|---|---|---|")
    lines = [f"# Validation of {model_dir}", "",
             f"**{'PASSED' if not failures else 'FAILED'}**" + ("" if not failures else ": " + "; ".join(failures)),
             "", f"Datasets: {', '.join(datasets)}. Thresholds: {asdict(thresholds)}.", "",
             "MAE in degrees over the frames with an answer; detected = head found (IoU >= 0.5); frames without "
             "an answer count as failures in the pan rates.", "", head, _format_row("all", metrics)]
    for g in GROUPS:
        lines += ["", f"## By {g}", "", head]
        lines += [_format_row(v, m) for v, m in metrics["groups"][g].items()]
    if "sequences" in metrics:
        s = metrics["sequences"]
        lines += ["", "## Sequences: Kalman filter on and off", "",
                  "| | frames answered | pan MAE | tilt MAE | roll MAE | pan jitter (deg/frame) |",
                  "|---|---|---|---|---|---|"]
        for name in ("kalman", "no_filter"):
            m = s[name]
            lines.append(f"| {name} | {m['n_answered']} of {m['n_frames']} | " +
                         " | ".join(f"{m[a + '_mae']:.2f}" for a in ANGLES) + f" | {m['jitter_pan']:.2f} |")
    sp = metrics["speed"]
    lines += ["", "## Speed", "", f"{sp['ms_per_frame']:.1f} ms a frame ({sp['frames_per_s']:.1f} frames/s); share: "
              + ", ".join(f"{k} {v:.0%}" for k, v in sp["share"].items()),
              "", "| dataset | ms a frame | frames/s |", "|---|---|---|"]
    lines += [f"| {k} | {v['ms_per_frame']:.1f} | {v['frames_per_s']:.1f} |"
              for k, v in metrics["speed_by_dataset"].items()]
    lines += ["", "Plots: `errors.png` (estimate against truth, MAE against true angle), `groups.png`."]
    return "\n".join(lines) + "\n"


def _plot_groups(metrics: dict, out_png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [g for g in GROUPS if g != "identity"]
    fig, axes = plt.subplots(1, len(shown), figsize=(4 * len(shown), 3.6), constrained_layout=True)
    for ax, g in zip(axes, shown):
        values = list(metrics["groups"][g])
        x = np.arange(len(values))
        for k, a in enumerate(("pan", "tilt")):
            ax.bar(x + (k - 0.5) * 0.38, [metrics["groups"][g][v][f"{a}_mae"] for v in values], 0.38, label=f"{a} MAE")
        ax.set_xticks(x, values, rotation=30, ha="right", fontsize=8)
        ax.set(title=f"by {g}", ylabel="deg")
        twin = ax.twinx()
        twin.plot(x, [metrics["groups"][g][v]["detection_rate"] for v in values], "k.-", label="detected")
        twin.set_ylim(0, 1.05)
    axes[0].legend(fontsize=8, loc="upper left")
    fig.savefig(out_png, dpi=90)
    plt.close(fig)


def write_report(rec: FrameRecords, metrics: dict, out_dir: str | os.PathLike, model_dir, thresholds: Thresholds,
                 failures: list[str]) -> Path:
    """``metrics.json``, ``report.md``, ``errors.png`` and ``groups.png`` in ``out_dir``."""
    from stereohead.eval.evaluate import plot_errors

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"model": str(model_dir), "datasets": rec.datasets, "thresholds": asdict(thresholds),
           "passed": not failures, "failures": failures, **metrics}
    storage.atomic_write(out / "metrics.json",
                         (json.dumps(doc, indent=1, default=storage.json_default) + "\n").encode(),
                         prefix=".metrics.")
    (out / "report.md").write_text(_markdown(model_dir, metrics, thresholds, failures, rec.datasets))
    answered = np.isfinite(rec.estimate).all(axis=1)
    if answered.any():
        plot_errors({"truth": rec.truth[answered], "predicted": rec.estimate[answered],
                     "errors": rec.estimate[answered] - rec.truth[answered]}, out / "errors.png",
                    title=f"full estimator, {model_dir}")
    _plot_groups(metrics, out / "groups.png")
    return out


def record_folder(model_folder: Path, report_dir: Path) -> Path:
    """Where a pass's record goes: the model's folder, unless it lies inside the installed package.

    The shipped model's record is the one its model card's reproduce commands made; a user's
    run (with other datasets or looser thresholds) must not overwrite it, so it goes next to
    that run's report.
    """
    import stereohead

    package = Path(stereohead.__file__).resolve().parent
    inside = Path(model_folder).resolve()
    return Path(report_dir) if inside == package or package in inside.parents else Path(model_folder)


def validate_model(model_dir: str | os.PathLike | None, datasets: Sequence[str | os.PathLike],
                   report_dir: str | os.PathLike, thresholds: Thresholds = Thresholds(), *,
                   method: str = "network", backend: str = "auto", write_record: bool = True,
                   progress: bool = True) -> ValidationResult:
    """Run the full estimator over rendered datasets, score it, and record a pass in the model folder.

    Parameters
    ----------
    model_dir : path or None
        Model folder (None: the recommended model).
    datasets : paths
        Rendered datasets of people the model never saw (checked: overlapping
        identities are refused).
    report_dir : path
        Where ``metrics.json``, ``report.md`` and the plots go.
    thresholds : Thresholds
    write_record : bool
        On a pass, write ``MODEL/validation.json`` (weights' and datasets'
        SHA-256, thresholds, results); for a model inside the installed package (the
        shipped one), ``report_dir/validation.json`` instead (:func:`record_folder`).
    """
    from stereohead.data.renders import open_dataset
    from stereohead.model.loading import load_model
    from stereohead.runtime.estimator import Estimator, resolve_model_dir

    folder = resolve_model_dir(model_dir)
    metadata = read_metadata(folder)
    if not datasets:
        raise UserError("no validation dataset given")
    opened = []
    for path in datasets:
        if not Path(path).exists():
            raise InputNotFoundError(f"no dataset folder {path}")
        ds = open_dataset(path)
        ds.require_full_frames("validation through the full estimator")
        if len(ds) == 0:
            raise UserError(f"{path} holds no complete shard yet")
        opened.append(ds)
    check_identities(metadata, opened)
    model = load_model(folder)
    rec = run_estimator_on(lambda rig: Estimator(rig, model, method=method, backend=backend), opened, progress)
    metrics = summarize_frames(rec)
    failures = thresholds.failures(metrics)
    out = write_report(rec, metrics, report_dir, folder, thresholds, failures)
    record_path = None
    if not failures and write_record:
        record = {"format": VALIDATION_FORMAT, "version": VALIDATION_VERSION, "passed": True,
                  "model_weights_sha256": metadata["weights"]["sha256"], "method": method,
                  "datasets": [{"path": name, "n": len(ds),
                                "manifest_sha256": storage.sha256_file(Path(ds.path) / storage.MANIFEST_NAME),
                                "scenario": ds.manifest["settings"].get("scenario"),
                                "identities": ds.manifest["settings"].get("identities"),
                                "rig": ds.rig.to_dict()}
                               for ds, name in zip(opened, relative_names([ds.path for ds in opened]))],
                  "thresholds": asdict(thresholds),
                  "results": {k: v for k, v in metrics.items() if not isinstance(v, dict)},
                  "sequences": metrics.get("sequences"), "speed": metrics["speed"],
                  "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                  "versions": storage.package_versions("stereohead", "opencv-python-headless", "onnxruntime", "torch")}
        record_path = record_folder(folder, out) / VALIDATION_NAME
        storage.atomic_write(record_path, (json.dumps(record, indent=1, default=storage.json_default) + "\n").encode(),
                             prefix=".validation.")
    return ValidationResult(not failures, failures, metrics, rec, out, record_path)
