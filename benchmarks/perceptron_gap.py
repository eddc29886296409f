r"""What keeps the paper's perceptrons from the paper's figures on renders: one factor at a time.

Usage::

    python benchmarks/perceptron_gap.py --out G --store S --fraction 0.1
    python benchmarks/perceptron_gap.py --out G --store S --fraction 0.1 --factors baseline,anchor,exact-depth

Each factor is the Portrait View new-user protocol (``stereohead protocol new-user``) with
the paper's perceptrons and one setting changed from the baseline; the table gives each
one's new-user error beside the baseline's and the paper's (depth+gray 7.5 / 6.7 deg):

* ``baseline``: the protocol as it is (sequences, 640x480, disparity-detector crops of the
  whole head, stereo depth, 16 spp, standardised inputs, the median depth anchor);
* ``uniform-poses``: uniform random poses instead of looking around (``sampler=random``);
* ``natural-poses``: the head turning only its published share of each look (``sampler=natural``,
  nearer frontal than the protocol's looking around, in training and test alike);
* ``320x240``: half the resolution;
* ``face-crop``: the skin detector's face blob instead of the whole head with hair;
* ``exact-depth``: the renderer's depth behind the same crops (scored on the patterns, so
  its row is compared with ``baseline-patterns``, the baseline scored the same way);
* ``spp64``: four times the samples per pixel (less render noise);
* ``plain-inputs``: the paper's plain [0, 1] inputs (no standardisation);
* ``nose-anchor``: depth 1 at the nose tip (the paper's anchor);
* ``no-sensor-noise``: the sensor adds no shot or read noise (``sensor_noise=false``);
* ``denoised``: Open Image Denoise on the renders (the renderer's Monte Carlo noise, cheaper than spp);
* ``epochs300``: ten times the default epochs (the defaults are sized for 50,000 patterns, a
  protocol's training set has about a thousand);
* ``no-holdout``: every training person trains (the default holds a fifth out for validation).

Factors joined by ``+`` run together (``natural-poses+no-holdout+epochs300``): their changes
merged, the render and training settings key by key; compared with the baseline of their scoring.

Every run goes through one store, so the factors share their renders and patterns where
their settings agree. Written: ``OUT/factors.md``, ``OUT/factors.json`` and each factor's
protocol folder ``OUT/FACTOR/``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stereohead.cli.experiments import settings  # the CLI's KEY=VALUE parsing
from stereohead.eval.paper import PAPER
from stereohead.eval.protocol import run_protocol

#: factor -> run_protocol keywords that change it (on top of the baseline's).
FACTORS = {
    "baseline": {},
    "baseline-patterns": {"scoring": "patterns"},
    "uniform-poses": {"render": {"sampler": "random"}},
    "natural-poses": {"render": {"sampler": "natural"}},
    "320x240": {"render": {"resolution": "320x240"}},
    "face-crop": {"detector": "skin"},
    "exact-depth": {"depth": "exact", "scoring": "patterns"},
    "spp64": {"render": {"spp": 64}},
    "plain-inputs": {"train": {"standardize": False}},
    "nose-anchor": {"anchor": "percentile"},
    "no-sensor-noise": {"render": {"sensor_noise": False}},
    "denoised": {"render": {"denoise": "oidn"}},
    "epochs300": {"train": {"epochs": 300}},
    "no-holdout": {"train": {"val_identities": 0}},
}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--store", required=True)
    ap.add_argument("--fraction", type=float, default=1.0)
    ap.add_argument("--factors", default=",".join(FACTORS))
    ap.add_argument("--inputs", default="depth+gray")
    ap.add_argument("--render", action="append", default=[], metavar="KEY=VALUE",
                    help="render settings under every factor (e.g. a tiny smoke run)")
    args = ap.parse_args(argv)
    base_render = settings(args.render, "--render")
    inputs = tuple(args.inputs.split(","))
    out = Path(args.out)
    # factors of earlier runs at the same fraction and inputs stay in the table (they run one by one)
    earlier = json.loads((out / "factors.json").read_text()) if (out / "factors.json").is_file() else {}
    same = earlier.get("fraction") == args.fraction and earlier.get("inputs") == list(inputs)
    rows = dict(earlier.get("factors", {})) if same else {}
    changes = {factor: combined_change(factor) for factor in args.factors.split(",")}  # bad names: before any run
    for factor, change in changes.items():
        change["render"] = {**base_render, **change.get("render", {})}
        doc = run_protocol("new-user", out / factor, fraction=args.fraction, inputs=inputs, store_dir=args.store,
                           progress=False, say=lambda line: None, **change)
        rows[factor] = {kind: {k: f[k] for k in ("pan_mae", "tilt_mae", "drr10", "drr20", "detection_rate")}
                        for kind, f in doc["results"]["new-user"]["paper"].items()}
        rows[factor]["built_seconds"] = sum(c["seconds"] for c in doc["cost"]["built"].values())
        print(factor, json.dumps(rows[factor]), flush=True)
        out.mkdir(parents=True, exist_ok=True)
        (out / "factors.json").write_text(json.dumps({"fraction": args.fraction, "inputs": list(inputs),
                                                      "factors": rows}, indent=1) + "\n")
    text = format_factors(rows, inputs, args.fraction)
    (out / "factors.md").write_text(text)
    print(text)


def combined_change(factor: str) -> dict:
    """The ``run_protocol`` keywords of ``factor``: one of :data:`FACTORS` or several joined by ``+``.

    The parts' changes are merged; ``render`` and ``train`` key by key. Two parts that set one
    setting differently are an error.
    """
    change: dict = {}
    for part in factor.split("+"):
        if part not in FACTORS:
            raise SystemExit(f"unknown factor {part!r}; choose from {', '.join(FACTORS)} (or several joined by +)")
        for key, value in FACTORS[part].items():
            if isinstance(value, dict):
                merged = dict(change.get(key, {}))
                for k, v in value.items():
                    if merged.get(k, v) != v:
                        raise SystemExit(f"factor {factor!r}: its parts set {key} {k} differently")
                    merged[k] = v
                change[key] = merged
            elif change.get(key, value) != value:
                raise SystemExit(f"factor {factor!r}: its parts set {key} differently")
            else:
                change[key] = value
    return change


def format_factors(rows: dict, inputs: tuple[str, ...], fraction: float) -> str:
    """Markdown: each factor's new-user error beside the baseline it changes and the paper's."""
    paper = PAPER[("portrait", "new-user")]
    lines = [f"New-user Portrait View, the paper's perceptrons, fraction {fraction:g}: pan / tilt MAE (deg), "
             "pan within 10 deg, heads found; the change of pan MAE from its baseline", "",
             "| factor | " + " | ".join(inputs) + " |", "|---|" + "---|" * len(inputs)]
    order = [f for f in FACTORS if f in rows] + [f for f in rows if f not in FACTORS]
    for factor in order:
        r = rows[factor]
        base = rows.get("baseline-patterns" if combined_change(factor).get("scoring") == "patterns" else "baseline")
        cells = []
        for k in inputs:
            cell = (f"{r[k]['pan_mae']:.1f} / {r[k]['tilt_mae']:.1f}; {100 * r[k]['drr10']:.0f} %; "
                    f"{100 * r[k]['detection_rate']:.0f} %")
            if base is not None and base is not r:
                cell += f"; {r[k]['pan_mae'] - base[k]['pan_mae']:+.1f}"
            cells.append(cell)
        lines.append(f"| {factor} | " + " | ".join(cells) + " |")
    lines.append("| paper | " + " | ".join(f"{paper[k][0]} / {paper[k][1]}" for k in inputs) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
