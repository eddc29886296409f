"""The PNGs of a sweep: a heat map per input kind, the paper's Figure 3, error and detection against lux."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from stereohead.eval.paper import PAPER_FIGURE_3_DRR
from stereohead.eval.sweep_results import COG, METRIC_COLUMNS, RESULT_COLUMNS, changed_lighting

__all__ = ["write_plots", "plot_heatmap", "plot_figure3", "plot_lux"]



def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _model_label(row: dict) -> str:
    """The row's training side: training light, recipe and axes (what one model is)."""
    extra = [f"{row[k]}" for k in row if k not in (*RESULT_COLUMNS, *METRIC_COLUMNS, "n_answered")]
    return " ".join([row["train_lighting"] or "no training", *extra])


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "+-_." else "-" for c in text)


def _save(fig, out_png: Path, title: str = "") -> Path:
    import matplotlib.pyplot as plt

    if title:
        fig.suptitle(title, fontsize=9)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=90)
    plt.close(fig)
    return out_png


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def plot_heatmap(rows: list[dict], kind: str, out_png: Path, vmax: float | None = None) -> Path:
    """Pan MAE of one input kind: models (rows) x test light and lux (columns); each cell says pan and found."""
    plt = _pyplot()
    mine = [r for r in rows if r["inputs"] == kind]
    models = list(dict.fromkeys(_model_label(r) for r in mine))
    tests = list(dict.fromkeys((r["test_lighting"], r["test_lux"]) for r in mine))
    grid = np.full((len(models), len(tests)), np.nan)
    found = np.full_like(grid, np.nan)
    for r in mine:
        i, j = models.index(_model_label(r)), tests.index((r["test_lighting"], r["test_lux"]))
        grid[i, j] = np.nan if _missing(r["pan_mae"]) else r["pan_mae"]
        found[i, j] = np.nan if _missing(r["detection_rate"]) else r["detection_rate"]
    fig, ax = plt.subplots(figsize=(1.1 * len(tests) + 3.0, 0.7 * len(models) + 2.0), constrained_layout=True)
    image = ax.imshow(grid, cmap="magma_r", vmin=0, vmax=vmax or np.nanmax(np.append(grid, 1.0)), aspect="auto")
    for i in range(len(models)):
        for j in range(len(tests)):
            if np.isfinite(grid[i, j]):
                dark = grid[i, j] > 0.55 * (vmax or np.nanmax(grid))
                ax.text(j, i, f"{grid[i, j]:.1f}\n{found[i, j]:.0%}", ha="center", va="center", fontsize=8,
                        color="white" if dark else "black")
    ax.set_xticks(range(len(tests)), [f"{light}\n{lux:g} lux" for light, lux in tests], fontsize=8)
    ax.set_yticks(range(len(models)), models, fontsize=8)
    ax.set_xlabel("test light")
    ax.set_ylabel("trained under")
    ax.set_title(f"{kind}: pan MAE (deg) and heads found, full estimator on unseen people", fontsize=9)
    fig.colorbar(image, ax=ax, label="pan MAE (deg)")
    return _save(fig, out_png)


def plot_figure3(entries: list[dict], out_png: Path, title: str = "") -> Path:
    """Figure 3 of the paper: pan MAE and direction recognition rates per input kind, trained light against changed."""
    plt = _pyplot()
    kinds = [e["inputs"] for e in entries]
    x = np.arange(len(entries))
    fig, (left, right) = plt.subplots(1, 2, figsize=(2.2 * len(entries) + 5, 4), constrained_layout=True)

    def values(part, key, scale=1.0):
        return [np.nan if e[part] is None or _missing(e[part][key]) else e[part][key] * scale for e in entries]

    left.bar(x - 0.27, values("trained", "pan_mae"), 0.27, label=f"training light ({entries[0]['trained_on']})")
    left.bar(x, values("changed", "pan_mae"), 0.27, label="changed light: " + ", ".join(entries[0]["changed_lights"]))
    left.bar(x + 0.27, [np.nan if e["paper_pan"] is None else e["paper_pan"] for e in entries], 0.27,
             color="0.7", label="paper, changed light")
    left.set_xticks(x, kinds)
    left.set_ylabel("pan MAE (deg)")
    left.legend(fontsize=7, loc="upper left")
    right.bar(x - 0.2, values("changed", "drr10", 100), 0.4, label="pan error < 10 deg")
    right.bar(x + 0.2, values("changed", "drr20", 100), 0.4, label="pan error < 20 deg")
    for key, style in (("drr10", ":"), ("drr20", "--")):
        right.axhline(100 * PAPER_FIGURE_3_DRR[key], color="0.5", ls=style, lw=1,
                      label=f"paper's best, < {key[3:]} deg")
    right.set_xticks(x, kinds)
    right.set_ylim(0, 130)  # room above 100 % for the legend
    right.set_yticks(range(0, 101, 20))
    right.set_ylabel("direction recognition rate under changed light (%)")
    right.legend(fontsize=7, loc="upper left", ncols=2)
    return _save(fig, out_png, title)


