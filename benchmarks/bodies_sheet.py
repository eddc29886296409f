r"""Contact sheet of busts against whole people: the same people, poses and rooms, per scenario.

Usage::

    python benchmarks/bodies_sheet.py --out docs/bodies.png \
        portrait=BUST_DIR,WHOLE_DIR robot=BUST_DIR,WHOLE_DIR studio=BUST_DIR,WHOLE_DIR [--samples 0,3]

Each ``scenario=bust,whole`` names two datasets rendered with the same settings and
seed but ``--body bust`` and ``--body whole``, so sample i shows the same person in
the same pose and room. Per scenario and sample: the bust's left image, the whole
person's, and the whole person's class image (background, head, body).
"""

from __future__ import annotations

import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from stereohead.data.renders import (  # noqa: E402
    CLASS_BACKGROUND,
    CLASS_BODY,
    CLASS_HEAD,
    CLASS_UNLABELLED,
    open_dataset,
)

#: Colours of the class image: background, head, body, unlabelled.
CLASS_COLOURS = {CLASS_BACKGROUND: (0.15, 0.15, 0.3), CLASS_HEAD: (0.85, 0.2, 0.2), CLASS_BODY: (0.2, 0.7, 0.3),
                 CLASS_UNLABELLED: (0.5, 0.5, 0.5)}


def class_rgb(classes: np.ndarray) -> np.ndarray:
    """The class image as RGB in [0, 1]."""
    out = np.zeros(classes.shape + (3,))
    for value, colour in CLASS_COLOURS.items():
        out[classes == value] = colour
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pairs", nargs="+", help="scenario=BUST_DIR,WHOLE_DIR")
    ap.add_argument("--samples", default="0,1", help="comma-separated sample indices per scenario")
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    indices = [int(i) for i in args.samples.split(",")]
    rows = []
    for pair in args.pairs:
        scenario, _, dirs = pair.partition("=")
        bust_dir, _, whole_dir = dirs.partition(",")
        if not whole_dir:
            raise SystemExit(f"expected scenario=BUST_DIR,WHOLE_DIR, got {pair!r}")
        bust, whole = open_dataset(bust_dir), open_dataset(whole_dir)
        for i in indices:
            rows.append((scenario, i, bust[i], whole[i]))
    fig, axes = plt.subplots(len(rows), 3, figsize=(9.6, 2.6 * len(rows)), squeeze=False)
    for ax_row, (scenario, i, b, w) in zip(axes, rows):
        gesture = (w.meta.get("posture") or {}).get("gesture")
        panels = ((b.left, f"{scenario} #{i}: bust"),
                  (w.left, f"whole, {w.meta['posture']['kind']}" + (f", hand: {gesture}" if gesture else "")),
                  (class_rgb(w.classes), "classes: head red, body green"))
        for ax, (image, title) in zip(ax_row, panels):
            ax.imshow(image)
            ax.set_title(title, fontsize=8)
            ax.axis("off")
    fig.tight_layout()
    fig.savefig(args.out, dpi=72)
    print(args.out)


if __name__ == "__main__":
    main()
