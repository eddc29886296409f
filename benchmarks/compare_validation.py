r"""Two models' validation reports side by side: by dataset, lighting, lux, scenario and distance.

Usage::

    python benchmarks/compare_validation.py NEW/report OLD/report [--names new,shipped] \
        [--groups dataset,lighting,lux,distance] [--out DIR]

Each argument is a report folder of ``stereohead validate --report`` (its ``metrics.json``) or that
file itself, on the same datasets (a retrained model beside the one it replaces). For every group
of the reports (``eval/frames.py``'s groups: dataset, lighting, lux, scenario, distance, identity,
hands) and every value in either, a row gives the frames, the share of heads found and of false
boxes, and pan / tilt MAE of each model, and the change of pan MAE. Written: ``DIR/compare.md``
(the table, a section a group) and ``DIR/compare.png`` (pan MAE a value, the models' bars side by
side, a panel a group); the table is printed too.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

GROUPS = ("dataset", "lighting", "lux", "scenario", "distance")


def load_metrics(path: str | Path) -> dict:
    """The ``metrics.json`` of a report folder (or the file); SystemExit naming what is wrong."""
    path = Path(path)
    file = path / "metrics.json" if path.is_dir() else path
    try:
        metrics = json.loads(file.read_text())
    except (OSError, ValueError) as exc:
        raise SystemExit(f"compare_validation: cannot read a validation report's metrics at {file}: {exc}")
    if not isinstance(metrics, dict) or "groups" not in metrics:
        raise SystemExit(f"compare_validation: {file} is not a validation report's metrics.json (no groups)")
    return metrics


def _figure(row: dict | None, key: str) -> float:
    value = None if row is None else row.get(key)
    return math.nan if value is None else float(value)


def compare_rows(reports: list[dict], groups: tuple[str, ...] = GROUPS) -> list[dict]:
    """One row a (group, value) in any report: each report's figures (NaN where it lacks the value)."""
    rows = [{"group": "all", "value": "all", "figures": [r for r in reports]}]
    for group in groups:
        values: list[str] = []
        for report in reports:
            values += [v for v in report["groups"].get(group, {}) if v not in values]
        for value in values:
            rows.append({"group": group, "value": value,
                         "figures": [report["groups"].get(group, {}).get(value) for report in reports]})
    return rows


def _pct(x: float) -> str:
    return "-" if math.isnan(x) else f"{100 * x:.1f}"


def _deg(x: float) -> str:
    return "-" if math.isnan(x) else f"{x:.2f}"


def table(rows: list[dict], names: list[str]) -> str:
    """The rows as markdown, a section a group."""
    head = ("| value | frames | " + " | ".join(f"found % {n}" for n in names) + " | "
            + " | ".join(f"false % {n}" for n in names) + " | "
            + " | ".join(f"pan / tilt {n}" for n in names) + f" | pan {names[0]} - {names[-1]} |")
    rule = "|" + "---|" * (head.count("|") - 1)
    lines, group = [], None
    for row in rows:
        if row["group"] != group:
            group = row["group"]
            lines += ["", f"### {group}", "", head, rule]
        figs = row["figures"]
        frames = max((int(_figure(f, "n_frames")) for f in figs if f is not None), default=0)
        pans = [_figure(f, "pan_mae") for f in figs]
        change = pans[0] - pans[-1]
        lines.append(f"| {row['value']} | {frames} | " + " | ".join(_pct(_figure(f, "detection_rate")) for f in figs)
                     + " | " + " | ".join(_pct(_figure(f, "false_detection_rate")) for f in figs) + " | "
                     + " | ".join(f"{_deg(p)} / {_deg(_figure(f, 'tilt_mae'))}" for p, f in zip(pans, figs))
                     + f" | {'-' if math.isnan(change) else f'{change:+.2f}'} |")
    return "\n".join(lines).lstrip() + "\n"


def plot(rows: list[dict], names: list[str], path: Path) -> None:
    """Pan MAE a value, the reports' bars side by side, a panel a group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    groups = list(dict.fromkeys(r["group"] for r in rows))
    fig, axes = plt.subplots(len(groups), 1, figsize=(9, 2.4 * len(groups)), squeeze=False)
    width = 0.8 / len(names)
    for ax, group in zip(axes[:, 0], groups):
        part = [r for r in rows if r["group"] == group]
        x = np.arange(len(part))
        for k, name in enumerate(names):
            ax.bar(x + (k - (len(names) - 1) / 2) * width, [_figure(r["figures"][k], "pan_mae") for r in part],
                   width, label=name)
        ax.set_xticks(x, [r["value"] for r in part], fontsize=8)
        ax.set_ylabel("pan MAE, deg")
        ax.set_title(group, fontsize=9, loc="left")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("reports", nargs="+", help="report folders (or their metrics.json), the new model's first")
    p.add_argument("--names", help="comma-separated names of the reports (default: their models' folder names)")
    p.add_argument("--groups", default=",".join(GROUPS), help=f"groups to show (default {','.join(GROUPS)})")
    p.add_argument("--out", type=Path, help="folder for compare.md and compare.png (default: print only)")
    args = p.parse_args(argv)
    if len(args.reports) < 2:
        p.error("give at least two reports to compare")
    reports = [load_metrics(r) for r in args.reports]
    names = (args.names.split(",") if args.names
             else [f"{Path(str(r.get('model') or 'model')).name} ({k + 1})" for k, r in enumerate(reports)])
    if len(names) != len(reports):
        p.error(f"--names gives {len(names)} names for {len(reports)} reports")
    groups = tuple(g for g in args.groups.split(",") if g)
    unknown = [g for g in groups if not any(g in r["groups"] for r in reports)]
    if unknown:
        p.error(f"no report has the group(s) {', '.join(unknown)}; they have {', '.join(reports[0]['groups'])}")
    rows = compare_rows(reports, groups)
    text = table(rows, names)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "compare.md").write_text(text)
        plot(rows, names, args.out / "compare.png")
        print(f"written: {args.out / 'compare.md'}, {args.out / 'compare.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
