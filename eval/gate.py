"""The validation gate: thresholds, the identity check, the report and the model's ``validation.json``.

A gate is one :class:`Thresholds` over all frames of the datasets, or one per
dataset (a mapping of dataset folder name to :class:`Thresholds`, as the default
suite's per-set thresholds file gives it, :func:`set_thresholds_from_toml`): then
a model passes when every named dataset meets its own, and the others (sequences)
are reported apart::

    from stereohead.eval.gate import Thresholds, validate_model
    result = validate_model("models/dg", ["data/val-portrait", "data/val-robot"], "reports/dg")
    result.passed, result.failures, result.metrics["pan_mae"]
    validate_model("models/dg", ["data/val-portrait", "data/val-robot"], "reports/dg",
                   {"val-portrait": Thresholds(max_pan_mae=4.0), "val-robot": Thresholds(max_pan_mae=6.0)})
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Mapping, Sequence, Union

import numpy as np

from stereohead.data import storage
from stereohead.data.files import relative_names
from stereohead.errors import InputNotFoundError, UserError
from stereohead.eval.frames import GROUPS, FrameRecords, run_estimator_on, summarize_frames
from stereohead.model.folder import VALIDATION_NAME, read_metadata
from stereohead.model.validation import VALIDATION_FORMAT, VALIDATION_VERSION
from stereohead.pose import ANGLES

__all__ = ["Thresholds", "Gate", "ValidationResult", "validate_model", "set_thresholds_from_toml", "set_failures",
           "gate_failures", "training_identities", "check_identities", "write_report"]


@dataclass(frozen=True)
class Thresholds:
    """What a model must reach on the validation data to pass.

    Attributes
    ----------
    max_pan_mae, max_tilt_mae : float
        Largest mean absolute error, degrees, over the frames with an answer.
    min_detection : float
        Smallest share of frames whose head was found (IoU >= 0.5 with the true head).
    max_false_detection : float
        Largest share of frames answered from a box that is not the head (the
        default, 1, sets no limit, as before this threshold existed).
    """

    max_pan_mae: float = 12.0
    max_tilt_mae: float = 8.0
    min_detection: float = 0.90
    max_false_detection: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise UserError(f"threshold {f.name} must be a number >= 0, got {v!r}")
        for name in ("min_detection", "max_false_detection"):
            if getattr(self, name) > 1:
                raise UserError(f"threshold {name} is a share in [0, 1], got {getattr(self, name)}")

    @classmethod
    def from_table(cls, table: object, where: str, **overrides) -> "Thresholds":
        """Thresholds from a TOML table (``where`` names it in errors); ``overrides`` that are not None win."""
        if not isinstance(table, dict):
            raise UserError(f"{where} must be a table of thresholds, got {table!r}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            raise UserError(f"{where}: unknown threshold(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        return cls(**{**table, **{k: v for k, v in overrides.items() if v is not None}})

    @classmethod
    def from_toml(cls, path: str | os.PathLike, **overrides) -> "Thresholds":
        """Thresholds from a TOML file's ``[thresholds]`` table (or its top level); ``overrides`` win."""
        data = _read_toml(path)
        return cls.from_table(data.get("thresholds", data), str(path), **overrides)

    def failures(self, metrics: dict) -> list[str]:
        """One line per threshold that ``metrics`` misses (empty: passed)."""
        out = []
        for key, limit, most in (("pan_mae", self.max_pan_mae, True), ("tilt_mae", self.max_tilt_mae, True),
                                 ("detection_rate", self.min_detection, False),
                                 ("false_detection_rate", self.max_false_detection, True)):
            value = metrics.get(key, math.nan)
            if not math.isfinite(value) or (value > limit if most else value < limit):
                out.append(f"{key} {value:.3f} (needs {'at most' if most else 'at least'} {limit:g})")
        return out


#: What a model must reach: one :class:`Thresholds` over all frames, or dataset name -> its own.
Gate = Union[Thresholds, Mapping[str, Thresholds]]


def _read_toml(path: str | os.PathLike) -> dict:
    from stereohead.toml import tomllib

    path = Path(path)
    if not path.is_file():
        raise InputNotFoundError(f"no thresholds file {path}")
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{path} is not valid TOML ({exc})") from None


def set_thresholds_from_toml(path: str | os.PathLike, names: Sequence[str] | None = None) -> dict[str, Thresholds]:
    """Per-set thresholds: a TOML file with one table of :class:`Thresholds` keys per dataset name.

    Parameters
    ----------
    path : path
        E.g. ``[portrait640-random]`` with ``max_pan_mae = 4.0`` and so on.
    names : sequence of str, optional
        The sets the file must name, no more and no fewer (a UserError naming the
        odd ones otherwise).
    """
    data = _read_toml(path)
    if names is not None:
        unknown = [k for k in data if k not in names]
        if unknown:
            raise UserError(f"{path}: unknown set(s) {', '.join(unknown)}; the suite's random-pose sets: "
                            f"{', '.join(names)}")
        missing = [k for k in names if k not in data]
        if missing:
            raise UserError(f"{path} gives no thresholds for {', '.join(missing)}")
    if not data:
        raise UserError(f"{path} names no set")
    return {name: Thresholds.from_table(table, f"{path} [{name}]") for name, table in data.items()}


