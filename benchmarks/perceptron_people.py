r"""The perceptron gap's training-set factors: people per training set and pose distribution.

Usage::

    python benchmarks/perceptron_people.py --out G --store S --fraction 0.1
    python benchmarks/perceptron_people.py --out G --store S --fraction 0.1 --sets 9-people,64-people

Every training set holds the same number of frames as one new-user fold of the Portrait
View protocol at ``--fraction`` (9 people x 2 lights x the fraction's frames), looking
around as the protocol's people do (the ``sequence`` sampler at the fraction's frame
rate), under the same two lights, but of other people (identities from 400 on, unseen by
the protocols and the default training range), spread over more or fewer people:

* ``9-people``: 18 sequences of 9 people, as a fold of the protocol;
* ``64-people``: sequences of 7 frames of 64 people;
* ``400-people``: sequences of 2 frames (the sampler's shortest) of 400 people; 680 people
  do not fit in a fold's frames at 2 frames a person at ``--fraction 0.1``, and below about
  0.09 not even 400 do (the set is refused, saying so);
* ``9-people-uniform``: 9 people in uniform random poses over the ranges instead of
  looking around.

The sets are head windows (``window = "head"``, cheap to render) cropped at the ground-truth
box moved by the detector's measured box errors (``crop = "jitter"``; ``--crop truth``: at the
ground-truth box itself), and the paper's
perceptrons trained on each are scored with the full estimator on all ten Portrait View
people (both lights, the protocol's renders), so the rows differ from one another in one
factor each; against the protocol's own new-user error they differ also in the crops. The
identity of each sequence is drawn from a range, so a range is chosen (from the draws
alone, before rendering) that holds the wanted number of distinct people. Written:
``OUT/people.md`` and ``OUT/people.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stereohead.cli.experiments import settings  # the CLI's KEY=VALUE parsing
from stereohead.eval.protocol import COLLECTIONS
from stereohead.eval.store import Store
from stereohead.eval.sweep_results import pool_figures

#: set -> (distinct people, sampler)
SETS = {"9-people": (9, "sequence"), "64-people": (64, "sequence"), "400-people": (400, "sequence"),
        "9-people-uniform": (9, "random")}
FIRST_IDENTITY = 400
SEED = 2500


def training_config(people: int, sampler: str, fraction: float, render: dict | None = None):
    """The RenderConfig of a training set: one protocol fold's frames over ``people`` distinct people."""
    from stereohead.render.config import load_config
    from stereohead.render.recipe import sample_spec
    from stereohead.scenes.poses import FPS

    portrait = COLLECTIONS["portrait"]
    per_sequence = portrait.frames_per_sequence(fraction)
    n = (portrait.people - 1) * len(portrait.lighting) * per_sequence
    length = max(2, round(n / (2 * people))) if sampler == "sequence" else per_sequence
    # a person per sequence at most (per sample for random poses): more do not fit
    room = -(-n // length) if sampler == "sequence" else n
    if people > room:
        raise SystemExit(f"{people} people do not fit in a fold's {n} frames at --fraction {fraction:g} "
                         f"(sequences of at least 2 frames hold {room}); use a larger --fraction")

    def config(span: int):
        return load_config(None, **{"sampler": sampler, "n": n, "sequence_length": length, "seed": SEED,
                                    "identities": (FIRST_IDENTITY, FIRST_IDENTITY + span),
                                    "lighting": list(portrait.lighting), "lux": [portrait.lux],
                                    "scenario": [portrait.scenario], "resolution": "640x480",
                                    "frame_rate": FPS * per_sequence / portrait.frames, "window": "head",
                                    "shard_size": 50, **(render or {})})

    span = people
    while (distinct := len({sample_spec(c := config(span), i).identity for i in range(n)})) < people:
        if span > 100 * people:  # the draws repeat people far more than a range this wide should
            raise SystemExit(f"no identity range up to {span} people gives {people} distinct ones in {room} draws")
        span += max(1, (people - distinct) // 2)
    return c


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True)
    ap.add_argument("--store", required=True)
    ap.add_argument("--fraction", type=float, default=1.0)
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--inputs", default="depth+gray")
    ap.add_argument("--crop", default="jitter", choices=("jitter", "truth"),
                    help="training crops: the true box moved by the detector's errors (default), or as rendered")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--render", action="append", default=[], metavar="KEY=VALUE",
                    help="render settings of every set and test (e.g. a tiny smoke run)")
    args = ap.parse_args(argv)
    render = settings(args.render, "--render")
    from stereohead.data.renders import open_dataset
    from stereohead.train.config import train_config_from

    names = args.sets.split(",")
    for name in names:
        if name not in SETS:
            raise SystemExit(f"unknown training set {name!r}; choose from {', '.join(SETS)}")
    # every set's configuration first, so that one that cannot be made stops the run before any work
    configs = {name: training_config(*SETS[name], args.fraction, render) for name in names}
    out = Path(args.out)
    store = Store(Path(args.store), progress=False, workers=args.workers)
    portrait = COLLECTIONS["portrait"]
    tests = [store.dataset(portrait.render_config(p, light, args.fraction, render))
             for p in portrait.identities() for light in portrait.lighting]
    path = out / "people.json"
    rows = json.loads(path.read_text()) if path.is_file() else {}
    for name in names:
        people, sampler = SETS[name]
        config = configs[name]
        dataset = store.dataset(config)
        patterns = store.patterns(dataset, crop=args.crop)
        distinct = len({int(s.identity) for s in open_dataset(dataset)})
        row = {"people": distinct, "frames": config.n, "sequence_length": config.sequence_length,
               "identities": list(config.identities), "sampler": sampler, "fraction": args.fraction,
               "crop": args.crop}
        for kind in args.inputs.split(","):
            model = store.model([patterns], train_config_from({"recipe": "paper"}, kind))
            figures = pool_figures([store.score(t, model) for t in tests], frames="n_frames")
            row[kind] = {k: figures[k] for k in ("pan_mae", "tilt_mae", "drr10", "drr20", "detection_rate")}
        rows[f"{name}@{args.fraction:g}" + ("" if args.crop == "jitter" else f"+{args.crop}-crops")] = row
        print(name, json.dumps(row), flush=True)
        out.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(rows, indent=1) + "\n")
    lines = ["Paper's perceptrons trained on one new-user fold's frames of other people (head windows, jittered "
             "boxes unless the row says truth crops), full estimator on the ten Portrait View people: "
             "pan / tilt MAE (deg), pan within 10 deg", "",
             "| training set | people | frames | " + " | ".join(args.inputs.split(",")) + " |",
             "|---|---|---|" + "---|" * len(args.inputs.split(","))]
    for name, r in rows.items():
        lines.append(f"| {name} ({r['sampler']}) | {r['people']} | {r['frames']} | " + " | ".join(
            f"{r[k]['pan_mae']:.1f} / {r[k]['tilt_mae']:.1f}; {100 * r[k]['drr10']:.0f} %"
            for k in args.inputs.split(",") if k in r) + " |")
    (out / "people.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