def plot_lux(rows: list[dict], out_png: Path, title: str = "") -> Path:
    """Pan MAE and heads found against test lux: one column per test light, one line per model and input kind."""
    plt = _pyplot()
    lights = list(dict.fromkeys(r["test_lighting"] for r in rows))
    fig, axes = plt.subplots(2, len(lights), figsize=(4.2 * len(lights), 6.5), squeeze=False, sharex=True,
                             constrained_layout=True)
    lines = list(dict.fromkeys((_model_label(r), r["inputs"]) for r in rows))
    for j, light in enumerate(lights):
        for label, kind in lines:
            mine = sorted((r for r in rows if r["test_lighting"] == light and r["inputs"] == kind
                           and _model_label(r) == label), key=lambda r: r["test_lux"])
            if not mine:
                continue
            lux = [r["test_lux"] for r in mine]
            name = kind if kind == COG else f"{kind} ({label})"
            axes[0, j].plot(lux, [np.nan if _missing(r["pan_mae"]) else r["pan_mae"] for r in mine], "o-",
                            label=name)
            axes[1, j].plot(lux, [np.nan if _missing(r["detection_rate"]) else 100 * r["detection_rate"]
                                  for r in mine], "o-", label=name)
        axes[0, j].set_title(f"tested under {light}", fontsize=9)
        axes[0, j].set_ylabel("pan MAE (deg)")
        axes[1, j].set_ylabel("heads found (%)")
        axes[1, j].set_ylim(0, 102)
        axes[1, j].set_xlabel("illuminance at the face (lux)")
        axes[1, j].set_xscale("log")
        ticks = sorted({r["test_lux"] for r in rows})
        axes[1, j].set_xticks(ticks, [f"{t:g}" for t in ticks])
    axes[0, 0].legend(fontsize=7)
    return _save(fig, out_png, title)


def write_plots(rows: list[dict], out_dir: Path, name: str = "sweep") -> list[Path]:
    """Every PNG the rows support: ``heatmap-KIND.png``, ``figure3*.png`` and ``lux.png`` in ``out_dir``.

    ``name`` (the sweep's) heads the titles.
    """
    out_dir = Path(out_dir)
    written = []
    finite = [r["pan_mae"] for r in rows if not _missing(r["pan_mae"])]
    vmax = max(finite) if finite else None  # one colour scale for every kind, so the maps compare
    for kind in dict.fromkeys(r["inputs"] for r in rows):
        written.append(plot_heatmap(rows, kind, out_dir / f"heatmap-{_slug(kind)}.png", vmax))
    entries = changed_lighting(rows)
    cog = [e for e in entries if e["inputs"] == COG]  # no training: beside every recipe's nets
    groups: dict[str, list[dict]] = {}
    for e in entries:
        if e["inputs"] != COG:
            label = " ".join(str(v) for k, v in e.items() if k not in (
                "inputs", "trained_on", "trained", "changed", "changed_lights", "paper_pan"))
            groups.setdefault(label, []).append(e)
    for label, group in groups.items():
        file = "figure3.png" if len(groups) == 1 else f"figure3-{_slug(label)}.png"
        title = " ".join(filter(None, [name, label]))
        written.append(plot_figure3(group + cog, out_dir / file,
                                    title=f"{title}: trained under daylight, full estimator on unseen people"))
    if len({r["test_lux"] for r in rows}) > 1:
        written.append(plot_lux(rows, out_dir / "lux.png", title=f"{name}: unseen people, full estimator"))
    return written
