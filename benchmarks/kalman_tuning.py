"""Choose the Kalman filter's noise levels on rendered sequences of *training* people.

Runs the estimator once per sequence frame (front end and network), keeping each
frame's own angles, then replays them through :class:`stereohead.runtime.tracking.PoseFilter`
for every (acceleration, measurement) pair of the grid: MAE per angle and the
frame-to-frame pan jitter, with and without the filter. The angles are filtered
independently, so each angle's best pair is chosen on its own MAE; the three pairs
become :class:`~stereohead.runtime.tracking.FilterSettings`' default. Never run it on
test people.

    python benchmarks/kalman_tuning.py TSEQ --model M
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

from stereohead import Estimator
from stereohead.data.renders import open_dataset
from stereohead.runtime.tracking import FilterSettings, PoseFilter


def _replay(raw: np.ndarray, sequence: np.ndarray, settings: FilterSettings | None) -> np.ndarray:
    if settings is None:
        return raw
    out = np.full_like(raw, np.nan)
    f, last = PoseFilter(settings), None
    for i, (z, seq) in enumerate(zip(raw, sequence)):
        if seq != last:
            f.reset()
            last = seq
        o = f.update(None if np.isnan(z).any() else z)
        if o.angles is not None:
            out[i] = o.angles
    return out


def _figures(est: np.ndarray, truth: np.ndarray, sequence: np.ndarray) -> tuple[np.ndarray, float, int]:
    ok = np.isfinite(est[:, 0])
    mae = np.mean(np.abs(est[ok] - truth[ok]), axis=0)
    same = (sequence[1:] == sequence[:-1]) & ok[1:] & ok[:-1]
    jitter = float(np.mean(np.abs(np.diff(est[:, 0]))[same]))
    return mae, jitter, int(ok.sum())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("datasets", nargs="+", help="rendered sequences (--sampler sequence) of training identities")
    ap.add_argument("--model", default=None, help="model folder (default: the recommended model)")
    ap.add_argument("--accelerations", default="100,200,400,600,1000,2000", help="deg/s^2")
    ap.add_argument("--measurements", default="2,4,6,9,13", help="deg")
    ap.add_argument("--fps", type=float, default=25.0)
    args = ap.parse_args()
    raws, truths, seqs = [], [], []
    for k, path in enumerate(args.datasets):
        ds = open_dataset(path)
        est = Estimator.load(args.model, ds, filter=False)
        for i in range(len(ds)):
            s = ds[i]
            raws.append(est.process(s.left, s.right).raw)
            truths.append(s.pose)
            seqs.append(k * 10 ** 6 + s.sequence)
    raw, truth, seq = np.array(raws), np.array(truths, np.float64), np.array(seqs)
    mae, jitter, n = _figures(raw, truth, seq)
    print(f"{len(raw)} frames, {len(set(seqs))} sequences; no filter: {n} answered, MAE pan / tilt / roll "
          f"{mae[0]:.2f} / {mae[1]:.2f} / {mae[2]:.2f}, pan jitter {jitter:.2f} deg/frame")
    print(f"{'accel':>7} {'meas':>5} {'answered':>9} {'pan':>6} {'tilt':>6} {'roll':>6} {'jitter':>7}")
    best: list = [None, None, None]  # per angle: (MAE, acceleration, measurement)
    for a, m in itertools.product(map(float, args.accelerations.split(",")), map(float, args.measurements.split(","))):
        mae, jitter, n = _figures(_replay(raw, seq, FilterSettings(a, m, args.fps)), truth, seq)
        print(f"{a:>7g} {m:>5g} {n:>9} {mae[0]:>6.2f} {mae[1]:>6.2f} {mae[2]:>6.2f} {jitter:>7.2f}")
        for k in range(3):
            if best[k] is None or mae[k] < best[k][0]:
                best[k] = (mae[k], a, m)
    # The filter treats the angles independently, so each angle's best pair is the best for that angle.
    for name, (err, a, m) in zip(("pan", "tilt", "roll"), best):
        print(f"best for {name}: acceleration {a:g} deg/s^2, measurement {m:g} deg ({err:.2f} deg)")
    chosen = FilterSettings(tuple(b[1] for b in best), tuple(b[2] for b in best), args.fps)
    mae, jitter, n = _figures(_replay(raw, seq, chosen), truth, seq)
    print(f"per angle {chosen.acceleration} / {chosen.measurement}: MAE pan / tilt / roll {mae[0]:.2f} / "
          f"{mae[1]:.2f} / {mae[2]:.2f}, pan jitter {jitter:.2f} deg/frame")


if __name__ == "__main__":
    main()
