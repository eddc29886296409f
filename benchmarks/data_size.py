r"""New-user error against the amount of training data: how far more renders would go.

Usage::

    python benchmarks/data_size.py --train T-truth --new-users N-truth --sizes 1250,2500,5000
    python benchmarks/data_size.py --train T-truth --new-users N-truth --kind gray --network cnn \
        --optimizer adam --lr 0.002 --shift 2
    python benchmarks/data_size.py --train W-truth W-jitter --paired --new-users N-truth --sizes 1000,3000 ...

For each size N, trains on the first N patterns of ``--train`` (renders are drawn
independently, so the first N are a fair sample of people, poses and lights) with
the flags of ``stereohead train`` (default validation split: 20 % of the
identities held out; ``--mirror`` on unless ``--no-mirror``),
and prints the MAE per angle on ``--new-users``. With ``--paired`` the ``--train`` sets are
crops of the same renders (``stereohead patterns W`` and ``--crop jitter``, as the recommended
model's recipe trains on both): N counts renders, and the first N patterns of each set train
together. The figures go to
``OUT/data_size.json`` and a log-log plot of pan and tilt MAE against N to
``OUT/data_size.png``, both rewritten after each size. Rerun with the same flags (more sizes
allowed, the pattern sets grown since), it resumes: a size already in the JSON is kept where
the training configuration, the new-user sets and its N training labels are the same, and a
size stopped while it trained goes on from its last epoch (``OUT/checkpoint-N.pt``,
:mod:`stereohead.train.checkpoint`).
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

import numpy as np

from stereohead.cli.train import add_train_config_flags, train_config_from_args
from stereohead.train.core import evaluate, train_pose_model
from stereohead.train.data import load_pattern_sets


def plot(rows: list[dict], path: Path, title: str) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    n = [r["n_patterns"] for r in rows]
    for angle in ("pan", "tilt"):
        ax.plot(n, [r["mae"][angle] for r in rows], marker="o", label=angle)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("training renders")
    ax.set_ylabel("new-user MAE (deg)")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def labels_digest(pose: np.ndarray, identity: np.ndarray) -> str:
    """Digest of a size's training labels: a kept row must have trained on the same samples."""
    h = hashlib.sha256(np.ascontiguousarray(pose, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(identity, dtype=np.int64).tobytes())
    return h.hexdigest()[:16]


def kept_rows(path: Path, config: dict, new_users: list[str]) -> dict[int, dict]:
    """Rows of an earlier run at ``path`` that this run may keep, by N (none if it differs in setup)."""
    if not path.is_file():
        return {}
    earlier = json.loads(path.read_text())
    if earlier.get("config") != json.loads(json.dumps(config)) or earlier.get("new_users") != new_users:
        return {}
    return {r["n_patterns"]: r for r in earlier.get("rows", []) if "labels" in r}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--train", nargs="+", required=True, metavar="PATTERNS")
    ap.add_argument("--new-users", nargs="+", required=True, metavar="PATTERNS")
    ap.add_argument("--sizes", default="1250,2500,5000")
    ap.add_argument("--kind", default="depth+gray")
    ap.add_argument("--out", default="results/data-size")
    ap.add_argument("--paired", action="store_true",
                    help="the --train sets are crops of the same renders: N renders take N patterns of each")
    add_train_config_flags(ap, mirror_by_default=True)
    args = ap.parse_args()

    sizes = sorted(int(v) for v in args.sizes.split(",") if v)
    sets = [load_pattern_sets([p], args.kind)[0] for p in args.train] if args.paired else \
        [load_pattern_sets(args.train, args.kind)[0]]
    new, _ = load_pattern_sets(args.new_users, args.kind)
    available = min(len(t["pose"]) for t in sets)
    if sizes[-1] > available:
        ap.error(f"--sizes asks for {sizes[-1]} patterns; --train has {available} detected ones")
    config = train_config_from_args(args, inputs=args.kind)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    earlier = kept_rows(out / "data_size.json", config.to_dict(), args.new_users)
    rows = []
    for n in sizes:
        patterns, pose, identity = (np.concatenate([t[k][:n] for t in sets]) for k in ("patterns", "pose", "identity"))
        labels = labels_digest(pose, identity)
        if n in earlier and earlier[n]["labels"] == labels:
            rows.append(earlier[n])
            print(f"{n} renders: kept from the earlier run", flush=True)
        else:
            checkpoint = out / f"checkpoint-{n}.pt"  # a stopped size goes on from its last epoch
            model = train_pose_model(patterns, pose, identity, config, checkpoint=checkpoint)
            checkpoint.unlink()
            result = evaluate(model, new["patterns"], new["pose"])
            rows.append({"n_patterns": n, "n_identities": int(len(np.unique(identity))), "labels": labels,
                         "mae": result["mae"], "seconds": model.metadata["training"]["seconds"]})
        print(f"{n} renders: new-user MAE " + ", ".join(f"{a} {v:.1f}" for a, v in rows[-1]["mae"].items())
              + f" deg ({rows[-1]['seconds']:.0f} s)", flush=True)
        (out / "data_size.json").write_text(json.dumps({"config": config.to_dict(), "train": args.train,
                                                        "new_users": args.new_users, "rows": rows}, indent=1))
        plot(rows, out / "data_size.png", f"{args.network}, {args.kind}")
    print(f"written: {out / 'data_size.json'}, {out / 'data_size.png'}")


if __name__ == "__main__":
    main()
