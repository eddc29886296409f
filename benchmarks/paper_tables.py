r"""The first paper's Tables 1 and 2 on rendered patterns: multi-user and new-user errors.

Usage::

    python benchmarks/paper_tables.py --train T-truth --new-users N-truth
    python benchmarks/paper_tables.py --train T-truth --new-users N-truth --network cnn \
        --optimizer adam --lr 0.002 --shift 2 --out results/cnn

For each input kind (gray, depth, depth+gray) two models are trained with the
same :class:`TrainConfig` (the flags of ``stereohead train``; ``--mirror`` on by
default, ``--no-mirror`` turns it off; no validation split):

* **multi-user** (the paper's "multi-user" test): trained on a random 80 % of the
  frames of every identity of ``--train``, tested on the other 20 % of those
  identities' frames (drawn with ``--seed``);
* **new user**: trained on all of ``--train``, tested on ``--new-users``, whose
  identities the training never saw.

Printed and written to ``OUT/tables.json`` and ``OUT/tables.md``: mean absolute
pan / tilt error per kind and test beside the paper's Table 1, and the share of
pan estimates within 10 and 20 degrees beside its Table 2 (depth+gray). A plot of
the new-user pan error against the true pan goes to ``OUT/pan_error.png``.

The paper's figures come from real people's free head motion (sequences), whose
poses gather near frontal; these patterns have poses drawn uniformly over
+-90 deg pan, which makes every error larger for the same skill (guessing 0 gives
45 deg here). Its multi-user test shares sequences between training and test,
so neighbouring, near-identical frames sit on both sides; here the frames are
independent random poses.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from stereohead.cli.train import add_train_config_flags, train_config_from_args
from stereohead.eval.paper import PAPER
from stereohead.model.metrics import angle_errors
from stereohead.train.config import TrainConfig
from stereohead.train.core import train_pose_model
from stereohead.train.data import load_pattern_sets

# the paper's figures, once, in stereohead.eval.paper
PAPER_TABLE1 = {kind: {"multi-user": PAPER[("portrait", "multi-user")][kind],
                       "new user": PAPER[("portrait", "new-user")][kind]} for kind in ("gray", "depth", "depth+gray")}
#: Table 2: pan within 10 and 20 degrees (depth+gray).
PAPER_TABLE2 = {"multi-user": PAPER[("portrait", "multi-user")]["drr"],
                "new user": PAPER[("portrait", "new-user")]["drr"]}
KINDS = ("gray", "depth", "depth+gray")


def frame_split(identities: np.ndarray, share: float, seed: int) -> np.ndarray:
    """Boolean test mask holding out ``share`` of every identity's frames (at least one each)."""
    rng = np.random.default_rng([seed, 0x4D55])
    test = np.zeros(len(identities), bool)
    for ident in np.unique(identities):
        rows = np.flatnonzero(identities == ident)
        k = max(1, int(round(share * len(rows)))) if len(rows) > 1 else 0
        test[rng.permutation(rows)[:k]] = True
    return test


def summary(errors: np.ndarray) -> dict:
    a = np.abs(errors)
    return {"n": int(len(a)), "pan_mae": float(a[:, 0].mean()), "tilt_mae": float(a[:, 1].mean()),
            "roll_mae": float(a[:, 2].mean()), "pan_within10": float(np.mean(a[:, 0] <= 10)),
            "pan_within20": float(np.mean(a[:, 0] <= 20))}


def run_kind(kind: str, train_dirs: list[str], new_dirs: list[str], config: TrainConfig, seed: int,
             progress: bool) -> tuple[dict, np.ndarray, np.ndarray]:
    train, _ = load_pattern_sets(train_dirs, kind)
    new, _ = load_pattern_sets(new_dirs, kind)
    held = frame_split(train["identity"], 0.2, seed)
    multi = train_pose_model(train["patterns"][~held], train["pose"][~held], train["identity"][~held],
                             config, progress=progress)
    multi_err = angle_errors(multi.predict(train["patterns"][held]), train["pose"][held])
    model = train_pose_model(train["patterns"], train["pose"], train["identity"], config, progress=progress)
    new_err = angle_errors(model.predict(new["patterns"]), new["pose"])
    result = {"multi-user": summary(multi_err), "new user": summary(new_err),
              "n_train_identities": int(len(np.unique(train["identity"]))),
              "n_new_identities": int(len(np.unique(new["identity"])))}
    return result, new["pose"][:, 0], new_err[:, 0]


