"""The pattern dataset format: the pose networks' labelled inputs on disk (numpy only).

:class:`PatternWriter` and :func:`write_pattern_shard` write a pattern dataset,
:func:`open_patterns` reads it back; :func:`stereohead.patterns.build.build_patterns`
fills one from a rendered dataset.

On-disk layout
--------------
The storage of :mod:`stereohead.data.storage` (the renderer's): ``manifest.json`` plus
``shards/shard-NNNNNN.npz``, atomic writes with SHA-256, resumable, one writer at a
time, byte-deterministic shards. Pattern shard ``k`` holds the patterns of source
shard ``k`` (same ``shard_size``, same sample ranges). The manifest holds::

    format "stereohead-patterns", format_version, complete, n, shard_size,
    settings {crop, detector (None for crop "truth"), stereo (StereoSettings.to_dict()),
              pattern {height, width, channels, head_depth_range_m, scaling, anchor}},
    source {path, format, n, complete, manifest_sha256, identity_sha256},
    source_identity, rig, fields, storage, versions,
    shards {k: {index, start, stop, file, sha256, bytes, source_sha256, detected}}

``source`` describes the rendered dataset as the last run saw it; ``source_identity``
(the SHA-256 of the source manifest without ``n``, ``complete`` and ``shards``, i.e.
of everything that defines its samples) must match on resume, so a source that has
grown since is extended, and a pattern shard is redone when the source shard it came
from (``source_sha256``) is not the one on disk any more. A rerun with other settings
raises :class:`~stereohead.data.storage.DatasetMismatchError` listing the differing keys.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stereohead.data import reader, shards, storage
from stereohead.data.renders import SAMPLE_FIELDS
from stereohead.frontend.aim import AIMS, DEFAULT_AIM, check_aim, layout_aim
from stereohead.frontend.pattern import (
    ANCHORS,
    CHANNELS,
    DEFAULT_ANCHOR,
    HEAD_DEPTH_RANGE_M,
    PATTERN_HEIGHT,
    PATTERN_SCALING,
    PATTERN_WIDTH,
    check_anchor,
    check_kind,
    select_channels,
)
from stereohead.rig import StereoRig

__all__ = [
    "FORMAT", "FORMAT_VERSION", "CROPS", "PATTERN_FIELDS", "PATTERN_SPEC", "pattern_layout", "ENCODINGS", "LABELS",
    "write_pattern_shard", "PatternWriter", "PatternDataset", "PatternSample", "open_patterns",
]

FORMAT = "stereohead-patterns"
FORMAT_VERSION = 1
#: Where the head box of a pattern comes from.
CROPS = ("truth", "detector", "jitter")



def pattern_layout(anchor: str = DEFAULT_ANCHOR, aim: str = DEFAULT_AIM) -> dict:
    """The layout a pattern dataset stores, for depth ``anchor`` and frame ``aim``.

    ``anchor``: :data:`~stereohead.frontend.pattern.ANCHORS`; ``aim``:
    :data:`~stereohead.frontend.aim.AIMS`. With ``aim="head"`` the patterns are the view
    of a camera aimed at the head and their ``pose`` labels are against it; the default
    camera frame is not written, so layouts from before the choice stay the same.
    """
    layout = {"height": PATTERN_HEIGHT, "width": PATTERN_WIDTH, "channels": list(CHANNELS),
              "head_depth_range_m": HEAD_DEPTH_RANGE_M, "scaling": PATTERN_SCALING, "anchor": check_anchor(anchor)}
    if check_aim(aim) != DEFAULT_AIM:
        layout["aim"] = aim
    return layout


#: The pattern layout of the default anchor (checked on resume and by readers).
PATTERN_SPEC = pattern_layout()

#: Labels carried over from the source samples.
LABELS = ("pose", "identity", "lighting", "lux", "scenario", "sequence", "frame")

#: Per-pattern schema, in member order. ``stored``: little-endian dtype in the shard file.
PATTERN_FIELDS: dict[str, dict[str, Any]] = {
    "pattern": {"dtype": "float32", "shape": [len(CHANNELS), PATTERN_HEIGHT, PATTERN_WIDTH], "stored": "<f4",
                "doc": "network input, values in [0, 1], channels in the order of settings.pattern.channels; "
                       "all zero when no head was found"},
    **{name: SAMPLE_FIELDS[name] for name in LABELS},  # the renderer's schema
    "detected": {"dtype": "bool", "shape": [], "stored": "|b1",
                 "doc": "a head box was available (truth: non-empty mask; detector: found)"},
    "box": {"dtype": "int32", "shape": [4], "stored": "<i4",
            "doc": "crop box x0, y0, x1, y1 (exclusive ends) in the left image, -1s when not detected"},
    "source_index": {"dtype": "int", "shape": [], "stored": "<i8", "doc": "sample index in the source dataset"},
}
#: Filters applied before deflate (float planes compress better byte-shuffled).
ENCODINGS = {"pattern": "byte-shuffle"}


# --------------------------------------------------------------------------- writing


def _checked_field(name: str, value: Any, count: int) -> np.ndarray:
    """One stacked field checked against ``PATTERN_FIELDS`` (shape, dtype kind), in its stored dtype."""
    spec = PATTERN_FIELDS[name]
    shape = (count, *spec["shape"])
    arr = np.asarray(value)
    if arr.shape != shape:
        raise ValueError(f"field {name!r} has shape {arr.shape}, expected {shape}")
    if spec["stored"] == "<U":
        if arr.dtype.kind != "U":
            raise ValueError(f"field {name!r} must hold strings, got {arr.dtype}")
        return storage.stack_columns({name: arr.tolist()}, {name: spec})[name]
    allowed = {"f": "fiu", "i": "iu", "b": "b"}[np.dtype(spec["stored"]).kind]
    if arr.dtype.kind not in allowed:
        raise ValueError(f"field {name!r} must be {spec['dtype']}, got {arr.dtype}")
    return np.ascontiguousarray(arr, dtype=spec["stored"])


def _checked_columns(arrays: Mapping[str, Any], count: int) -> dict[str, np.ndarray]:
    """The stacked field arrays of ``count`` patterns validated and cast to their stored dtypes."""
    missing = [k for k in PATTERN_FIELDS if k not in arrays]
    unknown = [k for k in arrays if k not in PATTERN_FIELDS]
    if missing or unknown:
        raise ValueError(f"pattern arrays: missing fields {missing}, unknown fields {unknown}")
    out = {name: _checked_field(name, arrays[name], count) for name in PATTERN_FIELDS}
    if not np.all((out["pattern"] >= 0) & (out["pattern"] <= 1)):  # also catches NaN
        raise ValueError("field 'pattern' must hold finite values in [0, 1]")
    return out


def write_pattern_shard(path: str | os.PathLike, shard_index: int, start: int, stop: int,
                        arrays: Mapping[str, Any], *, source_sha256: str | None = None) -> dict[str, Any]:
    """Write one pattern shard file atomically; safe to call in a worker process.

    Parameters
    ----------
    path : path-like
        Pattern dataset folder (created by :class:`PatternWriter`).
    shard_index, start, stop : int
        The shard and its range, as listed by :meth:`PatternWriter.pending_shards`.
    arrays : mapping of str to array
        One stacked array (first axis: pattern) per field of ``PATTERN_FIELDS``.
    source_sha256 : str, optional
        SHA-256 of the source shard the patterns come from (recorded in the manifest).

    Returns
    -------
    dict
        The shard info for :meth:`PatternWriter.record_shard`, with ``source_sha256``
        and ``detected`` (number of detected patterns).
    """
    root = Path(path)
    manifest = storage.read_manifest(root, FORMAT, FORMAT_VERSION)
    shard_index, start, stop = int(shard_index), int(start), int(stop)
    storage.check_shard_range(shard_index, start, stop, int(manifest["shard_size"]), stop - start)
    cols = _checked_columns(arrays, stop - start)
    data = shards.encode_shard(cols, format=FORMAT, format_version=FORMAT_VERSION, index=shard_index,
                                start=start, stop=stop, encodings=ENCODINGS)
    info = storage.store_shard(root, shard_index, start, stop, data)
    return {**info, "source_sha256": source_sha256, "detected": int(cols["detected"].sum())}


def _versions() -> dict[str, str | None]:
    """Versions that can change a pattern shard's bytes (OpenCV computes the disparity)."""
    return {**storage.package_versions(),
            "opencv": storage.package_version("opencv-python-headless") or storage.package_version("opencv-python")}