def set_failures(metrics: dict, gate: Mapping[str, Thresholds]) -> dict[str, list[str]]:
    """Set name -> the thresholds of its own that it misses, on ``metrics``' by-dataset figures."""
    by_set = metrics["groups"]["dataset"]
    return {name: t.failures(by_set.get(name, {})) for name, t in gate.items()}


def gate_failures(metrics: dict, gate: Gate) -> list[str]:
    """One line per threshold missed (empty: passed); a per-set gate's lines start with the set's name."""
    if isinstance(gate, Thresholds):
        return gate.failures(metrics)
    return [f"{name}: {line}" for name, lines in set_failures(metrics, gate).items() for line in lines]


def _gate_doc(gate: Gate) -> dict:
    """The gate as JSON: the thresholds, or set name -> its thresholds."""
    return asdict(gate) if isinstance(gate, Thresholds) else {name: asdict(t) for name, t in gate.items()}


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


_HEAD = ("| | frames | detected | false | pan MAE | tilt MAE | roll MAE | pan < 10 deg | pan < 20 deg |\n"
         "|---|---|---|---|---|---|---|---|---|")


def _set_row(name: str, m: dict, t: Thresholds | None, failures: list[str] | None) -> str:
    """A row of the per-set table: the set's figures, its limits and whether it meets them (blank: not gated)."""
    cells = [name, str(m["n_frames"]), f"{m['detection_rate']:.1%}", f"{m['false_detection_rate']:.1%}"]
    cells += [f"{m[a + '_mae']:.2f}" for a in ANGLES]
    if t is None:
        cells += ["", "", "", ""]
    else:
        cells += [f"{t.max_pan_mae:g} / {t.max_tilt_mae:g}", f">= {t.min_detection:.0%}",
                  f"<= {t.max_false_detection:.0%}", "pass" if not failures else "**fail**"]
    return "| " + " | ".join(cells) + " |"


