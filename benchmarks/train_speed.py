"""Training and inference speed of the pose networks (and where they converge).

Usage::

    python benchmarks/train_speed.py                          # 50,000 synthetic depth+gray patterns
    python benchmarks/train_speed.py --data data/train-patterns-truth
    python benchmarks/train_speed.py --n 10000 --epochs 10 --joint
    python benchmarks/train_speed.py --model models/cnn --data data/newuser-patterns   # time a trained model

Trains all three angle networks with the default :class:`TrainConfig` (or the
flags) on ``--data`` pattern datasets, or else on ``--n`` synthetic patterns of
the real size (:func:`stereohead.train.synthetic.synthetic_patterns`, ``--identities``
identities, 20% of them held out), and reports the wall time (target: < 3 min for
50,000 patterns on two cores), patterns per second, and the validation MAE on the
held-out identities. Then times :meth:`PoseModel.predict` on one pattern and on a
batch of 1000 (median of repeated calls, ms), and the exported ONNX graph in
onnxruntime if it is installed. With ``--model`` it trains nothing and times that
model (its test-time averaging included). The load average is printed: other jobs on the
machine slow every figure down.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np
import torch

from stereohead.model.loading import load_model
from stereohead.train.config import TrainConfig
from stereohead.train.core import train_pose_model
from stereohead.train.data import load_pattern_sets
from stereohead.train.export import export_onnx
from stereohead.train.synthetic import synthetic_patterns


def median_ms(fn, repeats: int, budget_s: float = 20.0) -> float:
    """Median wall time of ``fn`` over ``repeats`` calls, fewer (at least 3) past ``budget_s`` seconds."""
    fn()  # warm-up: first-call allocations
    times = []
    while len(times) < repeats and (len(times) < 3 or sum(times) < budget_s):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


def load_average() -> str:
    return " ".join(f"{v:.1f}" for v in os.getloadavg())


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", nargs="*", default=[], help="pattern datasets (default: synthetic patterns)")
    ap.add_argument("--n", type=int, default=50_000, help="synthetic patterns")
    ap.add_argument("--identities", type=int, default=80, help="synthetic identities")
    ap.add_argument("--inputs", default="depth+gray")
    ap.add_argument("--epochs", type=int, default=None, help="default: TrainConfig's")
    ap.add_argument("--joint", action="store_true")
    ap.add_argument("--threads", type=int, default=None, help="default: TrainConfig's")
    ap.add_argument("--model", default=None, metavar="MODEL_DIR", help="time this trained model; train nothing")
    args = ap.parse_args(argv)
    given = {k: v for k, v in (("epochs", args.epochs), ("threads", args.threads)) if v is not None}
    trained = load_model(args.model) if args.model else None
    inputs = trained.inputs if trained else args.inputs
    config = TrainConfig(inputs=inputs, joint=args.joint, **given)
    print(f"cores {os.cpu_count()}, load average {load_average()}; torch {torch.__version__}")

    t = time.perf_counter()
    if args.data:
        arrays, _ = load_pattern_sets(args.data, inputs)
        what = f"{len(arrays['patterns'])} detected patterns of {', '.join(args.data)}"
    else:
        arrays = synthetic_patterns(args.n, kind=inputs, n_identities=args.identities, seed=1)
        what = f"{args.n} synthetic patterns, {args.identities} identities"
    print(f"data: {what} ({time.perf_counter() - t:.1f} s to make/load)")

    if trained:
        print(f"model: {trained!r} from {args.model}")
        time_inference(trained, arrays["patterns"], config.threads)
        return
    model = train_pose_model(arrays["patterns"], arrays["pose"], arrays["identity"], config, progress=True)
    info = model.metadata["training"]
    seconds = info["seconds"]
    print(f"config: {config.to_dict()}")
    print(f"training: {info['epochs_run']} epochs, {info['n_train']} training patterns in {seconds:.1f} s "
          f"({seconds / 60:.2f} min, target < 3 min); {info['n_train'] * info['epochs_run'] / seconds:.0f} patterns/s")
    v = info["validation"]
    if v:
        print(f"validation ({v['n']} patterns, {len(v['identities'])} unseen identities): MAE "
              + ", ".join(f"{a} {v['mae'][a]:.2f}" for a in v["mae"]) + " deg; RMSE "
              + ", ".join(f"{a} {v['rmse'][a]:.2f}" for a in v["rmse"]) + " deg")
    curve = [row["val_mae"]["pan"] for row in info["history"] if "val_mae" in row]
    if curve:
        print("pan MAE by epoch: " + " ".join(f"{m:.1f}" for m in curve[::max(1, len(curve) // 10)]))

    time_inference(model, arrays["patterns"], config.threads)


def time_inference(model, patterns: np.ndarray, threads: int) -> None:
    """Median PyTorch (and onnxruntime) times of one pattern and of a batch of 1000."""
    one, batch = patterns[:1], patterns[:1000]
    torch.set_num_threads(threads)
    print(f"inference (PyTorch, {threads} thread(s)): one pattern {median_ms(lambda: model.predict(one), 500):.3f} ms, "
          f"batch of {len(batch)} {median_ms(lambda: model.predict(batch), 30):.2f} ms")
    try:
        import onnxruntime
    except ModuleNotFoundError:
        print("onnxruntime not installed: no ONNX timing")
    else:
        with tempfile.TemporaryDirectory() as tmp:
            result = export_onnx(model, os.path.join(tmp, "model.onnx"))
            options = onnxruntime.SessionOptions()
            options.intra_op_num_threads = threads
            session = onnxruntime.InferenceSession(str(result["path"]), options, providers=["CPUExecutionProvider"])
        run = lambda x: session.run(None, {"patterns": x})  # noqa: E731
        print(f"inference (onnxruntime, {threads} thread(s)): one pattern {median_ms(lambda: run(one), 500):.3f} ms, "
              f"batch of {len(batch)} {median_ms(lambda: run(batch), 30):.2f} ms; "
              f"max difference to PyTorch {result['max_abs_diff_deg']:.1e} deg")
    print(f"load average at the end {load_average()}")


if __name__ == "__main__":
    main()