class PatternWriter(storage.ShardedWriter):
    """Create or resume a pattern dataset folder (one writer at a time).

    Parameters
    ----------
    path : path-like
        Pattern dataset folder; created if missing. An existing folder must be empty
        or a pattern dataset made with the same settings, rig and source identity.
    settings : dict
        JSON-able settings that define the patterns (:func:`build_patterns` stores
        ``crop``, ``detector`` and ``stereo``); ``settings['pattern']`` is a
        :func:`pattern_layout` (default :data:`PATTERN_SPEC`, the default anchor's).
    rig : StereoRig
        The rig of the source images.
    n : int
        Number of patterns this run makes sure exist.
    shard_size : int
        Patterns per shard (a built dataset uses its source's).
    source : dict, optional
        The source description (:func:`source_entry`); its ``identity_sha256`` must
        match on resume, the rest is rewritten by every run.
    source_shards : mapping of int to str, optional
        SHA-256 of each source shard: a recorded pattern shard whose
        ``source_sha256`` differs is redone.
    verify : bool
        When resuming, hash every recorded shard file (default); ``False`` only
        checks that the files exist with the recorded size.

    Raises
    ------
    DatasetMismatchError
        The folder holds patterns made with other settings, rig, source, shard
        size, storage format or package versions.
    NotADatasetError
        The path is a file, a non-empty folder without a manifest, or a folder of
        another format.
    DatasetLockedError
        Another writer is open on the folder.

    Examples
    --------
    Writing patterns computed elsewhere (e.g. by a tool or a test)::

        with PatternWriter(out, {"crop": "truth"}, rig, n=len(poses), shard_size=500) as w:
            w.write_arrays({"pattern": patterns, "pose": poses, ...})  # every PATTERN_FIELDS key
            w.finish()
    """

    FORMAT = FORMAT
    FORMAT_VERSION = FORMAT_VERSION
    IDENTITY_KEYS = ("shard_size", "settings", "source_identity", "rig", "fields", "storage", "versions")
    RECORD_EXTRAS = ("source_sha256", "detected")

    write_shard = staticmethod(write_pattern_shard)

    def __init__(self, path: str | os.PathLike, settings: dict, rig: StereoRig, n: int, shard_size: int, *,
                 source: dict | None = None, source_shards: Mapping[int, str] | None = None, verify: bool = True):
        super().__init__(path, n, shard_size)
        self.source = storage.canonical(source) if source is not None else None
        self._source_shards = {int(k): str(v) for k, v in (source_shards or {}).items()}
        self._open(self._identity(settings, rig), verify)

    def _identity(self, settings: dict, rig: StereoRig) -> dict[str, Any]:
        if not isinstance(settings, dict):
            raise TypeError(f"settings must be a dict, got {type(settings).__name__}")
        if not isinstance(rig, StereoRig):
            raise TypeError(f"rig must be a StereoRig, got {type(rig).__name__}")
        layout = PATTERN_SPEC
        if "pattern" in settings:
            given = settings["pattern"]
            anchor = given.get("anchor") if isinstance(given, dict) else None
            aim = layout_aim(given) if isinstance(given, dict) else None
            layout = pattern_layout(anchor, aim) if anchor in ANCHORS and aim in AIMS else None
            if layout is None or storage.canonical(given) != storage.canonical(layout):
                raise ValueError(f"settings['pattern'] {given} is not a pattern layout of this stereohead "
                                 f"(e.g. {PATTERN_SPEC})")
        return {
            "shard_size": self.shard_size, "settings": storage.canonical({**settings, "pattern": layout}),
            "source_identity": (self.source or {}).get("identity_sha256"), "rig": storage.rig_entry(rig),
            "fields": storage.canonical(PATTERN_FIELDS),
            "storage": {"container": "zip", "compression": "deflate", "level": shards.COMPRESSION_LEVEL,
                        "encodings": dict(ENCODINGS)},
            "versions": _versions(),
        }

    def _new_manifest(self, wanted: dict[str, Any]) -> dict[str, Any]:
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION, "complete": False, "n": self.n,
            "shard_size": self.shard_size, "settings": wanted["settings"], "source": self.source,
            "source_identity": wanted["source_identity"], "rig": wanted["rig"], "fields": wanted["fields"],
            "storage": wanted["storage"], "versions": wanted["versions"], "shards": {},
        }

    def _run_entries(self) -> dict[str, Any]:
        return {"n": self.n, "source": self.source}

    def _record_is_valid(self, index: int, start: int, stop: int, verify: bool) -> bool:
        wanted = self._source_shards.get(index)
        same_source = wanted is None or self.manifest["shards"][str(index)].get("source_sha256") == wanted
        return same_source and super()._record_is_valid(index, start, stop, verify)

    def add_shard(self, index: int, arrays: Mapping[str, Any], source_sha256: str | None = None) -> dict[str, Any]:
        """Write and record shard ``index`` from its stacked arrays (in this process)."""
        start, stop = self._ranges[index]
        info = write_pattern_shard(self.path, index, start, stop, arrays, source_sha256=source_sha256)
        self.record_shard(info)
        return info

    def write_arrays(self, arrays: Mapping[str, Any]) -> None:
        """Write every pending shard from arrays of all ``n`` patterns (first axis: pattern index)."""
        lengths = {name: len(np.asarray(value)) for name, value in arrays.items()}
        if set(lengths.values()) != {self.n}:
            raise ValueError(f"write_arrays needs {self.n} entries per field, got {lengths}")
        for index, start, stop in self.pending_shards():
            self.add_shard(index, {name: np.asarray(value)[start:stop] for name, value in arrays.items()},
                           self._source_shards.get(index))


