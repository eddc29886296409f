"""Pattern datasets built from rendered datasets: the pose networks' training inputs.

:func:`build_patterns` runs the estimator's own front end on every rendered pair
(never the renderer's ground-truth depth or disparity), crops the head with the
ground-truth box (``crop="truth"``) or with the front end's detector
(``crop="detector"``), and stores both pattern channels (``depth``, ``gray``) with
the sample's labels (format: :mod:`stereohead.data.patterns`), so one pattern
dataset serves every input kind.

Determinism: a shard depends only on its source shard and the settings. The detector
is reset at every shard start and at every new sequence, so results do not depend on
the number of workers or on interruptions.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import sys
import time
import warnings
from collections.abc import Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from stereohead.data import storage
from stereohead.data.files import relative_names
from stereohead.data.patterns import CROPS, LABELS, PatternWriter, pattern_layout, write_pattern_shard
from stereohead.data.renders import open_dataset, window_pixels
from stereohead.errors import UserError
from stereohead.frontend.aim import DEFAULT_AIM, Aim, aimed_pose
from stereohead.frontend.pattern import CHANNELS, DEFAULT_ANCHOR, PATTERN_HEIGHT, PATTERN_WIDTH
from stereohead.frontend.stereo import nearest_depth
from stereohead.scenes.scenario import distance_band

if TYPE_CHECKING:
    from stereohead.patterns.box_errors import BoxErrors

__all__ = ["build_patterns", "measure_box_errors", "source_entry"]

#: Source fields the builder decodes: the images and the labels, never depth or disparity.
_SOURCE_FIELDS = ("left", "right", "head_box", "window", *LABELS)
#: Where a pattern's depth comes from: the estimator's stereo (what a camera gives), or the
#: renderer's exact depth behind the same crop (to measure what stereo costs; no estimator
#: has it, so models trained on it are for measurements).
DEPTHS = ("stereo", "exact")
#: Stream of the generator that draws each sample's box error for ``crop="jitter"``.
_JITTER_STREAM = 0xB0C5


def source_entry(source) -> dict[str, Any]:
    """Description of a rendered dataset for a pattern manifest (see the module docstring).

    Parameters
    ----------
    source : RenderDataset
    """
    manifest_file = source.path / storage.MANIFEST_NAME
    defining = {k: v for k, v in source.manifest.items() if k not in ("n", "complete", "shards")}
    identity = hashlib.sha256(json.dumps(storage.canonical(defining), sort_keys=True).encode("utf-8")).hexdigest()
    settings = source.manifest.get("settings", {}) or {}
    band = source_distance_band(source)
    return {"path": str(source.path.resolve()), "format": source.manifest["format"], "n": len(source),
            "complete": source.complete, "manifest_sha256": storage.sha256_file(manifest_file),
            "identity_sha256": identity,
            # the camera-to-head band the renders cover: a model trained on them records it
            "scenario": list(settings.get("scenario", [])),
            "distance": None if band is None else list(band)}


def source_distance_band(source) -> tuple[float, float] | None:
    """The camera-to-head band (m) a rendered dataset covers, from its manifest's settings.

    None for a dataset whose settings name neither a band nor a known scenario (one
    written with the dataset API rather than rendered).
    """
    settings = source.manifest.get("settings", {}) or {}
    try:
        return distance_band(settings.get("scenario", []), settings.get("distance"))
    except (ValueError, TypeError):
        return None


class _ShardBuilder:
    """Turns source shards into pattern shards; one per process (a worker's state)."""

    def __init__(self, source: str, out: str, crop: str, stereo: dict, detector: str | None,
                 box_errors: dict | None = None, anchor: str = DEFAULT_ANCHOR, depth: str = "stereo",
                 aim: str = DEFAULT_AIM):
        from stereohead.frontend.detect import DEFAULT_DETECTOR
        from stereohead.frontend.pipeline import FrontEnd
        from stereohead.frontend.stereo import StereoSettings
        from stereohead.patterns.box_errors import BoxErrors

        self.source = _quietly_open(source)
        self.out = Path(out)
        self.crop, self.depth = crop, depth
        self.stereo = StereoSettings.from_dict(stereo)
        self.box_errors = None if box_errors is None else BoxErrors.from_dict(box_errors)
        # Training patterns keep the calibration residual the renders draw (the nets learn to bear
        # it), and pattern datasets made before the estimator undid it stay reproducible.
        self.frontend = FrontEnd(self.source.rig, self.stereo, detector=detector or DEFAULT_DETECTOR,
                                 distance=source_distance_band(self.source), anchor=anchor, aim=aim,
                                 align_rows=False)

    def _exact_pattern(self, left: np.ndarray, exact_depth: np.ndarray, box: np.ndarray, aim) -> np.ndarray:
        from stereohead.frontend.pattern import extract_pattern

        return extract_pattern(left, exact_depth, box, "depth+gray", anchor=self.frontend.anchor, aim=aim)

    def _truth_pattern(self, left: np.ndarray, right: np.ndarray, box: np.ndarray, index: int,
                       exact_depth: np.ndarray | None = None, window=None):
        """The pattern of the rendered box (moved for ``crop="jitter"``), the box and the aim (or None).

        ``window``: where these images lie in the frame, for a windowed dataset.
        """
        from stereohead.frontend.stereo import compute_disparity
        from stereohead.patterns.box_errors import jittered_box

        if not (box[0] >= 0 and box[2] > box[0] and box[3] > box[1]):
            return None, box, None
        if self.crop == "jitter":
            rng = np.random.default_rng([_JITTER_STREAM, int(index)])
            box = jittered_box(box, self.box_errors, rng, (left.shape[1], left.shape[0]))
        rig = self.source.rig if window is None else self.source.rig.cropped(window)
        if exact_depth is not None:
            aim = self.frontend.aim_at(box, rig)
            return self._exact_pattern(left, exact_depth, box, aim), box, aim
        # A head window is a crop of both views (the same rows and columns), so it has the frame's
        # disparities: match it as it is, whatever its size.
        dmap = compute_disparity(left, right, settings=self.stereo, orientation=self.source.rig.orientation)
        _, pattern, aim = self.frontend.pattern_at(left, right, dmap, box, rig)
        return pattern, box, aim

    def _detector_pattern(self, left: np.ndarray, right: np.ndarray, exact_depth: np.ndarray | None = None):
        result = self.frontend.process(left, right)
        if not result.detection.found:
            return None, None, None
        box = result.detection.box
        aim = None if result.aim is None else Aim(self.frontend.rig, result.aim)
        if exact_depth is not None:  # the detector's box, the renderer's depth
            return self._exact_pattern(left, exact_depth, box, aim), box, aim
        return result.pattern, box, aim

    def __call__(self, task: tuple[int, int, int, str], on_sample: Callable[[], None] | None = None):
        """Build and write pattern shard ``index`` from source shard ``index``; returns the shard info."""
        index, start, stop, source_sha256 = task
        rec = self.source.shard_records[index]
        fields = (*_SOURCE_FIELDS, "depth") if self.depth == "exact" else _SOURCE_FIELDS
        a = storage.read_shard(self.source.path / rec["file"], sha256=source_sha256, fields=fields,
                               redo_hint="the source dataset changed while patterns were built; rerun")
        if a["index"].tolist() != list(range(start, stop)):
            raise storage.CorruptShardError(f"source shard {rec['file']} does not hold samples [{start}, {stop})")
        patterns = np.zeros((stop - start, len(CHANNELS), PATTERN_HEIGHT, PATTERN_WIDTH), np.float32)
        boxes = np.full((stop - start, 4), -1, np.int32)
        detected = np.zeros(stop - start, bool)
        poses = np.array(a["pose"], copy=True)  # against the aimed camera where the patterns are its view
        sequence = None
        for j in range(stop - start):
            if self.crop == "detector":
                if j == 0 or a["sequence"][j] != sequence:  # the skin model adapts within a sequence only
                    self.frontend.reset()
                sequence = a["sequence"][j]
                exact = a["depth"][j] if self.depth == "exact" else None
                pattern, box, aim = self._detector_pattern(a["left"][j], a["right"][j], exact)
            else:
                window = a["window"][j] if "window" in a else None
                left, right = (window_pixels(a[k][j], window) for k in ("left", "right"))
                exact = window_pixels(a["depth"][j], window) if self.depth == "exact" else None
                pattern, box, aim = self._truth_pattern(left, right, a["head_box"][j], int(a["index"][j]), exact,
                                                        window)
            if pattern is not None:
                patterns[j], boxes[j], detected[j] = pattern, box, True
                if aim is not None:
                    poses[j] = aimed_pose(poses[j], aim.rotation)
            if on_sample is not None:
                on_sample()
        arrays = {"pattern": patterns, **{k: a[k] for k in LABELS}, "pose": poses, "detected": detected, "box": boxes,
                  "source_index": a["index"]}
        return write_pattern_shard(self.out, index, start, stop, arrays, source_sha256=source_sha256)


_builder: _ShardBuilder | None = None  # the worker process's builder (set by _init_worker)


def _init_worker(args: tuple) -> None:
    global _builder
    import cv2

    cv2.setNumThreads(1)  # the processes share the cores; one OpenCV thread each
    _builder = _ShardBuilder(*args)


def _build_in_worker(task: tuple[int, int, int, str]):
    assert _builder is not None
    return _builder(task)


def _build_in_pool(tasks: list[tuple[int, int, int, str]], args: tuple, workers: int) -> Iterator[dict]:
    """Shard infos of ``tasks`` built by ``workers`` processes, in completion order.

    A process pool that fails loudly: a worker that dies or cannot start raises
    ``BrokenProcessPool`` instead of being replaced forever, and on any error
    (Ctrl-C included) the queued shards are cancelled.
    """
    # spawn: no inherited OpenCV / torch thread pools in the children
    pool = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=_init_worker,
                               initargs=(args,))
    try:
        for future in as_completed([pool.submit(_build_in_worker, task) for task in tasks]):
            yield future.result()
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _check_windows(src, crop: str, stereo) -> None:
    """ValueError when a windowed dataset cannot give these patterns."""
    if not src.windowed:
        return
    if crop == "detector":
        raise UserError(f"{src.path} holds head windows, and the detector needs full frames; use --crop jitter "
                         "(ground-truth boxes with the detector's measured box error) or --crop truth")
    search_px = int(src.manifest["window"]["search_px"])
    if src.manifest["window"].get("lead", "search") == "head":
        # The window holds the head's own disparity beside it, not the search range: only a
        # matcher that matches the border band gives the pixels there their disparity.
        if not stereo.match_border:
            raise UserError(f"{src.path}'s windows hold the head's own disparity beside it, not the search "
                             "range; they need the border matched: drop --match-border off")
        return
    if stereo.num_disparities > search_px:
        raise UserError(f"{src.path}'s windows hold a search range of {search_px} px beside the head; "
                         f"the matcher's {stereo.num_disparities} px do not fit: lower --max-disparity or "
                         "render windows for a nearer band")


