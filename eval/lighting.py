"""Changed lighting (Seemann et al. 2004, section 3.2): nets trained under some lights, scored under others.

The paper trained on daylight recordings and tested under neon light with a side
lamp; its Figure 3 gives the pan error of gray, depth and depth+gray inputs there.
:func:`lighting_transfer` splits the scores of :func:`~stereohead.eval.evaluate.evaluate_patterns`
into the training lights and the changed ones, per input kind, so that a sweep over
kinds, lights or front-end settings is a loop over plain calls.
"""

from __future__ import annotations

import os
from collections.abc import Collection, Mapping
from pathlib import Path

import numpy as np

from stereohead.eval.paper import PAPER_FIGURE_3_PAN
from stereohead.model.metrics import summarize_errors


def lighting_transfer(results: Mapping[str, dict], trained_on: Collection[str]) -> list[dict]:
    """Errors under the training lights and under the others, per input kind.

    Parameters
    ----------
    results : mapping of str to dict
        Input kind (``"gray"``, ``"depth"``, ``"depth+gray"``, or any name) to the output
        of :func:`~stereohead.eval.evaluate.evaluate_patterns` on the same test patterns.
    trained_on : collection of str
        The lighting presets the nets were trained under.

    Returns
    -------
    list of dict
        One row per kind: ``kind``, ``trained`` and ``changed`` (:func:`summarize_errors`
        of the frames under the training lights / under the others), ``per_lighting``
        (lighting -> summary) and ``paper_pan`` (Figure 3's value, None for other kinds).
    """
    trained_on = set(trained_on)
    if not trained_on:
        raise ValueError("trained_on names no lighting preset")
    rows = []
    for kind, result in results.items():
        lighting = np.asarray(result["labels"]["lighting"])
        errors = np.asarray(result["errors"], dtype=np.float64)
        same = np.isin(lighting, sorted(trained_on))
        if same.all():
            raise ValueError(f"{kind}: every test frame is under a training light ({', '.join(sorted(trained_on))})")
        rows.append({
            "kind": kind,
            "trained": summarize_errors(errors[same]),
            "changed": summarize_errors(errors[~same]),
            "per_lighting": {str(v): summarize_errors(errors[lighting == v]) for v in sorted(set(lighting.tolist()))},
            "paper_pan": PAPER_FIGURE_3_PAN.get(kind),
        })
    return rows


def format_lighting_transfer(rows: list[dict]) -> str:
    """A plain-text table of :func:`lighting_transfer` rows (pan and tilt MAE, pan within 10 deg)."""
    lights = sorted({light for r in rows for light in r["per_lighting"]})
    head = (f"{'input':<12}{'n':>5}{'trained pan':>13}{'n':>6}{'changed pan':>13}{'tilt':>7}{'pan<=10':>9}"
            + "".join(f"{light:>11}" for light in lights) + f"{'paper':>8}")
    lines = [head]
    for r in rows:
        t, c = r["trained"], r["changed"]
        paper = "" if r["paper_pan"] is None else f"{r['paper_pan']:.1f}"
        lines.append(f"{r['kind']:<12}{t['n']:>5}{t['pan_mae']:>13.2f}{c['n']:>6}{c['pan_mae']:>13.2f}"
                     f"{c['tilt_mae']:>7.2f}{c['pan_within10']:>9.1%}"
                     + "".join(f"{r['per_lighting'][light]['pan_mae']:>11.2f}" if light in r["per_lighting"]
                               else f"{'':>11}" for light in lights) + f"{paper:>8}")
    return "\n".join(lines)


def plot_lighting_transfer(rows: list[dict], out_png: str | os.PathLike, title: str = "") -> Path:
    """PNG: pan MAE per input kind under the training and the changed lights, beside Figure 3's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(1.8 * len(rows) + 2.5, 4), constrained_layout=True)
    ax.bar(x - 0.27, [r["trained"]["pan_mae"] for r in rows], 0.27, label="training light")
    ax.bar(x, [r["changed"]["pan_mae"] for r in rows], 0.27, label="changed light")
    paper = [r["paper_pan"] if r["paper_pan"] is not None else np.nan for r in rows]
    ax.bar(x + 0.27, paper, 0.27, label="paper, changed light (Fig. 3)", color="0.7")
    ax.set_xticks(x, [r["kind"] for r in rows])
    ax.set_ylabel("pan MAE (deg)")
    ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(title, fontsize=9)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
