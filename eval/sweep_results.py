"""A sweep's result rows: their columns, the CSV and JSON files, and the paper's Figure 3 pooled from them."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from stereohead.data import storage

__all__ = ["COG", "RESULT_COLUMNS", "METRIC_COLUMNS", "write_results", "changed_lighting", "pool_figures"]

#: The network-free method a sweep scores beside the nets (:mod:`stereohead.frontend.cog`).
COG = "cog"
#: The settings columns of every result row, then those of :data:`METRIC_COLUMNS`.
RESULT_COLUMNS = ("train_lighting", "test_lighting", "test_lux", "inputs")
METRIC_COLUMNS = ("pan_mae", "tilt_mae", "roll_mae", "drr10", "drr20", "detection_rate", "n")


def write_results(out_dir: Path, sweep: dict, extra_columns: tuple[str, ...], rows: list[dict],
                  cost: dict) -> None:
    """``results.json`` (the sweep's settings, rows, cost) and ``results.csv`` (one row per cell), replaced atomically.

    ``extra_columns`` are the settings columns after :data:`RESULT_COLUMNS` (recipe, axes).
    """
    doc = {"format": "stereohead-sweep", "format_version": 1, "sweep": sweep, "rows": rows, "cost": cost}
    storage.atomic_write(out_dir / "results.json", (json.dumps(doc, indent=1) + "\n").encode(), prefix=".sweep-")
    columns = [*RESULT_COLUMNS, *extra_columns, *METRIC_COLUMNS]
    text = io.StringIO()
    writer = csv.DictWriter(text, columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()

    def cell(key: str):
        value = row.get(key)
        if value is None:
            return ""
        if isinstance(value, float):
            return f"{value:.4f}" if key in METRIC_COLUMNS else f"{value:g}"
        return value

    for row in rows:
        writer.writerow({k: cell(k) for k in columns})
    storage.atomic_write(out_dir / "results.csv", text.getvalue().encode(), prefix=".sweep-")


def pool_figures(parts: list[dict], frames: str = "n") -> dict:
    """Figures of several cells or scores together: MAE weighted by answered frames, rates by frames.

    ``frames`` names the key of each part's frame count (``"n"`` in rows, ``"n_frames"`` in scores).
    """
    n = sum(p[frames] for p in parts)
    out = {"n": n, "n_answered": sum(p["n_answered"] for p in parts)}
    for key in ("pan_mae", "tilt_mae", "roll_mae"):
        weighted = [(p[key], p["n_answered"]) for p in parts if p.get(key) is not None and p["n_answered"]]
        out[key] = sum(v * w for v, w in weighted) / sum(w for _, w in weighted) if weighted else None
    for key in ("drr10", "drr20", "detection_rate"):
        weighted = [(p[key], p[frames]) for p in parts if p.get(key) is not None]
        out[key] = sum(v * w for v, w in weighted) / n if weighted and n else None
    return out


def changed_lighting(rows: list[dict], trained: str = "daylight") -> list[dict]:
    """The paper's Figure 3 from sweep rows: per model trained under ``trained`` alone, the training and changed light.

    Returns one entry per input kind (and recipe / axes, when the sweep has them):
    its columns but the test ones, ``trained`` (pooled figures of the test cells under
    the training light) and ``changed`` (under every other test light), each pooled
    over the test lux. ``cog`` rows (no training light) come out beside them, split
    by the same test lights. Empty when no cell was tested under another light.
    """
    from stereohead.eval.paper import PAPER_FIGURE_3_PAN

    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if r["train_lighting"] not in (trained, ""):
            continue
        key = tuple((k, v) for k, v in r.items() if k not in ("test_lighting", "test_lux", "train_lighting")
                    and k not in METRIC_COLUMNS and k != "n_answered")
        groups.setdefault(key, []).append(r)
    out = []
    for key, group in groups.items():
        same = [r for r in group if r["test_lighting"] == trained]
        other = [r for r in group if r["test_lighting"] != trained]
        if not other:
            continue
        columns = dict(key)
        out.append({**columns, "trained_on": trained, "trained": pool_figures(same) if same else None,
                    "changed": pool_figures(other), "changed_lights": sorted({r["test_lighting"] for r in other}),
                    "paper_pan": PAPER_FIGURE_3_PAN.get(columns["inputs"])})
    return out
