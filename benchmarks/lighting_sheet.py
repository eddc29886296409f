"""The same people and poses under every lighting preset and light level, as one PNG.

Usage::

    python benchmarks/lighting_sheet.py --out docs/lighting.png --samples 2 --lux 230,110,35

Rows: sample x lighting preset; columns: lux levels, each showing the left image and a
zoom on the head (from the ground-truth head box), as the sensor model delivers them.
"""

from __future__ import annotations

import argparse
import dataclasses

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from stereohead.data.renders import head_box_from_mask
from stereohead.render.config import load_config, parse_list
from stereohead.render.mitsuba_env import load_mitsuba
from stereohead.render.recipe import sample_spec
from stereohead.render.worker import Worker


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs/lighting.png")
    ap.add_argument("--samples", type=int, default=2)
    ap.add_argument("--first", type=int, default=0, help="index of the first sample of the default recipe")
    ap.add_argument("--lux", default="230,110,35")
    ap.add_argument("--lighting", default="daylight,neon,side-lamp")
    ap.add_argument("--scenario", default="portrait")
    args = ap.parse_args(argv)
    luxes, presets = parse_list(args.lux, float), parse_list(args.lighting)
    config = load_config(scenario=args.scenario)
    worker = Worker(config, load_mitsuba())
    rows = [(i, p) for i in range(args.first, args.first + args.samples) for p in presets]
    fig, axes = plt.subplots(len(rows), 2 * len(luxes), figsize=(3.2 * len(luxes) * 1.5, 2.0 * len(rows)),
                             gridspec_kw={"width_ratios": [4, 1.6] * len(luxes)}, squeeze=False)
    for r, (index, preset) in enumerate(rows):
        base = sample_spec(config, index)
        for c, lux in enumerate(luxes):
            sample = worker.render_sample(dataclasses.replace(base, lighting=preset, lux=lux))
            left = sample["left"]
            x0, y0, x1, y1 = head_box_from_mask(sample["mask"])
            pad = max(4, (x1 - x0) // 3)
            crop = left[max(y0 - pad, 0):y1 + pad, max(x0 - pad, 0):x1 + pad]
            ax_full, ax_crop = axes[r, 2 * c], axes[r, 2 * c + 1]
            ax_full.imshow(left)
            ax_crop.imshow(crop, interpolation="nearest")
            for ax in (ax_full, ax_crop):
                ax.set_xticks([]), ax.set_yticks([])
            ax_full.set_title(f"{preset}, {lux:.0f} lx: gain {sample['meta']['gain']:.1f}, "
                              f"{sample['meta']['exposure_s'] * 1000:.0f} ms", fontsize=7)
            if c == 0:
                p = sample["pose"]
                ax_full.set_ylabel(f"#{index} id {sample['identity']}\n"
                                   f"pan {p[0]:+.0f} tilt {p[1]:+.0f} roll {p[2]:+.0f}",
                                   fontsize=7)
    fig.suptitle(f"{args.scenario}: the same samples under each lighting preset and illuminance at the face",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(args.out)


if __name__ == "__main__":
    main()
