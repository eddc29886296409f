"""A content-keyed store of the datasets, pattern sets, models and scores that experiments build.

Sweeps and protocols ask the store for what they need by its settings; the store
hands back what it already holds, resumes what an interrupted run left half
done, and builds the rest. Each artefact's *key* is a hash of the settings that
define it (a rendered dataset's is its manifest's settings and size), not of a
folder name, so a dataset rendered by hand with the same settings into any
folder under ``STORE/renders`` is found and used too.

::

    STORE/renders/KEY/     rendered datasets (stereohead render)
    STORE/patterns/KEY/    pattern datasets (stereohead patterns)
    STORE/models/KEY/      model folders (stereohead train)
    STORE/scores/KEY.json  the full estimator's figures on one dataset
    STORE/costs/KEY.json   what building each artefact took (seconds, renders)

Every artefact is written so that a crash leaves either nothing, a finished
artefact, or a resumable one (renders and patterns resume shard by shard; a model
or a score is written whole, atomically, when it is done).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from stereohead.data import storage
from stereohead.data.files import MANIFEST_NAME
from stereohead.errors import UserError

__all__ = ["content_key", "Step", "Store", "FrameSplit", "SCORE_VERSION"]

#: Bumped when what a score holds or how it is computed changes (old scores are then rebuilt).
SCORE_VERSION = 1


def content_key(settings) -> str:
    """A 16-hex-digit hash of JSON-able ``settings`` (key order and tuples against lists do not matter)."""
    text = json.dumps(settings, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _dataset_key(settings: dict, n: int) -> str:
    return content_key({"settings": storage.canonical(settings), "n": int(n)})


def _write_json(path: Path, data) -> None:
    storage.atomic_write(path, (json.dumps(data, indent=1) + "\n").encode(), prefix=".store-")


@dataclass(frozen=True)
class FrameSplit:
    """Every dataset's frames in two disjoint parts: ``test_share`` of them (a seeded draw) and the rest.

    The draw depends only on the number of frames and the seed, so datasets of one size
    hold out the same frame numbers.
    """

    test_share: float = 0.2
    seed: int = 0

    def __post_init__(self) -> None:
        if not 0 < self.test_share < 1:
            raise UserError(f"test_share must be in (0, 1), got {self.test_share}")

    def indices(self, n: int, part: str) -> np.ndarray:
        """The sorted frame numbers of ``part`` (``"train"`` or ``"test"``) among ``n`` frames."""
        if part not in ("train", "test"):
            raise ValueError(f"part must be train or test, got {part!r}")
        order = np.random.default_rng([self.seed, n]).permutation(n)
        test = np.zeros(n, bool)
        test[order[:max(1, round(n * self.test_share))]] = True
        return np.flatnonzero(test if part == "test" else ~test)

    def to_dict(self) -> dict:
        """JSON-able form (part of the keys of what is trained and scored on a split)."""
        return {"test_share": self.test_share, "seed": self.seed}


class _Frames:
    """Some frames of a rendered dataset, read as a dataset (what the estimator scoring needs)."""

    def __init__(self, ds, indices: np.ndarray):
        self._ds, self._indices = ds, [int(i) for i in indices]
        self.path, self.rig, self.manifest = ds.path, ds.rig, ds.manifest

    def require_full_frames(self, purpose: str) -> None:
        self._ds.require_full_frames(purpose)

    def __len__(self) -> int:
        return len(self._indices)

    def __getitem__(self, i: int):
        return self._ds[self._indices[i]]


@dataclass
class Step:
    """One artefact a run asked for: what it is, where, and what getting it cost this run.

    ``reused`` is True when the store already held it whole; ``seconds`` and
    ``renders`` are this run's work on it (0 when reused).
    """

    kind: str          # "render", "patterns", "train" or "score"
    key: str
    path: str
    reused: bool
    seconds: float = 0.0
    renders: int = 0


@dataclass
class Store:
    """The artefacts under ``root`` (see the module docstring for the layout).

    Parameters
    ----------
    root : path-like
        Created when missing. Several sweeps may share one store.
    progress : bool
        Progress bars of the renders, pattern builds, trainings and scoring.
    workers : int
        Processes of the pattern builds.
    """

    root: Path
    progress: bool = True
    workers: int = 1
    steps: list[Step] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        for sub in ("renders", "patterns", "models", "scores", "costs"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)

    # ------------------------------------------------------------------ bookkeeping

    def _record(self, step: Step) -> Step:
        self.steps.append(step)
        if not step.reused:
            cost_file = self.root / "costs" / f"{step.key}.json"
            before = self.build_cost(step.key)
            total = {"kind": step.kind, "seconds": before["seconds"] + step.seconds,
                     "renders": before["renders"] + step.renders}
            _write_json(cost_file, total)
        return step

    def build_cost(self, key: str) -> dict:
        """What building the artefact ``key`` took over all runs: ``seconds`` and ``renders`` (0 if unknown)."""
        path = self.root / "costs" / f"{key}.json"
        if path.is_file():
            data = json.loads(path.read_text())
            return {"seconds": float(data.get("seconds", 0.0)), "renders": int(data.get("renders", 0))}
        return {"seconds": 0.0, "renders": 0}

    # ------------------------------------------------------------------ renders

    def find_dataset(self, key: str) -> Path | None:
        """The folder under ``renders/`` whose manifest has the settings and size of ``key`` (None: none)."""
        direct = self.root / "renders" / key
        candidates = [direct] + sorted(p for p in (self.root / "renders").iterdir()
                                       if p != direct and p.is_dir() and not p.name.endswith(".staging"))
        for folder in candidates:
            manifest = folder / MANIFEST_NAME
            if not manifest.is_file():
                continue
            try:
                m = json.loads(manifest.read_text())
            except (OSError, ValueError):
                continue
            if _dataset_key(m.get("settings", {}), m.get("n", -1)) == key:
                return folder
        return None

    def dataset(self, config) -> Path:
        """The rendered dataset of a :class:`~stereohead.render.config.RenderConfig` (``out`` is ignored).

        Found by its settings, resumed when incomplete, rendered when missing. A missing
        dataset starts from the shards of a smaller one with the same settings: sample i
        depends only on the settings, the seed and i, so those are its first samples.
        """
        from stereohead.data.renders import open_dataset
        from stereohead.render.runner import render_dataset, resolved_config

        config = resolved_config(config)
        key = _dataset_key(config.settings(), config.n)
        folder = self.find_dataset(key) or self.root / "renders" / key
        if (folder / MANIFEST_NAME).is_file() and open_dataset(folder).manifest.get("complete"):
            self._record(Step("render", key, str(folder), True))
            return folder
        if not folder.exists():
            self._start_from_smaller(config.settings(), config.n, folder)
        start = time.perf_counter()
        stats = render_dataset(config.replace(out=str(folder)), progress=self.progress)
        self._record(Step("render", key, str(folder), False, time.perf_counter() - start, stats["rendered"]))
        return folder

    def _start_from_smaller(self, settings: dict, n: int, folder: Path) -> None:
        """Link the shards of the largest smaller dataset with ``settings`` into the new ``folder``.

        Shard files are never changed once written (a redone shard replaces its file), so
        hard links share them safely; the manifest is copied, and the renderer extends it.
        """
        import shutil

        wanted = storage.canonical(settings)
        best, best_n = None, 0
        for manifest in (self.root / "renders").glob(f"*/{MANIFEST_NAME}"):
            if manifest.parent.name.endswith(".staging"):
                continue
            try:
                m = json.loads(manifest.read_text())
            except (OSError, ValueError):
                continue
            if storage.canonical(m.get("settings")) == wanted and best_n < int(m.get("n", 0)) < n:
                best, best_n = manifest.parent, int(m["n"])
        if best is None:
            return
        staging = folder.with_name(folder.name + ".staging")
        shutil.rmtree(staging, ignore_errors=True)
        (staging / "shards").mkdir(parents=True)
        for shard in (best / "shards").iterdir():
            os.link(shard, staging / "shards" / shard.name)
        shutil.copy2(best / MANIFEST_NAME, staging / MANIFEST_NAME)
        os.replace(staging, folder)

    def dataset_key(self, folder: str | os.PathLike) -> str:
        """The key of a rendered dataset folder, from its manifest."""
        m = json.loads((Path(folder) / MANIFEST_NAME).read_text())
        return _dataset_key(m["settings"], m["n"])

    # ------------------------------------------------------------------ patterns

    def patterns(self, dataset: str | os.PathLike, crop: str = "truth", stereo: dict | None = None,
                 box_errors: str | None = None, anchor: str | None = None, detector: str | None = None,
                 depth: str = "stereo") -> Path:
        """The pattern set of a rendered dataset (see :func:`stereohead.patterns.build.build_patterns`).

        ``anchor`` and ``detector`` (for ``crop="detector"``) None are the defaults.
        """
        from stereohead.frontend.detect import DEFAULT_DETECTOR
        from stereohead.frontend.pattern import DEFAULT_ANCHOR
        from stereohead.patterns.build import build_patterns

        request = {"source": self.dataset_key(dataset), "crop": crop, "stereo": stereo or {},
                   "box_errors": None if box_errors is None else Path(box_errors).read_text()}
        # the defaults keep the keys of sets made before these could be chosen
        if anchor not in (None, DEFAULT_ANCHOR):
            request["anchor"] = anchor
        if detector not in (None, DEFAULT_DETECTOR):
            request["detector"] = detector
        if depth != "stereo":
            request["depth"] = depth
        key = content_key(request)
        folder = self.root / "patterns" / key
        manifest = folder / MANIFEST_NAME
        if manifest.is_file() and json.loads(manifest.read_text()).get("complete"):
            self._record(Step("patterns", key, str(folder), True))
            return folder
        start = time.perf_counter()
        build_patterns(dataset, folder, crop=crop, stereo=stereo or None, box_errors=box_errors,
                       anchor=anchor or DEFAULT_ANCHOR, detector=detector or DEFAULT_DETECTOR, depth=depth,
                       workers=self.workers, progress=self.progress)
        self._record(Step("patterns", key, str(folder), False, time.perf_counter() - start))
        return folder

    # ------------------------------------------------------------------ models

    def model(self, pattern_dirs: Sequence[str | os.PathLike], config, split: FrameSplit | None = None) -> Path:
        """The model a :class:`~stereohead.train.config.TrainConfig` trains on ``pattern_dirs``.

        With ``split`` it trains on the ``"train"`` part of each set's frames only.
        """
        from stereohead.model.folder import METADATA_NAME

        request = {"patterns": [Path(p).name for p in pattern_dirs], "train": config.to_dict()}
        if split is not None:
            request["split"] = split.to_dict()
        key = content_key(request)
        folder = self.root / "models" / key
        if (folder / METADATA_NAME).is_file():
            self._record(Step("train", key, str(folder), True))
            return folder
        from stereohead.train.checkpoint import CHECKPOINT_NAME
        from stereohead.train.core import train_pose_model
        from stereohead.train.data import load_pattern_sets
        from stereohead.train.io import save_model

        start = time.perf_counter()
        if split is None:
            arrays, sources = load_pattern_sets(pattern_dirs, config.inputs)
        else:
            arrays, sources = _split_pattern_sets(pattern_dirs, config.inputs, split)
        # beside the model's folder, which the finished model replaces: a stopped step goes on from it
        checkpoint = folder.with_name(f"{key}.{CHECKPOINT_NAME}")
        model = train_pose_model(arrays["patterns"], arrays["pose"], arrays["identity"], config, sources=sources,
                                 progress=self.progress, checkpoint=checkpoint)
        save_model(model, folder, overwrite=True)
        checkpoint.unlink(missing_ok=True)
        self._record(Step("train", key, str(folder), False, time.perf_counter() - start))
        return folder

    # ------------------------------------------------------------------ scores

    def score(self, dataset: str | os.PathLike, model_dir: str | os.PathLike | None = None, *,
              method: str = "network", filter: bool = False, split: FrameSplit | None = None,
              detector: str | None = None) -> dict:
        """The full estimator's figures on a rendered dataset (:func:`stereohead.eval.frames.summarize_frames`).

        ``model_dir`` is a model folder (``method="network"``); ``method="cog"``
        needs none. The estimator runs with its own detection and crops, the Kalman
        filter on or off; with ``split``, on the ``"test"`` part of the frames only; ``detector``
        None is the estimator's default head detector.
        """
        from stereohead.data.renders import open_dataset
        from stereohead.eval.frames import run_estimator_on, summarize_frames
        from stereohead.frontend.detect import DEFAULT_DETECTOR
        from stereohead.runtime.estimator import Estimator

        model_key = None if model_dir is None else _model_key(model_dir)
        request = {"dataset": self.dataset_key(dataset), "model": model_key, "method": method,
                   "filter": bool(filter), "version": SCORE_VERSION}
        if split is not None:
            request["split"] = split.to_dict()
        if detector not in (None, DEFAULT_DETECTOR):
            request["detector"] = detector
        key, path, cached = self._cached_score(request)
        if cached is not None:
            return cached
        start = time.perf_counter()
        messages: list[str] = []
        ds = open_dataset(dataset)
        if split is not None:
            ds = _Frames(ds, split.indices(len(ds), "test"))
        records = run_estimator_on(
            lambda rig: Estimator.load(model_dir, rig, method=method, filter=filter, report=messages.append,
                                       detector=detector or DEFAULT_DETECTOR),
            [ds], progress=self.progress)
        result = summarize_frames(records)
        result["messages"] = sorted(set(messages))
        _write_json(path, _finite(storage.canonical(result)))
        self._record(Step("score", key, str(path), False, time.perf_counter() - start))
        return json.loads(path.read_text())

    def _cached_score(self, request: dict) -> tuple[str, Path, dict | None]:
        """The key and file of a score, and the score when the store holds it (recorded as reused)."""
        key = content_key(request)
        path = self.root / "scores" / f"{key}.json"
        if not path.is_file():
            return key, path, None
        self._record(Step("score", key, str(path), True))
        return key, path, json.loads(path.read_text())

    def pattern_score(self, pattern_dir: str | os.PathLike, model_dir: str | os.PathLike, *,
                      split: FrameSplit | None = None) -> dict:
        """A model's figures on a pattern set's own crops, without the estimator (e.g. exact-depth patterns).

        The same keys as :meth:`score`: ``pan_mae`` ... over the patterns with a head,
        ``drr10`` and ``drr20`` over all frames (a frame without a head is a miss),
        ``detection_rate`` the share whose crop is on the true head (IoU >= 0.5, as the
        estimator's), ``n_frames`` and ``n_answered``.
        """
        from stereohead.data.patterns import open_patterns
        from stereohead.data.renders import open_dataset
        from stereohead.eval.frames import IOU_FOUND
        from stereohead.frontend.detect.base import box_iou
        from stereohead.model.loading import load_model
        from stereohead.model.metrics import angle_errors

        request = {"patterns": Path(pattern_dir).name, "model": _model_key(model_dir), "version": SCORE_VERSION}
        if split is not None:
            request["split"] = split.to_dict()
        key, path, cached = self._cached_score(request)
        if cached is not None:
            return cached
        start = time.perf_counter()
        model = load_model(model_dir)
        ds = open_patterns(pattern_dir, kind=model.inputs)
        a = ds.arrays()
        keep = np.ones(len(a["patterns"]), bool) if split is None else np.isin(
            a["source_index"], split.indices(len(ds), "test"))
        found = a["detected"][keep]
        errors = angle_errors(model.predict(a["patterns"][keep][found]), a["pose"][keep][found].astype(np.float64))
        n = int(keep.sum())
        source = open_dataset(ds.source["path"])
        truth = np.concatenate([storage.read_shard(source.path / rec["file"], fields=("head_box",))["head_box"]
                                for rec in source.shard_records])  # the boxes only, not the images
        on_head = [box_iou(box, truth[int(i)]) >= IOU_FOUND
                   for box, i, f in zip(a["box"][keep], a["source_index"][keep], found) if f]
        result = {"n_frames": n, "n_answered": int(found.sum()),
                  "detection_rate": float(np.sum(on_head) / n) if n else None,
                  **{f"{angle}_mae": float(np.mean(np.abs(errors[:, k]))) if len(errors) else None
                     for k, angle in enumerate(("pan", "tilt", "roll"))},
                  **{f"drr{t}": float(np.sum(np.abs(errors[:, 0]) < t) / n) if n else None for t in (10, 20)}}
        _write_json(path, result)
        self._record(Step("score", key, str(path), False, time.perf_counter() - start))
        return result

    # ------------------------------------------------------------------ summaries

    def artefacts(self) -> dict[str, str]:
        """Key -> kind of every distinct artefact this run's steps built or reused."""
        return {s.key: s.kind for s in self.steps}

    def built_cost(self, artefacts: dict[str, str] | None = None) -> dict:
        """What building the distinct artefacts of this run's steps (or ``artefacts``) took, over all runs, per kind.

        Kind -> ``count``, ``seconds`` and ``renders`` (:meth:`build_cost` summed).
        """
        out: dict[str, dict] = {}
        for key, kind in (self.artefacts() if artefacts is None else artefacts).items():
            c = self.build_cost(key)
            row = out.setdefault(kind, {"count": 0, "seconds": 0.0, "renders": 0})
            row["count"] += 1
            row["seconds"] += c["seconds"]
            row["renders"] += c["renders"]
        return out

    def run_cost(self) -> dict:
        """Work of this run per kind of step: distinct artefacts ``built``, ``reused``; ``seconds``, ``renders``."""
        out: dict[str, dict] = {}
        built = {s.key for s in self.steps if not s.reused}
        seen: set[str] = set()
        for s in self.steps:
            row = out.setdefault(s.kind, {"built": 0, "reused": 0, "seconds": 0.0, "renders": 0})
            if s.key not in seen:
                row["built" if s.key in built else "reused"] += 1
                seen.add(s.key)
            row["seconds"] += s.seconds
            row["renders"] += s.renders
        return out


def _model_key(model_dir: str | os.PathLike) -> str:
    """A model folder's key: its name and its model.json (which records its training)."""
    return content_key({"model": Path(model_dir).name, "metadata": (Path(model_dir) / "model.json").read_text()})


def _split_pattern_sets(pattern_dirs, kind: str, split: FrameSplit) -> tuple[dict, list[dict]]:
    """:func:`~stereohead.train.data.load_pattern_sets` of the ``"train"`` frames of each set."""
    from stereohead.data.patterns import open_patterns
    from stereohead.train.data import load_pattern_sets

    parts, sources = [], []
    for path in pattern_dirs:
        a, (source,) = load_pattern_sets([path], kind, fields=("patterns", "pose", "identity", "source_index"))
        keep = np.isin(a["source_index"], split.indices(len(open_patterns(path)), "train"))
        parts.append({k: a[k][keep] for k in ("patterns", "pose", "identity")})
        sources.append({**source, "n_used": int(keep.sum()), "split": {**split.to_dict(), "part": "train"}})
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}, sources


def _finite(value):
    """``value`` with NaN and infinities as None (strict JSON)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value
