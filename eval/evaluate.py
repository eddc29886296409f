"""Validate a trained pose model on held-out pattern datasets (e.g. the paper's "new user" test)."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from stereohead.model.metrics import angle_errors, error_table
from stereohead.pose import ANGLES

GROUPS = ("lighting", "lux", "scenario")
LABELS = (*GROUPS, "identity")


def evaluate_patterns(model, pattern_dirs: Sequence[str | os.PathLike]) -> dict:
    """Predict the poses of the detected patterns of ``pattern_dirs`` and score them.

    Parameters
    ----------
    model : PoseModel
        From :func:`stereohead.load_model`; its input kind selects the channels read.
    pattern_dirs : sequence of path-like
        Pattern datasets (:func:`stereohead.open_patterns`). Only patterns
        where a head was found are scored, as the estimator would; the share found
        is reported.

    Returns
    -------
    dict
        ``predicted``, ``truth``, ``errors`` ((N, 3) degrees), ``labels`` (lighting,
        lux, scenario, identity per pattern), ``rows`` (:func:`error_table`),
        ``detected_share`` and ``datasets``.
    """
    from stereohead.train.data import load_pattern_sets

    if isinstance(pattern_dirs, (str, os.PathLike)):
        pattern_dirs = [pattern_dirs]
    a, sources = load_pattern_sets(pattern_dirs, model.inputs, fields=("patterns", "pose", *LABELS))
    predicted, truth = model.predict(a["patterns"]), a["pose"].astype(np.float64)
    errors = angle_errors(predicted, truth)
    labels = {g: a[g].tolist() for g in LABELS}
    return {"predicted": predicted, "truth": truth, "errors": errors, "labels": labels,
            "rows": error_table(errors, {g: labels[g] for g in GROUPS}),
            "detected_share": sum(s["n_used"] for s in sources) / max(sum(s["n"] for s in sources), 1),
            "datasets": [str(p) for p in pattern_dirs],
            "inference": {"mirror_average": model.mirror_average, "shift_average": model.shift_average}}


def format_report(rows: list[dict]) -> str:
    """A plain-text table of :func:`error_table` rows (MAE and RMSE in degrees)."""
    head = f"{'group':<10}{'value':<12}{'n':>7}" + "".join(f"{a + ' MAE':>10}{'RMSE':>7}" for a in ANGLES)
    lines = [head]
    for r in rows:
        value = f"{r['value']:g}" if isinstance(r["value"], float) else str(r["value"])
        lines.append(f"{r['group']:<10}{value:<12}{r['n']:>7}"
                     + "".join(f"{r[a + '_mae']:>10.2f}{r[a + '_rmse']:>7.2f}" for a in ANGLES))
    return "\n".join(lines)


def plot_errors(result: dict, out_png: str | os.PathLike, title: str = "") -> Path:
    """PNG: predicted against true angle, and MAE in 10-degree bins of the true angle, per angle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    truth, predicted = result["truth"], result["predicted"]
    fig, axes = plt.subplots(2, 3, figsize=(12, 7), constrained_layout=True)
    for k, name in enumerate(ANGLES):
        lo, hi = float(truth[:, k].min()), float(truth[:, k].max())
        ax = axes[0, k]
        ax.scatter(truth[:, k], predicted[:, k], s=3, alpha=0.4)
        ax.plot([lo, hi], [lo, hi], "k--", lw=1)
        ax.set(xlabel=f"true {name} (deg)", ylabel=f"estimated {name} (deg)",
               title=f"{name}: MAE {np.mean(np.abs(result['errors'][:, k])):.2f} deg")
        edges = np.arange(np.floor(lo / 10) * 10, hi + 10, 10)
        centres, mae = [], []
        for a, b in zip(edges[:-1], edges[1:]):
            sel = (truth[:, k] >= a) & (truth[:, k] < b)
            if sel.any():
                centres.append((a + b) / 2)
                mae.append(np.mean(np.abs(result["errors"][sel, k])))
        axes[1, k].bar(centres, mae, width=8)
        axes[1, k].set(xlabel=f"true {name} (deg)", ylabel="MAE (deg)")
    if title:
        fig.suptitle(title)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def write_report(result: dict, out_dir: str | os.PathLike, model_dir: str | os.PathLike) -> Path:
    """``report.json`` (rows, detected share, datasets, model) and ``errors.png`` in ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = {"model": str(model_dir), "datasets": result["datasets"],
              "detected_share": result["detected_share"], "inference": result.get("inference"),
              "rows": result["rows"]}
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    plot_errors(result, out / "errors.png", title=f"{model_dir} on {', '.join(result['datasets'])}")
    return out
