r"""Changed lighting: nets trained under some lights, tested under the others (the paper's Figure 3).

Usage::

    stereohead render --n 1500 --identities 0:80 --lighting daylight --lux 230,110,35 --resolution 640x480 \
        --seed 31 --out D640
    stereohead render --n 300 --identities 700:740 --lux 230,110,35 --resolution 640x480 --seed 32 --out X640
    stereohead patterns D640 --out D640-truth && stereohead patterns X640 --out X640-truth
    for K in gray depth depth+gray; do stereohead train --inputs $K --data D640-truth --out L-$K ...; done
    python benchmarks/lighting_transfer.py --trained-on daylight --data X640-truth \
        --model gray=L-gray --model depth=L-depth --model depth+gray=L-depth+gray --png lighting.png

Prints, per net, the pan error under the training lights and under the others (with
tilt and the share of pan errors within 10 deg there), the pan error per lighting, and
Figure 3's value; ``--png`` draws the same as bars.
"""

from __future__ import annotations

import argparse

from stereohead.eval.evaluate import evaluate_patterns
from stereohead.eval.lighting import format_lighting_transfer, lighting_transfer, plot_lighting_transfer
from stereohead.model.loading import load_model


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", nargs="+", required=True, help="test pattern dataset(s)")
    ap.add_argument("--model", action="append", required=True, metavar="NAME=DIR",
                    help="a net and its name (repeatable); gray, depth and depth+gray get Figure 3's values")
    ap.add_argument("--trained-on", required=True, help="comma-separated lighting presets the nets were trained under")
    ap.add_argument("--png", default=None, help="bar chart of the table")
    args = ap.parse_args(argv)
    results = {}
    for item in args.model:
        name, sep, path = item.partition("=")
        if not sep:
            raise SystemExit(f"--model {item!r}: expected NAME=DIR")
        results[name] = evaluate_patterns(load_model(path), args.data)
    try:
        rows = lighting_transfer(results, [x for x in args.trained_on.split(",") if x])
    except ValueError as exc:
        raise SystemExit(f"lighting_transfer: {exc}") from None
    print(f"trained under {args.trained_on}; tested on {', '.join(args.data)}; pan and tilt MAE in deg")
    print(format_lighting_transfer(rows))
    if args.png:
        print(f"plot: {plot_lighting_transfer(rows, args.png, f'trained under {args.trained_on}')}")


if __name__ == "__main__":
    main()
