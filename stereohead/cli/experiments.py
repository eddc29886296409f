"""Experiments on renders: ``sweep`` (lighting-robustness grids) and ``protocol`` (the first paper's test protocols)."""

from __future__ import annotations

import os

from stereohead.errors import UserError


def _add_sweep(sub) -> None:
    p = sub.add_parser(
        "sweep", help="train under some light, score the full estimator under others (a grid from a TOML file)",
        description="Run a lighting-robustness sweep: every cell renders what it needs, builds patterns, trains "
                    "and runs the full estimator on unseen people. Reuses what its store holds (by settings), "
                    "carries on after an interruption, and writes results.json, results.csv and PNGs to --out.")
    p.add_argument("config", nargs="?", help="sweep TOML file, or the name of a shipped preset (see --list)")
    p.add_argument("--out", help="results folder")
    p.add_argument("--list", action="store_true", help="list the shipped preset configs and exit")
    p.add_argument("--plan", action="store_true", help="print what the sweep builds at most, and exit")
    _add_store_flags(p)
    p.set_defaults(func=_cmd_sweep)


def _add_store_flags(p) -> None:
    """The flags of where and how an experiment builds: ``--store``, ``--workers``, ``--quiet``."""
    p.add_argument("--store", default=None, metavar="DIR",
                   help="where renders, patterns, models and scores are kept (default OUT/store); share one "
                        "between experiments to reuse what they built")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="processes of the pattern builds (default: the number of CPU cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def _cmd_sweep(args) -> int:
    from stereohead.eval.sweep import PRESET_DIR, changed_lighting, list_presets, load_sweep, plan_sweep, run_sweep

    if args.list:
        for name, description in list_presets().items():
            print(f"{name:<22} {description}")
        print(f"(files in {PRESET_DIR}; copy one to change it)")
        return 0
    if not args.config:
        raise UserError("give a sweep config (a TOML file or a preset name; --list shows the presets)")
    config = load_sweep(args.config)
    plan = plan_sweep(config)
    print(f"{config.name}: {plan['cells']} cells; at most {plan['training_sets']} training sets and "
          f"{plan['test_sets']} test sets ({plan['renders']} renders) and {plan['trainings']} trainings, "
          "less what the store holds")
    if args.plan:
        return 0
    if not args.out:
        raise UserError("--out is required (the results folder)")
    if args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    doc = run_sweep(config, args.out, args.store, progress=not args.quiet, workers=args.workers)
    for e in changed_lighting(doc["rows"]):
        trained = "-" if e["trained"] is None else f"{e['trained']['pan_mae']:.2f}"
        changed = e["changed"]
        paper = "" if e["paper_pan"] is None else f" (paper {e['paper_pan']:.1f})"
        print(f"changed light, {e['inputs']}: pan {trained} under {e['trained_on']} -> {changed['pan_mae']:.2f} "
              f"under {', '.join(e['changed_lights'])}{paper}; pan<10 {changed['drr10']:.1%}, "
              f"pan<20 {changed['drr20']:.1%}")
    run = doc["cost"]["this_run"]
    built = doc["cost"]["built"]
    print(f"this run: {run['seconds']:.1f} s; "
          + ", ".join(f"{kind} {s['built']} built / {s['reused']} reused" for kind, s in run["steps"].items()))
    print("built, over all runs: " + ", ".join(f"{kind} {b['count']} ({b['seconds'] / 60:.1f} min"
                                              + (f", {b['renders']} renders" if b["renders"] else "") + ")"
                                              for kind, b in built.items()))
    print(f"results: {os.path.join(args.out, 'results.csv')}, results.json; plots: "
          + ", ".join(os.path.basename(p) for p in doc.get("plots", [])))
    return 0