def _gate_table(metrics: dict, gate: Mapping[str, Thresholds]) -> list[str]:
    """The headline of a per-set gate: its sets one by one, then their frames pooled (not gated)."""
    by_set, failures = metrics["groups"]["dataset"], set_failures(metrics, gate)
    lines = ["## Random poses: the gate", "", "Each set must meet its own thresholds; the pooled row is not gated.",
             "", "| set | frames | detected | false | pan MAE | tilt MAE | roll MAE | needs pan / tilt MAE | "
             "needs detected | needs false | |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, t in gate.items():
        lines.append(_set_row(name, by_set[name], t, failures[name]))
    if "random_poses" in metrics:
        lines.append(_set_row("all random poses", metrics["random_poses"], None, None))
    return lines


def _group_tables(metrics: dict) -> list[str]:
    lines = []
    for g in GROUPS:
        lines += ["", f"## By {g}", "", _HEAD]
        lines += [_format_row(v, m) for v, m in metrics["groups"][g].items()]
    return lines


def _sequence_table(metrics: dict) -> list[str]:
    """The Kalman filter on and off over the frames of rendered sequences (none: no lines)."""
    if "sequences" not in metrics:
        return []
    lines = ["", "## Sequences: Kalman filter on and off", "",
             "| | frames answered | pan MAE | tilt MAE | roll MAE | pan jitter (deg/frame) |",
             "|---|---|---|---|---|---|"]
    for name in ("kalman", "no_filter"):
        m = metrics["sequences"][name]
        lines.append(f"| {name} | {m['n_answered']} of {m['n_frames']} | " +
                     " | ".join(f"{m[a + '_mae']:.2f}" for a in ANGLES) + f" | {m['jitter_pan']:.2f} |")
    return lines


def _markdown(model_dir, metrics: dict, gate: Gate, failures: list[str], datasets: list[str],
              suite: int | None = None) -> str:
    source = f"Validation suite v{suite}: " if suite is not None else "Datasets: "
    lines = [f"# Validation of {model_dir}", "",
             f"**{'PASSED' if not failures else 'FAILED'}**" + ("" if not failures else ": " + "; ".join(failures)),
             "", source + ", ".join(datasets) + "."]
    if isinstance(gate, Thresholds):
        lines += ["", f"Thresholds: {asdict(gate)}."]
    lines += ["", "MAE in degrees over the frames with an answer; detected = head found (IoU >= 0.5); false = a "
              "box that is not the head; frames without an answer count as failures in the pan rates.", ""]
    if isinstance(gate, Thresholds):
        lines += [_HEAD, _format_row("all", metrics)] + _group_tables(metrics) + _sequence_table(metrics)
    else:
        # the gate first, what it does not gate apart below it, then the pooled figures
        lines += _gate_table(metrics, gate)
        apart = {k: m for k, m in metrics["groups"]["dataset"].items() if k not in gate}
        if apart:
            lines += ["", "## Reported apart, not gated", "", _HEAD] + [_format_row(k, m) for k, m in apart.items()]
        lines += _sequence_table(metrics) + ["", "## All frames", "", _HEAD, _format_row("all", metrics)]
        lines += _group_tables(metrics)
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


def write_report(rec: FrameRecords, metrics: dict, out_dir: str | os.PathLike, model_dir, thresholds: Gate,
                 failures: list[str], *, suite: int | None = None) -> Path:
    """``metrics.json``, ``report.md``, ``errors.png`` and ``groups.png`` in ``out_dir``.

    ``thresholds`` is the gate (one :class:`Thresholds`, or set name -> its own:
    then ``metrics.json`` also holds ``sets``, each set's pass and failures);
    ``suite`` the default suite's version the datasets are, if they are.
    """
    from stereohead.eval.evaluate import plot_errors

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = {"model": str(model_dir), "suite": suite, "datasets": rec.datasets, "thresholds": _gate_doc(thresholds),
           "passed": not failures, "failures": failures, **metrics}
    if not isinstance(thresholds, Thresholds):
        doc["sets"] = {name: {"passed": not lines, "failures": lines}
                       for name, lines in set_failures(metrics, thresholds).items()}
    storage.atomic_write(out / "metrics.json",
                         (json.dumps(doc, indent=1, default=storage.json_default) + "\n").encode(),
                         prefix=".metrics.")
    (out / "report.md").write_text(_markdown(model_dir, metrics, thresholds, failures, rec.datasets, suite))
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


def _check_gate(gate: Gate, names: list[str]) -> None:
    """A per-set gate must name datasets that are there, and the datasets' folder names must tell them apart."""
    if isinstance(gate, Thresholds):
        return
    if not gate:
        raise UserError("a per-set gate needs the thresholds of at least one dataset")
    doubled = sorted({n for n in names if names.count(n) > 1})
    if doubled:
        raise UserError(f"datasets of the same folder name ({', '.join(doubled)}) cannot each have thresholds "
                        "of their own: give them folders of different names")
    absent = [name for name in gate if name not in names]
    if absent:
        raise UserError(f"the thresholds name {', '.join(absent)}, not among the datasets ({', '.join(names)})")


def _scalars(metrics: dict) -> dict:
    return {k: v for k, v in metrics.items() if not isinstance(v, dict)}


def validate_model(model_dir: str | os.PathLike | None, datasets: Sequence[str | os.PathLike],
                   report_dir: str | os.PathLike, thresholds: Gate = Thresholds(), *,
                   method: str = "network", backend: str = "auto", write_record: bool = True,
                   progress: bool = True, suite: int | None = None) -> ValidationResult:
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
    thresholds : Thresholds or mapping of str to Thresholds
        One gate over all frames, or dataset folder name -> that dataset's own
        (the model passes when each named dataset meets its own; the others are
        reported apart). The datasets are run once either way.
    write_record : bool
        On a pass, write ``MODEL/validation.json`` (weights' and datasets'
        SHA-256, thresholds, results overall and by dataset); for a model inside the
        installed package (the shipped one), ``report_dir/validation.json`` instead
        (:func:`record_folder`).
    suite : int, optional
        The default suite's version, when the datasets are that suite (recorded).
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
    _check_gate(thresholds, [Path(ds.path).name for ds in opened])
    check_identities(metadata, opened)
    model = load_model(folder)
    rec = run_estimator_on(lambda rig: Estimator(rig, model, method=method, backend=backend), opened, progress)
    metrics = summarize_frames(rec)
    failures = gate_failures(metrics, thresholds)
    out = write_report(rec, metrics, report_dir, folder, thresholds, failures, suite=suite)
    record_path = None
    if not failures and write_record:
        record = {"format": VALIDATION_FORMAT, "version": VALIDATION_VERSION, "passed": True,
                  "model_weights_sha256": metadata["weights"]["sha256"], "method": method, "suite": suite,
                  "datasets": [{"path": name, "n": len(ds),
                                "manifest_sha256": storage.sha256_file(Path(ds.path) / storage.MANIFEST_NAME),
                                "scenario": ds.manifest["settings"].get("scenario"),
                                "identities": ds.manifest["settings"].get("identities"),
                                "rig": ds.rig.to_dict()}
                               for ds, name in zip(opened, relative_names([ds.path for ds in opened]))],
                  "thresholds": _gate_doc(thresholds),
                  "results": _scalars(metrics),
                  "by_dataset": {k: _scalars(m) for k, m in metrics["groups"]["dataset"].items()},
                  "random_poses": metrics.get("random_poses"),
                  "sequences": metrics.get("sequences"), "speed": metrics["speed"],
                  "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                  "versions": storage.package_versions("stereohead", "opencv-python-headless", "onnxruntime", "torch")}
        record_path = record_folder(folder, out) / VALIDATION_NAME
        storage.atomic_write(record_path, (json.dumps(record, indent=1, default=storage.json_default) + "\n").encode(),
                             prefix=".validation.")
    return ValidationResult(not failures, failures, metrics, rec, out, record_path)
