"""Sharded, resumable, byte-deterministic storage of rendered stereo samples.

No Mitsuba here: the reader (:func:`open_dataset`) works on any machine with numpy.

On-disk layout
--------------
::

    DIR/
      manifest.json            # settings, rig + OpenCV calibration, seed, n, shard_size,
                               # landmark_names, fields schema, storage, versions,
                               # extra_meta, complete, shards {index: {start, stop, file,
                               # sha256, bytes}}; no timestamps
      shards/
        shard-000000.npz       # samples [0, shard_size)
        shard-000001.npz       # samples [shard_size, 2 * shard_size)
        ...

A shard file is a zip archive holding ``header.json`` (shard index, sample range,
member encodings) and one ``.npy`` member per field (``index`` plus the fields of
``SAMPLE_FIELDS``, defined with the checks on a sample in :mod:`stereohead.data.render_fields`)
with the samples stacked along axis 0, deflated at level 1. The
archive is written by :mod:`stereohead.data.storage` with fixed member dates and attributes, so its
bytes depend only on its samples (and the zlib/numpy versions the manifest records).
Two fields are filtered before compression to make writing cheap and files small
(see ``ENCODINGS``): the images are stored as row differences modulo 256 (the "up"
predictor of PNG), deflated with Huffman-only coding when that is smaller (noisy
sensor images: smaller and about twice as fast), and the depth maps byte-shuffled
(the four bytes of each float32 in separate planes). Use :func:`read_shard` (or
:func:`open_dataset`) to decode a shard; ``np.load`` opens the file too but returns
the filtered arrays for those three fields.

Guarantees
----------
* Sample ``i`` depends only on ``(seed, i)`` (the renderer's job); a shard file is a
  deterministic function of its samples, so a resumed run ends with byte-identical
  shard files and the same manifest as an uninterrupted one.
* Shard files and the manifest are replaced atomically (temporary file in the same
  folder, flush, fsync, ``os.replace``); a kill at any moment leaves either the old
  or the new file, plus perhaps a stray ``.*.tmp`` file that the next writer removes.
* A shard counts as done only once it is recorded in the manifest with its SHA-256;
  shard files on disk that the manifest does not record are rewritten.
* Reopening a folder with other settings, rig, shard size, landmark names, extra
  metadata, storage format or package versions raises :class:`DatasetMismatchError`
  before anything in the folder is touched. A non-empty folder without a manifest
  raises :class:`NotADatasetError`, also without touching anything.
* Only one writer at a time: the writer holds an exclusive ``flock`` on the dataset
  folder (released automatically if the process dies).

``n`` may change between runs with the same settings: a larger ``n`` extends the
dataset (a previously partial last shard is redone with more samples); a smaller
``n`` only requests fewer shards, nothing already written is deleted, and the
reader still serves every complete shard.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stereohead.data import shards, storage
from stereohead.data.reader import PoseAngles, ShardedReader
from stereohead.data.render_fields import (
    CLASS_BACKGROUND,
    CLASS_BODY,
    CLASS_HEAD,
    CLASS_UNLABELLED,
    SAMPLE_FIELDS,
    classes_from_mask,
    head_box_from_mask,
    sample_columns,
    stack_columns,
)
from stereohead.data.shards import COMPRESSION_LEVEL
from stereohead.data.storage import ShardedWriter
from stereohead.data.storage import canonical as _canonical
from stereohead.data.storage import rig_entry as _rig_entry
from stereohead.errors import UserError
from stereohead.rig import StereoRig

__all__ = [
    "FORMAT", "FORMAT_VERSION", "SAMPLE_FIELDS", "ENCODINGS",
    "head_box_from_mask", "classes_from_mask", "CLASS_BACKGROUND", "CLASS_HEAD", "CLASS_BODY",
    "CLASS_UNLABELLED", "write_shard", "read_shard", "read_manifest", "stored_image_size", "window_pixels",
    "DatasetWriter", "open_dataset", "RenderDataset", "Sample",
]

FORMAT = "stereohead-dataset"
FORMAT_VERSION = 1

#: Filters applied before deflate, by stored member name (others: "raw").
ENCODINGS = {"left": "up-delta", "right": "up-delta", "depth": "byte-shuffle"}


# --------------------------------------------------------------------------- small helpers


def package_versions() -> dict[str, str | None]:
    """Versions that can change the bytes of a dataset (python, numpy, zlib, renderer)."""
    return storage.package_versions("mitsuba", "drjit")


def read_manifest(path: str | os.PathLike) -> dict[str, Any]:
    """The manifest of a rendered dataset folder: :func:`stereohead.data.storage.read_manifest` for this format.

    Reads the folder's manifest without opening the dataset (no shard records are
    checked), e.g. to compare the package versions it records with this process's.

    Parameters
    ----------
    path : path-like
        The dataset folder.

    Returns
    -------
    dict
        The parsed manifest (``format``, ``format_version``, ``settings``, ``rig``,
        ``versions``, ``shards``, ...).

    Raises
    ------
    NotADatasetError
        An unreadable manifest, or one of another format or format version.
    """
    return storage.read_manifest(Path(path), FORMAT, FORMAT_VERSION)


# --------------------------------------------------------------------------- shard encoding


def encode_shard(index: int, start: int, stop: int, arrays: dict[str, np.ndarray]) -> bytes:
    """Bytes of a shard file holding the stacked (decoded) ``arrays`` of samples ``[start, stop)``.

    Parameters
    ----------
    index, start, stop : int
        Shard index and sample range.
    arrays : dict of str to ndarray
        One stacked array per field of ``SAMPLE_FIELDS`` (first axis: sample).

    Returns
    -------
    bytes
        Deterministic zip bytes.
    """
    return shards.encode_shard(arrays, format=FORMAT, format_version=FORMAT_VERSION, index=index,
                                start=start, stop=stop, encodings=ENCODINGS)


def write_shard(path: str | os.PathLike, shard_index: int, start: int, stop: int,
                samples: list[dict]) -> dict[str, Any]:
    """Write one shard file atomically; safe to call in a worker process.

    Reads the dataset's manifest (for the image size and landmark count), validates
    and stacks the samples, and replaces ``shards/shard-NNNNNN.npz`` atomically. The
    file's bytes depend only on the samples. The shard is not done until the main
    process passes the returned dict to :meth:`DatasetWriter.record_shard`.

    Parameters
    ----------
    path : path-like
        Dataset folder (created by :class:`DatasetWriter`).
    shard_index, start, stop : int
        The shard and its sample range, as listed by :meth:`DatasetWriter.pending_shards`.
    samples : list of dict
        ``stop - start`` sample dicts in index order, see ``SAMPLE_FIELDS``.

    Returns
    -------
    dict
        ``{'index', 'start', 'stop', 'file', 'sha256', 'bytes'}`` for ``record_shard``.
    """
    root = Path(path)
    manifest = read_manifest(root)
    shard_index, start, stop = int(shard_index), int(start), int(stop)
    storage.check_shard_range(shard_index, start, stop, int(manifest["shard_size"]), len(samples))
    width, height = stored_image_size(manifest)
    cols = sample_columns(samples, height, width, len(manifest["landmark_names"]),
                           windowed=manifest.get("window") is not None)
    data = encode_shard(shard_index, start, stop, stack_columns(cols))
    return storage.store_shard(root, shard_index, start, stop, data)


def window_pixels(stored: np.ndarray, window) -> np.ndarray:
    """A sample's own pixels of an image stored in the window capacity (a view; all of it for a full frame)."""
    if window is None:
        return stored
    x0, y0, x1, y1 = (int(v) for v in window)
    return stored[: y1 - y0, : x1 - x0]


