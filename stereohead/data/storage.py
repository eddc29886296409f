"""Generic storage of sharded, resumable, byte-deterministic datasets (no Mitsuba, no cv2).

Both the rendered stereo samples (:mod:`stereohead.data.renders`) and the pose
patterns (:mod:`stereohead.data.patterns`) are stored this way; each of those
modules defines its fields, its manifest and its format name, this one the rest
(reading a folder back: :mod:`stereohead.data.reader`; the bytes of one shard file:
:mod:`stereohead.data.shards`; the errors:
:mod:`stereohead.data.errors`; atomic writes, checksums and the folder lock:
:mod:`stereohead.data.files`, whose names this module re-exports).

On-disk layout
--------------
::

    DIR/
      manifest.json          # format, format_version, complete, n, shard_size, the
                             # settings that define the data, versions, shards
                             # {index: {start, stop, file, sha256, bytes, ...}}; no timestamps
      shards/
        shard-000000.npz     # items [0, shard_size)
        shard-000001.npz     # items [shard_size, 2 * shard_size)
        ...

A shard file is a zip archive of one ``.npy`` member per field with a
``header.json`` (:mod:`stereohead.data.shards`).

Guarantees (of :class:`ShardedWriter` and :class:`~stereohead.data.reader.ShardedReader`)
-----------------------------------------------------------------
* Shard files and the manifest are replaced atomically (temporary file in the same
  folder, flush, fsync, ``os.replace``); a kill at any moment leaves either the old
  or the new file, plus perhaps a stray ``.*.tmp`` file that the next writer removes.
* A shard counts as done only once it is recorded in the manifest with its SHA-256;
  shard files on disk that the manifest does not record are rewritten.
* Reopening a folder with other defining settings raises
  :class:`DatasetMismatchError` listing the differing keys before anything in the
  folder is touched; a non-empty folder without a manifest, or one of another
  format, raises :class:`NotADatasetError`, also without touching anything.
* Only one writer at a time: the writer holds an exclusive ``flock`` on the folder
  (released automatically if the process dies).
* The reader serves the longest run of recorded shards from item 0, so a folder
  still being written is readable up to its first missing shard.
"""

from __future__ import annotations

import hashlib
import json
import numbers
import os
import platform
import zlib
from collections.abc import Collection, Mapping
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from stereohead.data.errors import CorruptShardError, DatasetMismatchError, NotADatasetError
from stereohead.data.files import MANIFEST_NAME, atomic_write, fsync_dir, is_temp_artefact, lock_folder, sha256_file
from stereohead.data.shards import decode_shard
from stereohead.rig import StereoRig

try:  # POSIX advisory locks: without them (Windows) lock_folder gives None and a writer never counts as closed
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "MANIFEST_NAME", "SHARD_DIR", "MISSING",
    "shard_ranges", "shard_filename", "json_default", "canonical", "differences", "package_version",
    "package_versions", "rig_entry", "fsync_dir", "atomic_write", "sha256_file", "is_temp_artefact",
    "read_manifest", "manifest_bytes", "as_int", "as_float", "as_array", "stack_columns",
    "check_shard_range", "store_shard",
    "read_shard", "lock_folder", "ShardedWriter",
]

SHARD_DIR = "shards"


# --------------------------------------------------------------------------- small helpers


def shard_ranges(n: int, shard_size: int) -> list[tuple[int, int]]:
    """Sample ranges of the shards of an ``n``-sample dataset.

    Parameters
    ----------
    n : int
        Number of samples (>= 0).
    shard_size : int
        Samples per shard (>= 1); the last shard may be shorter.

    Returns
    -------
    list of (int, int)
        ``[start, stop)`` of shard 0, 1, ...
    """
    n, shard_size = int(n), int(shard_size)
    if n < 0:
        raise ValueError(f"number of samples must be >= 0, got {n}")
    if shard_size < 1:
        raise ValueError(f"shard_size must be >= 1, got {shard_size}")
    return [(s, min(s + shard_size, n)) for s in range(0, n, shard_size)]


def shard_filename(index: int) -> str:
    """Path of shard ``index`` relative to the dataset folder, e.g. ``shards/shard-000042.npz``."""
    return f"{SHARD_DIR}/shard-{int(index):06d}.npz"


