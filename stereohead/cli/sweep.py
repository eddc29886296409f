"""The ``sweep`` command: lighting-robustness grids over training light, test light, lux and input kind."""

from __future__ import annotations

import os


def _add_sweep(sub) -> None:
    p = sub.add_parser(
        "sweep", help="train under some light, score the full estimator under others (a grid from a TOML file)",
        description="Run a lighting-robustness sweep: every cell renders what it needs, builds patterns, trains "
                    "and runs the full estimator on unseen people. Reuses what its store holds (by settings), "
                    "carries on after an interruption, and writes results.json, results.csv and PNGs to --out.")
    p.add_argument("config", nargs="?", help="sweep TOML file, or the name of a shipped preset (see --list)")
    p.add_argument("--out", help="results folder")
    p.add_argument("--store", default=None, metavar="DIR",
                   help="where renders, patterns, models and scores are kept (default OUT/store); share one "
                        "between sweeps to reuse what they built")
    p.add_argument("--list", action="store_true", help="list the shipped preset configs and exit")
    p.add_argument("--plan", action="store_true", help="print what the sweep builds at most, and exit")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="processes of the pattern builds (default: the number of CPU cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args) -> int:
    from stereohead.eval.sweep import PRESET_DIR, changed_lighting, list_presets, load_sweep, plan_sweep, run_sweep

    if args.list:
        for name, description in list_presets().items():
            print(f"{name:<22} {description}")
        print(f"(files in {PRESET_DIR}; copy one to change it)")
        return 0
    if not args.config:
        raise ValueError("give a sweep config (a TOML file or a preset name; --list shows the presets)")
    config = load_sweep(args.config)
    plan = plan_sweep(config)
    print(f"{config.name}: {plan['cells']} cells; at most {plan['training_sets']} training sets and "
          f"{plan['test_sets']} test sets ({plan['renders']} renders) and {plan['trainings']} trainings, "
          "less what the store holds")
    if args.plan:
        return 0
    if not args.out:
        raise ValueError("--out is required (the results folder)")
    if args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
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


def add_commands(sub) -> None:
    """``sweep`` on the subparsers ``sub``."""
    _add_sweep(sub)