def stored_image_size(manifest: dict) -> tuple[int, int]:
    """Width and height of a dataset's stored images: its window capacity, else the rig's frame."""
    window = manifest.get("window")
    if window is not None:
        return int(window["capacity"][0]), int(window["capacity"][1])
    return int(manifest["rig"]["width"]), int(manifest["rig"]["height"])


def read_shard(file: str | os.PathLike, sha256: str | None = None) -> dict[str, np.ndarray]:
    """Read and decode one shard file: :func:`stereohead.data.storage.read_shard` for rendered datasets.

    Returns ``index`` and every field of ``SAMPLE_FIELDS`` (``meta`` as JSON strings),
    samples along axis 0; raises :class:`CorruptShardError` for a missing file, a
    checksum mismatch (when ``sha256`` is given) or undecodable contents.
    """
    return storage.read_shard(file, sha256, redo_hint="rerun the render command to redo it")


# --------------------------------------------------------------------------- writer


class DatasetWriter(ShardedWriter):
    """Create or resume a dataset folder; the main process of a render run owns it.

    Parameters
    ----------
    path : path-like
        Dataset folder; created if missing. An existing folder must be empty or a
        dataset made with the same settings.
    settings : dict
        JSON-able render settings that define the data: everything except ``n`` and
        the worker count. Must contain an integer ``'seed'``. May contain
        ``'landmark_names'`` (used if ``extra_meta`` has none).
    rig : StereoRig
        Camera rig; fixes the image size of full frames.
    n : int
        Number of samples this run should make sure exist.
    shard_size : int
        Samples per shard file.
    extra_meta : dict, optional
        JSON-able metadata stored in the manifest and checked like the settings on
        resume (so it must not contain run-specific values such as times).
        ``extra_meta['landmark_names']`` names the landmark rows.
    window : dict, optional
        A windowed dataset's window plan (:meth:`stereohead.render.window.WindowPlan.to_dict`):
        each sample then covers a window of the frame (its ``window`` field), stored in
        arrays of the plan's ``capacity``. None: full frames.
    verify : bool
        When resuming, hash every already recorded shard file of the requested range
        (default); ``False`` only checks that the files exist with the recorded size.

    Raises
    ------
    DatasetMismatchError
        The folder holds a dataset with other settings, rig, shard size, landmark
        names, extra_meta, storage format or package versions.
    NotADatasetError
        The path is a file, or a non-empty folder without a manifest.
    DatasetLockedError
        Another writer is open on the folder.
    """

    FORMAT = FORMAT
    FORMAT_VERSION = FORMAT_VERSION
    IDENTITY_KEYS = ("shard_size", "seed", "settings", "rig", "landmark_names", "storage", "versions",
                     "extra_meta", "window")

    write_shard = staticmethod(write_shard)

    def __init__(self, path: str | os.PathLike, settings: dict, rig: StereoRig, n: int,
                 shard_size: int, extra_meta: dict | None = None, *, window: dict | None = None,
                 verify: bool = True):
        super().__init__(path, n, shard_size)
        identity = self._identity(settings, rig, extra_meta)
        identity["window"] = None if window is None else _canonical(window)
        self._open(identity, verify)

    # ---- setup

    def _identity(self, settings: dict, rig: StereoRig, extra_meta: dict | None) -> dict[str, Any]:
        """The manifest entries that must match when a dataset is resumed."""
        if not isinstance(settings, dict):
            raise TypeError(f"settings must be a dict, got {type(settings).__name__}")
        if not isinstance(rig, StereoRig):
            raise TypeError(f"rig must be a StereoRig, got {type(rig).__name__}")
        settings = _canonical(settings)
        extra = _canonical(extra_meta or {})
        seed = settings.get("seed")
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise ValueError(f"settings['seed'] must be an integer, got {seed!r}")
        names = extra.get("landmark_names", settings.get("landmark_names", []))
        if not isinstance(names, list) or not all(isinstance(s, str) for s in names):
            raise ValueError(f"landmark_names must be a list of str, got {names!r}")
        if len(set(names)) != len(names):
            raise ValueError("landmark_names contains duplicates")
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION,
            "shard_size": self.shard_size, "seed": seed, "settings": settings,
            "rig": _rig_entry(rig), "landmark_names": names,
            "storage": {"container": "zip", "compression": "deflate", "level": COMPRESSION_LEVEL,
                        "encodings": dict(ENCODINGS), "image_strategy": "huffman-or-default"},
            "versions": package_versions(), "extra_meta": extra,
        }

    def _new_manifest(self, wanted: dict[str, Any]) -> dict[str, Any]:
        """Manifest of a new dataset (top-level key order is the file's order)."""
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION, "complete": False,
            "n": self.n, "shard_size": self.shard_size, "seed": wanted["seed"],
            "settings": wanted["settings"], "rig": wanted["rig"],
            "landmark_names": wanted["landmark_names"],
            "fields": _canonical(SAMPLE_FIELDS), "storage": wanted["storage"],
            "versions": wanted["versions"], "extra_meta": wanted["extra_meta"],
            **({"window": wanted["window"]} if wanted.get("window") is not None else {}), "shards": {},
        }

    # ---- public API

    @property
    def landmark_names(self) -> list[str]:
        """Names of the landmark rows of ``landmarks_3d`` / ``landmarks_2d``."""
        return list(self.manifest["landmark_names"])