def json_default(obj: Any) -> Any:
    """``json.dumps`` fallback for numpy scalars and arrays."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON-able")


def canonical(obj: Any) -> Any:
    """JSON round trip with sorted keys: tuples become lists, numpy scalars Python numbers."""
    return json.loads(json.dumps(obj, sort_keys=True, default=json_default))


#: Marks a key that one of two compared trees lacks.
MISSING = object()


def _leaf_text(obj: Any, limit: int = 160) -> str:
    text = "<missing>" if obj is MISSING else json.dumps(obj, sort_keys=True)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def differences(old: Any, new: Any, prefix: str) -> list[str]:
    """Dotted keys whose values differ between two JSON-like trees, as readable lines.

    A key the old tree lacks and the new one leaves unset (None) is no difference:
    an optional setting added in a later version, not used, must not stop a dataset
    made before it existed from being extended.
    """
    if old is MISSING and new is None:
        return []
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for key in sorted(set(old) | set(new), key=str):
            out += differences(old.get(key, MISSING), new.get(key, MISSING), f"{prefix}.{key}")
        return out
    if old is not MISSING and new is not MISSING and _leaf_text(old, 10**9) == _leaf_text(new, 10**9):
        return []
    return [f"{prefix}: {_leaf_text(old)} vs {_leaf_text(new)}"]


def package_version(name: str) -> str | None:
    """Installed version of a distribution without importing it (None if absent)."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def package_versions(*distributions: str) -> dict[str, str | None]:
    """Versions that can change the bytes of a dataset: python, numpy, zlib, stereohead, then ``distributions``."""
    import stereohead

    versions = {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "zlib": zlib.ZLIB_RUNTIME_VERSION,
        "stereohead": package_version("stereohead") or stereohead.__version__,
    }
    versions.update({name: package_version(name) for name in distributions})
    return versions


def rig_entry(rig: StereoRig) -> dict[str, Any]:
    """``rig.to_dict()`` plus the OpenCV calibration (K1, D1, K2, D2, R, T, image_size)."""
    cal = rig.opencv_calibration()
    entry = dict(rig.to_dict())
    for key in ("K1", "D1", "K2", "D2", "R", "T"):
        entry[key] = (np.asarray(cal[key], dtype=np.float64) + 0.0).tolist()  # + 0.0: no "-0.0"
    entry["image_size"] = list(cal["image_size"])
    return canonical(entry)