# --------------------------------------------------------------------------- reading


@dataclass
class PatternSample(reader.PoseAngles):
    """One pattern with its labels (arrays are private copies).

    Attributes
    ----------
    index : int
        Pattern index in the dataset.
    pattern : (C, 32, 24) float32
        The channels of :attr:`kind` (``depth`` first for ``depth+gray``), values in [0, 1].
    kind : str
    pose : (3,) float32
        Pan, tilt, roll in degrees (also :attr:`pan`, :attr:`tilt`, :attr:`roll`).
    identity, sequence, frame : int
    lighting, scenario : str
    lux : float
    detected : bool
        Whether a head box was available; the pattern is all zero otherwise.
    box : (4,) int32
        Crop box ``x0, y0, x1, y1`` (exclusive ends) in the source's left image, -1s if none.
    source_index : int
        Sample index in the source dataset.
    """

    index: int
    pattern: np.ndarray
    kind: str
    pose: np.ndarray
    identity: int
    lighting: str
    lux: float
    scenario: str
    sequence: int
    frame: int
    detected: bool
    box: np.ndarray
    source_index: int


class PatternDataset(reader.ShardedReader):
    """Read-only view of a pattern dataset folder, a sequence of :class:`PatternSample`.

    Parameters
    ----------
    path : path-like
        Folder written by :func:`build_patterns` or :class:`PatternWriter`.
    kind : {"gray", "depth", "depth+gray"}
        Channels the samples and :meth:`arrays` give.
    cache_shards : int
        Decoded shards kept in memory.

    Attributes
    ----------
    path : Path
    manifest : dict
    rig : StereoRig
    kind : str
    channels : tuple of str
        The channels of ``kind``, in pattern order.
    stored_channels : tuple of str
        The channels in the files.
    """

    FORMAT = FORMAT
    FORMAT_VERSION = FORMAT_VERSION
    REDO_HINT = "rerun the patterns command"

    def __init__(self, path: str | os.PathLike, kind: str = "depth+gray", cache_shards: int = 2):
        self.channels = check_kind(kind)
        self.kind = kind
        super().__init__(path, cache_shards)
        self.stored_channels = tuple(self.manifest["settings"]["pattern"]["channels"])

    @property
    def source(self) -> dict | None:
        """The source dataset as the last build saw it: path, n, complete, manifest_sha256, ..."""
        return self.manifest.get("source")

    def __repr__(self) -> str:
        state = "complete" if self.complete else f"partial, n={self.manifest['n']}"
        return f"PatternDataset({str(self.path)!r}, kind={self.kind!r}, {self._len} patterns, {state})"

    def _item(self, i: int) -> PatternSample:
        a, j = self._locate(i)
        return PatternSample(
            index=i, pattern=np.array(select_channels(a["pattern"][j], self.kind, self.stored_channels)),
            kind=self.kind, pose=a["pose"][j].copy(), identity=int(a["identity"][j]),
            lighting=str(a["lighting"][j]), lux=float(a["lux"][j]), scenario=str(a["scenario"][j]),
            sequence=int(a["sequence"][j]), frame=int(a["frame"][j]), detected=bool(a["detected"][j]),
            box=a["box"][j].copy(), source_index=int(a["source_index"][j]),
        )

    def arrays(self, detected_only: bool = False) -> dict[str, np.ndarray]:
        """All readable patterns and labels as stacked arrays, for training.

        Parameters
        ----------
        detected_only : bool
            Keep only the patterns with ``detected`` True.

        Returns
        -------
        dict of str to ndarray
            ``patterns`` (N, C, 32, 24) float32 with the kind's channels, ``pose``
            (N, 3) float32, ``identity``, ``lighting``, ``lux``, ``scenario``,
            ``sequence``, ``frame``, ``detected``, ``box`` (N, 4), ``source_index``
            and ``index`` (N,).
        """
        labels = [name for name in PATTERN_FIELDS if name != "pattern"] + ["index"]
        parts: dict[str, list[np.ndarray]] = {"patterns": [self._empty_patterns()],
                                              **{name: [_empty_field(name)] for name in labels}}
        for k in range(len(self._shards)):
            a = self.shard_arrays(k)
            keep = a["detected"] if detected_only else slice(None)
            parts["patterns"].append(select_channels(a["pattern"], self.kind, self.stored_channels)[keep])
            for name in labels:
                parts[name].append(a[name][keep])
        return {name: np.concatenate(values) for name, values in parts.items()}

    def _empty_patterns(self) -> np.ndarray:
        return np.zeros((0, len(self.channels), PATTERN_HEIGHT, PATTERN_WIDTH), np.float32)


def _empty_field(name: str) -> np.ndarray:
    """A zero-length stacked array of a field (``index`` included), so that empty datasets stack too."""
    spec = PATTERN_FIELDS.get(name, {"shape": [], "stored": "<i8"})
    return np.zeros((0, *spec["shape"]), np.str_ if spec["stored"] == "<U" else spec["stored"])


def open_patterns(path: str | os.PathLike, kind: str = "depth+gray", cache_shards: int = 2) -> PatternDataset:
    """Open a pattern dataset for reading (numpy only: no Mitsuba, OpenCV or torch).

    Parameters
    ----------
    path : path-like
        Pattern dataset folder.
    kind : {"gray", "depth", "depth+gray"}
        Input kind: which channels the patterns have.
    cache_shards : int
        Decoded shards kept in memory.

    Raises
    ------
    ValueError
        Unknown ``kind`` (naming the choices).
    FileNotFoundError
        The folder does not exist.
    NotADatasetError
        No readable pattern manifest (e.g. a rendered dataset).
    """
    return PatternDataset(path, kind=kind, cache_shards=cache_shards)