# --------------------------------------------------------------------------- reader


@dataclass
class Sample(PoseAngles):
    """One decoded sample (arrays are private copies).

    Attributes
    ----------
    index : int
        Sample index in the dataset.
    left, right : (H, W, 3) uint8
        RGB images of the reference and second camera.
    depth : (H, W) float32
        Left-camera z in metres, NaN where no surface.
    disparity : (H, W) float32
        ``rig.depth_to_disparity(depth)`` in pixels, NaN where no surface.
    mask : (H, W) bool
        Head pixels.
    classes : (H, W) uint8
        Background 0, head 1 (= ``mask``), body 2, unlabelled 255 (see ``SAMPLE_FIELDS``).
    pose : (3,) float32
        Pan, tilt, roll in degrees (also as :attr:`pan`, :attr:`tilt`, :attr:`roll`).
    landmarks_3d : (L, 3) float32
        Left-camera frame, metres; rows named by :attr:`landmark_names`.
    landmarks_2d : (L, 2) float32
        Left-image pixels (x, y).
    landmark_names : tuple of str
    identity, sequence, frame : int
    lighting, scenario : str
    lux : float
    head_box : (4,) int32
        ``x0, y0, x1, y1`` (exclusive end) of the mask, -1s if empty.
    meta : dict
        Per-sample extras.
    window : (4,) int32 or None
        In a windowed dataset, ``x0, y0, x1, y1`` of the frame this sample covers: its images
        and every pixel coordinate above (``head_box``, ``landmarks_2d``) are the window's,
        seen by ``dataset.rig.cropped(window)``. None: a full frame.
    """

    index: int
    left: np.ndarray
    right: np.ndarray
    depth: np.ndarray
    disparity: np.ndarray
    mask: np.ndarray
    classes: np.ndarray
    pose: np.ndarray
    landmarks_3d: np.ndarray
    landmarks_2d: np.ndarray
    landmark_names: tuple[str, ...]
    identity: int
    lighting: str
    lux: float
    scenario: str
    sequence: int
    frame: int
    head_box: np.ndarray
    meta: dict = field(default_factory=dict)
    window: np.ndarray | None = None

    @property
    def landmarks(self) -> dict[str, dict[str, np.ndarray]]:
        """``{name: {'3d': (3,) metres, '2d': (2,) pixels}}`` in landmark order."""
        return {name: {"3d": self.landmarks_3d[i], "2d": self.landmarks_2d[i]}
                for i, name in enumerate(self.landmark_names)}