def _add_protocol(sub) -> None:
    from stereohead.frontend.pattern import ANCHORS

    p = sub.add_parser(
        "protocol", help="the first paper's test protocols on renders (multi-user, new-user, changed-lighting, robot)",
        description="Render the paper's recordings as closely as the renderer can (Portrait View: 10 people at 2 m, "
                    "500 frames each under daylight and artificial light; Robot Scenario: 6 people at 2.5-4.5 m, "
                    "1000 frames each; 640x480), train on the estimator's own crops and score the full estimator; "
                    "prints the tables beside the paper's and writes tables.md and tables.json. Resumable.")
    p.add_argument("name", nargs="?", help="multi-user, new-user, changed-lighting or robot")
    p.add_argument("--out", help="results folder (tables of every protocol run into it)")
    p.add_argument("--fraction", type=float, default=1.0,
                   help="share of the paper's frames per person, for a quicker look (default 1: the paper's sizes)")
    p.add_argument("--recipe", default="paper",
                   help="comma-separated training recipes: paper (its perceptrons), recommended (the CNN recipe) "
                        "(default paper)")
    p.add_argument("--inputs", default="gray,depth,depth+gray", help="comma-separated pattern kinds "
                                                                      "(default gray,depth,depth+gray)")
    p.add_argument("--anchor", default=None, choices=ANCHORS,
                   help="depth anchor of the patterns (default median; percentile: the paper's nose tip)")
    p.add_argument("--detector", default=None,
                   help="head detector of the training crops and the estimator: disparity (the default) or skin "
                        "(the face's skin blob, as the paper's system found heads)")
    p.add_argument("--depth", default="stereo", choices=("stereo", "exact"),
                   help="the patterns' depth: stereo (the default) or exact (the renderer's; needs --scoring patterns)")
    p.add_argument("--scoring", default="estimator", choices=("estimator", "patterns"),
                   help="score the full estimator on the test frames (the default), or the model on the test "
                        "frames' own patterns")
    p.add_argument("--render", action="append", default=[], metavar="KEY=VALUE",
                   help="a render setting other than the protocol's, e.g. resolution=320x240 or spp=64 (repeatable)")
    p.add_argument("--train", action="append", default=[], metavar="KEY=VALUE",
                   help="a training setting on top of the recipe's, e.g. standardize=false or epochs=60 (repeatable)")
    p.add_argument("--list", action="store_true", help="list the protocols and exit")
    _add_store_flags(p)
    p.set_defaults(func=_cmd_protocol)


def settings(items: list[str], flag: str) -> dict:
    """``KEY=VALUE`` strings as a dict: whole numbers, numbers, true / false, else text.

    The parsing of the ``--render`` and ``--train`` flags of ``stereohead protocol``
    (and of the benchmarks that take the same flags).

    Parameters
    ----------
    items : list of str
        ``KEY=VALUE`` strings; dashes in a key become underscores (``head-detail=test``
        sets ``head_detail``), a later key wins.
    flag : str
        The flag the strings came from, named in the error.

    Returns
    -------
    dict
        Key to value: ``true`` / ``false`` (any case) a bool, else an int if the value
        is a whole number, a float if it is a number, else the text.

    Raises
    ------
    ValueError
        An item without ``=`` or without a key.
    """
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise UserError(f"{flag} takes KEY=VALUE, got {item!r}")
        if value.lower() in ("true", "false"):
            out[key.replace("-", "_")] = value.lower() == "true"
            continue
        for kind in (int, float, str):  # the setting's own check names a value of the wrong kind
            try:
                out[key.replace("-", "_")] = kind(value)
                break
            except ValueError:
                continue
    return out


def _cmd_protocol(args) -> int:
    from stereohead.eval.protocol import COLLECTIONS, PROTOCOLS, format_tables, run_protocol

    if args.list:
        for name, (collection, _test, title) in PROTOCOLS.items():
            c = COLLECTIONS[collection]
            print(f"{name:<18} {title}: {c.people} people x {c.frames} frames x {len(c.lighting)} light(s)")
        return 0
    if not args.name:
        raise UserError("name a protocol (--list shows them)")
    if not args.out:
        raise UserError("--out is required (the results folder)")
    if args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    doc = run_protocol(args.name, args.out, fraction=args.fraction, render=settings(args.render, "--render"),
                       train=settings(args.train, "--train"), detector=args.detector, depth=args.depth,
                       scoring=args.scoring,
                       recipes=tuple(r for r in args.recipe.split(",") if r),
                       inputs=tuple(k for k in args.inputs.split(",") if k), anchor=args.anchor,
                       store_dir=args.store, progress=not args.quiet, workers=args.workers)
    print(format_tables([doc]))
    seconds = doc["cost"]["this_run_seconds"]
    print(f"tables: {os.path.join(args.out, 'tables.md')}, tables.json; this run {seconds:.1f} s")
    return 0


def add_commands(sub) -> None:
    """``sweep`` and ``protocol`` on the subparsers ``sub``."""
    _add_sweep(sub)
    _add_protocol(sub)
