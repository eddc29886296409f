#!/usr/bin/env bash
# Same bytes before and after a change that should not change behaviour: a 40-pair render
# (daylight and neon, 320x240 and 640x480), its patterns (truth and detector crops), a small
# model trained on them, its predictions and the full estimator's rows, each as a SHA-256.
#
#   bash benchmarks/same_bytes.sh REPO OUT > hashes.txt
#
# REPO is a checkout with its .venv (bash .ci/install); run it on the commit before and the
# commit after, then diff the two outputs. The estimator's CSV is hashed without its ms
# column (timings differ from run to run).
set -euo pipefail
REPO=$(cd "$1" && pwd); OUT=$2
B=$REPO/.venv/bin/stereohead; PY=$REPO/.venv/bin/python
rm -rf "$OUT"; mkdir -p "$OUT"; cd "$OUT"
for res in 320x240 640x480; do
  $B render --n 20 --out r$res --lighting daylight,neon --resolution $res --identities 0:6 --shard-size 10 \
      --workers 2 --quiet >&2
  $B patterns r$res --out p$res-truth --workers 2 --quiet >&2
  $B patterns r$res --out p$res-det --crop detector --workers 2 --quiet >&2
done
$B train --inputs depth+gray --data p320x240-truth p640x480-truth --out model --epochs 5 --val-identities 0 \
    --threads 1 --quiet >&2
for res in 320x240 640x480; do $B estimate r$res --model model --out est$res.csv --quiet >&2; done
"$PY" - <<'PY'
import csv
import hashlib
from pathlib import Path

try:  # the public face, or the module paths before it existed
    from stereohead import load_model, open_patterns
except ImportError:
    from stereohead.models import load_model
    from stereohead.patterns import open_patterns

model = load_model("model")
for name in ("p320x240-truth", "p320x240-det", "p640x480-truth", "p640x480-det"):
    pred = model.predict(open_patterns(name, kind="depth+gray").arrays()["patterns"])
    print(hashlib.sha256(pred.tobytes()).hexdigest(), f"predictions of {name}")
for f in sorted(Path(".").glob("est*.csv")):
    rows = [{k: v for k, v in r.items() if k != "ms"} for r in csv.DictReader(f.open())]
    print(hashlib.sha256(repr(rows).encode()).hexdigest(), f"{f} without ms ({len(rows)} rows)")
PY
for d in r320x240 r640x480 p320x240-truth p320x240-det p640x480-truth p640x480-det; do
  sha256sum $d/shards/*
done
sha256sum model/model.safetensors