def _check_build_arguments(crop: str, detector: str, workers: int) -> None:
    from stereohead.frontend.detect import DETECTORS

    if crop not in CROPS:
        raise UserError(f"unknown crop {crop!r}; choose one of {', '.join(CROPS)}")
    if crop == "detector" and detector not in DETECTORS:
        raise UserError(f"unknown head detection method {detector!r}; choose one of {', '.join(DETECTORS)}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise UserError(f"workers must be a positive integer, got {workers!r}")


def _quietly_open(source: str | os.PathLike):
    """The rendered dataset without its gap warning (:func:`_open_source` restates it in pattern terms)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return open_dataset(source)


def _open_source(source: str | os.PathLike):
    """The rendered dataset, with a warning when only part of it is readable."""
    dataset = _quietly_open(source)
    if not dataset.complete:
        warnings.warn(f"source dataset {dataset.path} is incomplete: building patterns of its {len(dataset)} "
                      f"readable samples (of n={dataset.manifest['n']}); rerun when it is complete to extend "
                      "the patterns", stacklevel=3)
    return dataset


def build_patterns(source: str | os.PathLike, out: str | os.PathLike, *, crop: str = "truth",
                   stereo=None, detector: str = "disparity", box_errors=None, anchor: str = DEFAULT_ANCHOR,
                   depth: str = "stereo", aim: str = DEFAULT_AIM, workers: int = 1, progress: bool = True,
                   preview: bool = True) -> dict[str, Any]:
    """Build (or resume building) the pattern dataset of a rendered dataset.

    Parameters
    ----------
    source : path-like
        Rendered dataset folder (:func:`stereohead.open_dataset`); an
        incomplete one gives the patterns of its readable samples, with a warning.
    out : path-like
        Pattern dataset folder; rerunning with the same arguments builds only the
        missing shards, other settings raise ``DatasetMismatchError``.
    crop : {"truth", "detector", "jitter"}
        Head box from the rendered mask, from the front end's detector (patterns of
        frames without a detection are stored as zeros with ``detected=False``; full
        frames only), or the rendered box moved and scaled by the detector's measured
        error (``box_errors``; for head windows, which hold no full frame to detect in).
    stereo : StereoSettings or dict, optional
        Matcher settings, or a dict of fields on top of the estimator's default for the
        source's rig (:meth:`StereoSettings.for_rig <stereohead.frontend.stereo.StereoSettings.for_rig>`,
        also the default).
    detector : str
        Detection method for ``crop="detector"`` (a key of ``stereohead.frontend.detect.DETECTORS``);
        not recorded for ``crop="truth"``.
    box_errors : BoxErrors or path-like, optional
        For ``crop="jitter"``: the detector's box errors
        (:mod:`stereohead.patterns.box_errors`; default: the shipped measurement of the
        default detector); recorded in the pattern set's settings.
    anchor : str
        Where the depth channel is 1 (:data:`~stereohead.frontend.pattern.ANCHORS`): ``median``
        (the default, 0.10 m in front of the head's median depth) or ``percentile`` (the nose
        tip, as the paper has it), among others; recorded in the pattern layout, so that a
        model trained on the patterns makes its estimator use the same.
    depth : {"stereo", "exact"}
        The pattern's depth from the estimator's stereo (the default), or the renderer's
        exact depth in the same crop (:data:`DEPTHS`; recorded in the settings). The
        estimator only ever has stereo: exact-depth patterns measure what stereo costs.
    aim : {"camera", "head"}
        The patterns' frame (:mod:`stereohead.frontend.aim`): the crop as the camera sees it
        (the default), or the view of a virtual camera aimed at the head, with the ``pose``
        labels against that camera; recorded in the pattern layout, so that a model trained
        on the patterns makes its estimator take the same view and turn its poses back.
    workers : int
        Processes building shards in parallel; the shards are the same for any number.
        More than one starts processes with ``spawn``: a calling script needs the
        ``if __name__ == "__main__":`` guard.
    progress : bool
        Show a tqdm progress bar (pairs/s, ETA) on stderr.
    preview : bool
        Write ``out/preview.png`` (:func:`~stereohead.patterns.preview.pattern_sheet`) at the end
        (when patterns were written or there is none yet).

    Returns
    -------
    dict
        ``path``, ``patterns`` (in the dataset), ``written`` (by this call), ``skipped``,
        ``detected`` (in the dataset), ``detected_share``, ``seconds`` (building),
        ``pairs_per_second`` (written / seconds), ``source_samples``, ``source_complete``
        and ``preview`` (the PNG path or None).
    """
    from tqdm import tqdm

    from stereohead.frontend.stereo import StereoSettings

    _check_build_arguments(crop, detector, workers)
    if not (stereo is None or isinstance(stereo, (StereoSettings, dict))):
        raise UserError(f"stereo must be a StereoSettings or a dict of its fields, got {type(stereo).__name__}")
    src = _open_source(source)
    if not isinstance(stereo, StereoSettings):
        stereo = StereoSettings.for_rig(src.rig, nearest_depth(source_distance_band(src)), **(stereo or {}))
    out = Path(out)
    if out.resolve() == src.path.resolve():
        raise UserError(f"the pattern folder {out} is the source dataset itself; choose another --out")
    _check_windows(src, crop, stereo)
    if depth not in DEPTHS:
        raise UserError(f"unknown depth source {depth!r}; choose one of {', '.join(DEPTHS)}")
    settings = {"crop": crop, "detector": detector if crop == "detector" else None, "stereo": stereo.to_dict(),
                "pattern": pattern_layout(anchor, aim)}
    if depth != "stereo":  # absent for stereo: the settings of sets made before the choice
        settings["depth"] = depth
    if crop == "jitter":
        from stereohead.patterns.box_errors import BoxErrors, load_box_errors

        errors = box_errors if isinstance(box_errors, BoxErrors) else load_box_errors(box_errors)
        settings["box_errors"] = errors.to_dict()
    elif box_errors is not None:
        raise UserError("box errors are for --crop jitter")
    source_shards = {k: rec["sha256"] for k, rec in enumerate(src.shard_records)}
    writer = PatternWriter(out, settings, src.rig, n=len(src), shard_size=int(src.manifest["shard_size"]),
                           source=source_entry(src), source_shards=source_shards)
    pending = [(k, start, stop, source_shards[k]) for k, start, stop in writer.pending_shards()]
    todo = sum(stop - start for _, start, stop, _ in pending)
    stats: dict[str, Any] = {"path": str(out), "written": 0, "skipped": len(src) - todo, "seconds": 0.0}
    bar = tqdm(total=len(src), initial=len(src) - todo, unit="pair", desc="patterns", disable=not progress,
               dynamic_ncols=True, file=sys.stderr)
    args = (str(src.path), str(out), crop, stereo.to_dict(), settings["detector"], settings.get("box_errors"), anchor,
            depth, aim)
    t0 = time.perf_counter()

    def record(info: dict, counted: bool) -> None:
        writer.record_shard(info)
        stats["written"] += info["stop"] - info["start"]
        if not counted:
            bar.update(info["stop"] - info["start"])

    try:
        if len(pending) == 1 or (pending and workers == 1):
            builder = _ShardBuilder(*args)
            for task in pending:  # in-process: the bar moves with every pair
                record(builder(task, on_sample=lambda: bar.update(1)), counted=True)
        elif pending:
            for info in _build_in_pool(pending, args, min(workers, len(pending))):
                record(info, counted=False)
    except BaseException as exc:
        bar.close()
        writer.close()
        if isinstance(exc, KeyboardInterrupt):
            print(f"\ninterrupted: {stats['written'] + stats['skipped']} of {len(src)} patterns are saved in {out}; "
                  "rerun the same command to resume", file=sys.stderr)
        raise
    stats["seconds"] = time.perf_counter() - t0
    bar.close()
    writer.finish()
    detected = sum(int(rec["detected"]) for rec in writer.manifest["shards"].values()
                   if rec["stop"] <= len(src))
    stats.update(patterns=len(src), detected=detected, detected_share=detected / len(src) if len(src) else 0.0,
                 pairs_per_second=stats["written"] / stats["seconds"] if stats["written"] else 0.0,
                 source_samples=len(src), source_complete=src.complete, preview=None)
    png = out / "preview.png"
    if preview and len(src) and (stats["written"] or not png.is_file()):
        from stereohead.patterns.preview import pattern_sheet

        pattern_sheet(out, png)
    if png.is_file():
        stats["preview"] = str(png)
    return stats


def measure_box_errors(datasets, detector: str = "disparity", progress: bool = True) -> "BoxErrors":
    """Run the front end (its detector on full frames) over rendered datasets and gather its box errors.

    Parameters
    ----------
    datasets : list of path-like
        Full-frame rendered datasets of training people (a windowed one is refused).
    detector : str
        Detection method (a key of ``stereohead.frontend.detect.DETECTORS``).
    """
    from tqdm import tqdm

    from stereohead.frontend.pipeline import FrontEnd
    from stereohead.patterns.box_errors import FALSE_CENTRE, FALSE_LOG_SIZE, BoxErrors, box_error

    errors, heads = [], 0
    for path in datasets:
        ds = open_dataset(path)
        ds.require_full_frames("measuring the detector's box errors")
        frontend = FrontEnd(ds.rig, detector=detector, distance=source_distance_band(ds))
        sequence = None
        for sample in tqdm(ds, desc=f"box errors {Path(path).name}", unit="pair", disable=not progress,
                           file=sys.stderr):
            if sample.sequence != sequence:
                frontend.reset()
            sequence = sample.sequence
            result = frontend.process(sample.left, sample.right)
            if sample.head_box[0] < 0:
                continue
            heads += 1
            if result.detection.found:
                error = box_error(result.detection.box, sample.head_box)
                # a box on something else (a false detection) is no error of a head's box
                if np.all(np.abs(error[:2]) <= FALSE_CENTRE) and np.all(np.abs(error[2:]) <= FALSE_LOG_SIZE):
                    errors.append(error)
    if not errors:
        raise UserError("the detector found no head in these datasets; there is no box error to measure")
    return BoxErrors(np.array(errors), len(errors), heads, detector, relative_names(datasets))