def read_manifest(path: Path, format: str, version: int) -> dict[str, Any]:
    """Load ``path/manifest.json`` and check that it is of ``format`` and ``version``.

    Raises
    ------
    NotADatasetError
        Unreadable manifest, another format or another format version.
    """
    file = path / MANIFEST_NAME
    try:
        manifest = json.loads(file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise NotADatasetError(f"{file} is not a readable stereohead manifest: {exc}") from exc
    found = manifest.get("format") if isinstance(manifest, dict) else None
    if found != format:
        raise NotADatasetError(f"{file} is not a {format} manifest (format {found!r}, expected {format!r})"
                               if isinstance(found, str) and found.startswith("stereohead-") else
                               f"{file} is not a stereohead dataset manifest (no format {format!r})")
    found_version = manifest.get("format_version")
    if found_version != version:
        raise NotADatasetError(
            f"{file} has {format} format version {found_version}; this stereohead reads version {version}")
    return manifest


def manifest_bytes(manifest: dict[str, Any]) -> bytes:
    """Serialise with a stable key order: fixed top level, shards sorted by index."""
    shards = manifest["shards"]
    ordered = dict(manifest)
    ordered["shards"] = {k: shards[k] for k in sorted(shards, key=int)}
    return (json.dumps(ordered, indent=2, allow_nan=True) + "\n").encode("utf-8")


# --------------------------------------------------------------------------- field validation


def as_int(value: Any, name: str) -> int:
    """``value`` as a Python int; TypeError naming the field for bools and non-integers."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"sample field {name!r} must be an integer, got {value!r}")
    return int(value)


def as_float(value: Any, name: str) -> float:
    """``value`` as a Python float; TypeError naming the field for bools and non-numbers."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"sample field {name!r} must be a real number, got {value!r}")
    return float(value)


def as_array(value: Any, name: str, shape: tuple[int, ...], kind: str) -> np.ndarray:
    """Check shape and dtype kind (``u8``, ``bool`` or ``float``) of an array; floats are cast to float32."""
    arr = np.asarray(value)
    if arr.shape != shape:
        raise ValueError(f"sample field {name!r} has shape {arr.shape}, expected {shape}")
    if kind == "u8":
        if arr.dtype != np.uint8:
            raise TypeError(f"sample field {name!r} must be uint8, got {arr.dtype}")
        return arr
    if kind == "bool":
        if arr.dtype == np.bool_:
            return arr
        if arr.dtype.kind in "iu" and np.all((arr == 0) | (arr == 1)):
            return arr.astype(bool)
        raise TypeError(f"sample field {name!r} must be bool (or integers 0/1), got {arr.dtype}")
    if arr.dtype.kind not in "fiu":
        raise TypeError(f"sample field {name!r} must be numeric, got {arr.dtype}")
    return arr.astype(np.float32, copy=False)


def stack_columns(cols: Mapping[str, list], fields: Mapping[str, Mapping[str, Any]]) -> dict[str, np.ndarray]:
    """Stack per-item columns into little-endian arrays of each field's ``stored`` dtype.

    ``fields`` maps a field name to its schema (``stored``: dtype string, ``"<U"`` for
    text; ``shape``: per-item shape, empty for scalars), in member order.
    """
    out: dict[str, np.ndarray] = {}
    for key, spec in fields.items():
        stored = spec["stored"]
        if stored == "<U":
            out[key] = np.array(cols[key], dtype=str)
            out[key] = out[key].astype(out[key].dtype.newbyteorder("<"), copy=False)
        else:
            out[key] = np.asarray(np.stack(cols[key]) if spec["shape"] else cols[key], dtype=stored)
    return out


def check_shard_range(shard_index: int, start: int, stop: int, shard_size: int, count: int) -> None:
    """ValueError unless shard ``shard_index`` of size ``shard_size`` can hold ``count`` items ``[start, stop)``."""
    if start != shard_index * shard_size or not (start < stop <= start + shard_size):
        raise ValueError(f"shard {shard_index} of size {shard_size} cannot cover samples [{start}, {stop})")
    if count != stop - start:
        raise ValueError(f"shard {shard_index} covers {stop - start} samples, got {count}")


def store_shard(root: Path, shard_index: int, start: int, stop: int, data: bytes) -> dict[str, Any]:
    """Replace ``root/shards/shard-NNNNNN.npz`` with ``data`` atomically.

    Returns
    -------
    dict
        ``{'index', 'start', 'stop', 'file', 'sha256', 'bytes'}`` for
        :meth:`ShardedWriter.record_shard`.
    """
    rel = shard_filename(shard_index)
    target = root / rel
    target.parent.mkdir(exist_ok=True)
    atomic_write(target, data, prefix=f".{target.name}.")
    return {"index": shard_index, "start": start, "stop": stop, "file": rel,
            "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}


def read_shard(file: str | os.PathLike, sha256: str | None = None, *,
               redo_hint: str = "rerun the command that wrote the dataset to redo it",
               fields: Collection[str] | None = None) -> dict[str, np.ndarray]:
    """Read and decode one shard file into stacked arrays.

    Parameters
    ----------
    file : path-like
        A ``shard-NNNNNN.npz`` file.
    sha256 : str, optional
        Expected checksum (from the manifest); a mismatch raises.
    redo_hint : str
        What the checksum error tells the user to do.
    fields : collection of str, optional
        Decode only these members (and ``index``).

    Returns
    -------
    dict of str to ndarray
        ``index`` and the stored fields, items along axis 0.

    Raises
    ------
    CorruptShardError
        Missing file, checksum mismatch, or undecodable contents.
    """
    file = Path(file)
    try:
        data = file.read_bytes()
    except OSError as exc:
        raise CorruptShardError(f"shard {file} cannot be read: {exc}") from exc
    if sha256 is not None:
        actual = hashlib.sha256(data).hexdigest()
        if actual != sha256:
            raise CorruptShardError(f"shard {file} is corrupt: sha256 {actual[:12]}... does not match "
                                    f"the manifest's {sha256[:12]}...; {redo_hint}")
    return decode_shard(data, label=f"shard {file}", fields=fields)


# --------------------------------------------------------------------------- writer


class ShardedWriter:
    """Create or resume a sharded dataset folder; base class of the format-specific writers.

    A subclass sets :attr:`FORMAT`, :attr:`FORMAT_VERSION` and :attr:`IDENTITY_KEYS`,
    implements :meth:`_new_manifest`, and in its ``__init__`` calls
    ``super().__init__(path, n, shard_size)`` then :meth:`_open` with the manifest
    entries that define its data.
    """

    FORMAT = ""
    FORMAT_VERSION = 0
    #: Top-level manifest keys that must match when a folder is resumed.
    IDENTITY_KEYS: tuple[str, ...] = ()
    #: Keys of a shard info dict stored in the shard's manifest record besides the standard ones.
    RECORD_EXTRAS: tuple[str, ...] = ()

    def __init__(self, path: str | os.PathLike, n: int, shard_size: int):
        self._lock_fd: int | None = None
        self.path = Path(path)
        self.n = int(n)
        self.shard_size = int(shard_size)
        self._ranges = shard_ranges(self.n, self.shard_size)

    def _open(self, wanted: dict[str, Any], verify: bool) -> None:
        """Check, lock, clean and (re)write the manifest of the folder for a run defined by ``wanted``."""
        existing = self._inspect_folder(wanted)  # read-only: raises before touching anything
        self.path.mkdir(parents=True, exist_ok=True)
        self._lock_fd = lock_folder(self.path)
        try:
            existing = self._inspect_folder(wanted)  # again, now that we hold the lock
            self._remove_stale_temps()
            self.manifest = self._new_manifest(wanted) if existing is None else existing
            self.manifest.update(self._run_entries())
            self._drop_invalid_records(verify)
            self._write_manifest()
            (self.path / SHARD_DIR).mkdir(exist_ok=True)
        except BaseException:
            self.close()
            raise

    # ---- hooks

    def _new_manifest(self, wanted: dict[str, Any]) -> dict[str, Any]:
        """Manifest of a new folder (top-level key order is the file's order)."""
        raise NotImplementedError

    def _run_entries(self) -> dict[str, Any]:
        """Manifest entries that describe this run rather than the data (rewritten on every open)."""
        return {"n": self.n}

    def _identity_view(self, manifest: Mapping[str, Any]) -> dict[str, Any]:
        """The entries of a manifest (or of ``wanted``) compared on resume."""
        return {key: manifest.get(key, MISSING) for key in self.IDENTITY_KEYS}

    # ---- setup

    def _inspect_folder(self, wanted: dict[str, Any]) -> dict[str, Any] | None:
        """Existing manifest checked against ``wanted``, or None for a new/empty folder."""
        if self.path.exists() and not self.path.is_dir():
            raise NotADatasetError(f"{self.path} exists and is not a folder")
        if not self.path.exists():
            return None
        if not (self.path / MANIFEST_NAME).exists():
            foreign = [p.name for p in self.path.iterdir() if not is_temp_artefact(p.name)]
            if foreign:
                shown = ", ".join(sorted(foreign)[:5]) + (" ..." if len(foreign) > 5 else "")
                raise NotADatasetError(
                    f"{self.path} is not empty and has no {MANIFEST_NAME}, so it is not a stereohead "
                    f"dataset (contains {shown}); nothing was changed. Choose an empty or new folder.")
            return None
        manifest = read_manifest(self.path, self.FORMAT, self.FORMAT_VERSION)
        old, new = self._identity_view(manifest), self._identity_view(wanted)
        diffs: list[str] = []
        for key in new:
            diffs += differences(old.get(key, MISSING), new[key], key)
        if diffs:
            raise DatasetMismatchError(self.path, diffs)
        return manifest

    def _remove_stale_temps(self) -> None:
        """Delete temporary files left by a killed run (we hold the lock, so none is live)."""
        for folder in (self.path, self.path / SHARD_DIR):
            if folder.is_dir():
                for p in folder.iterdir():
                    if is_temp_artefact(p.name) and p.is_file():
                        p.unlink()

    def _record_is_valid(self, index: int, start: int, stop: int, verify: bool) -> bool:
        """Whether the recorded shard ``index`` covers ``[start, stop)`` and its file is intact."""
        rec = self.manifest["shards"].get(str(index))
        if rec is None or rec.get("start") != start or not (stop <= rec.get("stop", -1) <= start + self.shard_size):
            return False
        file = self.path / rec.get("file", "")
        if rec.get("file") != shard_filename(index) or not file.is_file() or file.stat().st_size != rec.get("bytes"):
            return False
        return not verify or sha256_file(file) == rec.get("sha256")

    def _drop_invalid_records(self, verify: bool) -> None:
        """Forget recorded shards of the requested range that must be redone.

        A shorter shard from a smaller earlier ``n``, a missing or damaged file: the
        record goes before any worker rewrites the file, so the manifest never vouches
        for a file being replaced. Shards beyond this run's ``n`` are left alone.
        """
        for index, (start, stop) in enumerate(self._ranges):
            if str(index) in self.manifest["shards"] and not self._record_is_valid(index, start, stop, verify):
                del self.manifest["shards"][str(index)]

    def _write_manifest(self) -> None:
        self.manifest["complete"] = not self.pending_shards()
        atomic_write(self.path / MANIFEST_NAME, manifest_bytes(self.manifest), prefix=f".{MANIFEST_NAME}.")

    # ---- public API

    def pending_shards(self) -> list[tuple[int, int, int]]:
        """Shards of ``[0, n)`` still to write: ``(shard_index, start, stop)`` in index order."""
        done = self.manifest["shards"]
        return [(i, s, e) for i, (s, e) in enumerate(self._ranges) if str(i) not in done]

    def record_shard(self, info: dict[str, Any]) -> None:
        """Record a written shard in the manifest (atomic rewrite).

        Parameters
        ----------
        info : dict
            The dict returned by the format's ``write_shard`` (see :func:`store_shard`).
        """
        self._check_open()
        index, start, stop = int(info["index"]), int(info["start"]), int(info["stop"])
        if not (0 <= index < len(self._ranges)) or self._ranges[index] != (start, stop):
            raise ValueError(f"shard {index} [{start}, {stop}) is not a shard of this run "
                             f"(n={self.n}, shard_size={self.shard_size})")
        file = self.path / shard_filename(index)
        if info["file"] != shard_filename(index) or not file.is_file() or file.stat().st_size != info["bytes"]:
            raise CorruptShardError(f"shard file {file} is missing or not the one just written")
        self.manifest["shards"][str(index)] = {
            "index": index, "start": start, "stop": stop, "file": info["file"],
            "sha256": str(info["sha256"]), "bytes": int(info["bytes"]),
            **{key: canonical(info[key]) for key in self.RECORD_EXTRAS},
        }
        self._write_manifest()

    def finish(self) -> None:
        """Mark the dataset complete and release the folder.

        Raises
        ------
        RuntimeError
            If shards of ``[0, n)`` are still pending.
        """
        self._check_open()
        pending = self.pending_shards()
        if pending:
            shown = ", ".join(str(p[0]) for p in pending[:10]) + (" ..." if len(pending) > 10 else "")
            raise RuntimeError(f"{len(pending)} shards of {self.path} are still pending ({shown})")
        self._write_manifest()
        self.close()

    def close(self) -> None:
        """Release the folder lock without marking anything (idempotent)."""
        if getattr(self, "_lock_fd", None) is not None:
            os.close(self._lock_fd)  # closing the descriptor releases the flock
            self._lock_fd = None

    def _check_open(self) -> None:
        if self._lock_fd is None and fcntl is not None:
            raise RuntimeError(f"the writer of {self.path} is closed")

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"{type(self).__name__}({str(self.path)!r}, n={self.n}, shard_size={self.shard_size}, "
                f"pending={len(self.pending_shards())})")