class RenderDataset(ShardedReader):
    """Read-only view of a rendered dataset folder, a sequence of :class:`Sample`.

    Serves the complete shards from sample 0 up to the first gap, as
    :class:`stereohead.data.reader.ShardedReader` describes (parameters ``path`` and
    ``cache_shards`` too); ``landmark_names`` (tuple of str) names the landmark rows.
    """

    FORMAT = FORMAT
    FORMAT_VERSION = FORMAT_VERSION
    REDO_HINT = "rerun the render command"

    def __init__(self, path: str | os.PathLike, cache_shards: int = 2):
        super().__init__(path, cache_shards)
        self.landmark_names = tuple(self.manifest["landmark_names"])

    # ---- metadata

    @property
    def seed(self) -> int:
        """The render run's base seed, from the manifest."""
        return int(self.manifest["seed"])

    def __repr__(self) -> str:
        state = "complete" if self.complete else f"partial, n={self.manifest['n']}"
        return f"RenderDataset({str(self.path)!r}, {self._len} samples, {state})"

    @property
    def windowed(self) -> bool:
        """Whether each sample covers a window of the frame (``stereohead render --window``)."""
        return self.manifest.get("window") is not None

    def sample_rig(self, sample: Sample) -> StereoRig:
        """The rig a sample's images are seen by: the window's (:meth:`StereoRig.cropped`), else the frame's."""
        return self.rig if sample.window is None else self.rig.cropped(sample.window)

    def require_full_frames(self, purpose: str) -> None:
        """ValueError naming ``purpose`` when this dataset holds windows instead of full frames."""
        if self.windowed:
            raise UserError(f"{self.path} holds head windows (rendered with --window), not full frames; "
                             f"{purpose} needs full frames: render the set without --window")

    # ---- access

    def _item(self, i: int) -> Sample:
        a, j = self._locate(i)
        window = a["window"][j].copy() if "window" in a else None

        def own(name: str) -> np.ndarray:
            return window_pixels(a[name][j], window).copy()

        depth = own("depth")
        disparity = self.rig.depth_to_disparity(depth).astype(np.float32)
        mask = own("mask")
        return Sample(
            index=i, left=own("left"), right=own("right"), depth=depth, disparity=disparity, mask=mask,
            classes=own("classes") if "classes" in a else classes_from_mask(mask),
            pose=a["pose"][j].copy(),
            landmarks_3d=a["landmarks_3d"][j].copy(), landmarks_2d=a["landmarks_2d"][j].copy(),
            landmark_names=self.landmark_names, identity=int(a["identity"][j]),
            lighting=str(a["lighting"][j]), lux=float(a["lux"][j]), scenario=str(a["scenario"][j]),
            sequence=int(a["sequence"][j]), frame=int(a["frame"][j]),
            head_box=a["head_box"][j].copy(), meta=json.loads(str(a["meta"][j])), window=window,
        )


def open_dataset(path: str | os.PathLike, cache_shards: int = 2) -> RenderDataset:
    """Open a dataset folder for reading (no Mitsuba needed).

    Parameters
    ----------
    path : path-like
        Dataset folder written by :class:`DatasetWriter`.
    cache_shards : int
        Decoded shards kept in memory.

    Returns
    -------
    RenderDataset

    Raises
    ------
    FileNotFoundError
        The folder does not exist.
    NotADatasetError
        No readable stereohead manifest.
    """
    return RenderDataset(path, cache_shards=cache_shards)