def markdown(results: dict, config: TrainConfig) -> str:
    lines = [f"network {config.network}, optimizer {config.optimizer}, lr {config.lr}, epochs {config.epochs}, "
             f"mirror {config.mirror}, shift {config.shift}", "",
             "| Inputs | multi-user pan / tilt | paper | new user pan / tilt | paper |", "|---|---|---|---|---|"]
    for kind, r in results.items():
        m, n = r["multi-user"], r["new user"]
        pm, pn = PAPER_TABLE1[kind]["multi-user"], PAPER_TABLE1[kind]["new user"]
        lines.append(f"| {kind} | {m['pan_mae']:.1f} / {m['tilt_mae']:.1f} | {pm[0]} / {pm[1]} | "
                     f"{n['pan_mae']:.1f} / {n['tilt_mae']:.1f} | {pn[0]} / {pn[1]} |")
    lines += ["", "| Pan within 10 / 20 deg | ours | paper (depth+gray) |", "|---|---|---|"]
    for kind, r in results.items():
        for test in ("multi-user", "new user"):
            s, p = r[test], PAPER_TABLE2[test]
            lines.append(f"| {kind}, {test} | {100 * s['pan_within10']:.1f} % / {100 * s['pan_within20']:.1f} % | "
                         f"{100 * p[0]:.1f} % / {100 * p[1]:.1f} % |")
    return "\n".join(lines) + "\n"


def plot_pan_error(curves: dict, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    bins = np.linspace(-90, 90, 13)
    centres = (bins[:-1] + bins[1:]) / 2
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for kind, (pan, err) in curves.items():
        which = np.clip(np.digitize(pan, bins) - 1, 0, len(centres) - 1)
        mae = [np.abs(err[which == b]).mean() if np.any(which == b) else np.nan for b in range(len(centres))]
        ax.plot(centres, mae, marker="o", label=kind)
    ax.set_xlabel("true pan (deg)")
    ax.set_ylabel("new-user pan MAE (deg)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train", nargs="+", required=True, metavar="PATTERNS")
    ap.add_argument("--new-users", nargs="+", required=True, metavar="PATTERNS")
    ap.add_argument("--out", default="results/paper-tables")
    ap.add_argument("--kinds", default=",".join(KINDS))
    add_train_config_flags(ap, mirror_by_default=True)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()

    kinds = [k for k in args.kinds.split(",") if k]
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown:
        ap.error(f"unknown kinds {unknown}; choose from {', '.join(KINDS)}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results, curves = {}, {}
    for kind in kinds:
        config = train_config_from_args(args, inputs=kind, val_identities=0)
        results[kind], pan, err = run_kind(kind, args.train, args.new_users, config, args.seed, not args.quiet)
        results[kind]["config"] = config.to_dict()
        curves[kind] = (pan, err)
        r = results[kind]
        print(f"{kind}: multi-user pan/tilt {r['multi-user']['pan_mae']:.1f}/{r['multi-user']['tilt_mae']:.1f}, "
              f"new user {r['new user']['pan_mae']:.1f}/{r['new user']['tilt_mae']:.1f} deg", flush=True)
    text = markdown(results, config)
    print(text)
    (out / "tables.md").write_text(text)
    (out / "tables.json").write_text(json.dumps({"train": args.train,
                                                 "new_users": args.new_users, "results": results}, indent=1))
    plot_pan_error(curves, out / "pan_error.png")
    print(f"written: {out / 'tables.md'}, {out / 'tables.json'}, {out / 'pan_error.png'}")


if __name__ == "__main__":
    main()
