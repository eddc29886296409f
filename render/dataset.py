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
``SAMPLE_FIELDS``) with the samples stacked along axis 0, deflated at level 1. The
archive is written by this module with fixed member dates and attributes, so its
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

import bisect
import errno
import hashlib
import io
import json
import numbers
import os
import platform
import struct
import tempfile
import warnings
import zipfile
import zlib
from collections import OrderedDict
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from stereohead.rig import StereoRig

try:  # POSIX advisory locks; without them (Windows) the single-writer check is skipped
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "FORMAT", "FORMAT_VERSION", "SAMPLE_FIELDS", "ENCODINGS",
    "DatasetError", "DatasetMismatchError", "NotADatasetError", "CorruptShardError",
    "DatasetLockedError",
    "shard_ranges", "shard_filename", "head_box_from_mask", "write_shard", "read_shard",
    "DatasetWriter", "open_dataset", "RenderDataset", "Sample",
]

FORMAT = "stereohead-dataset"
FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"
SHARD_DIR = "shards"

#: Deflate level of the shard members: 1 is the fastest; writing must stay cheap
#: next to rendering, and on the filtered data higher levels gain little.
COMPRESSION_LEVEL = 1

#: Per-sample schema: what the renderer hands to :func:`write_shard` for each sample.
#: ``H, W`` are the rig's ``height, width``; ``L = len(landmark_names)``.
#: ``stored`` is the little-endian dtype in the shard file (stacked over samples).
SAMPLE_FIELDS: dict[str, dict[str, Any]] = {
    "left": {"dtype": "uint8", "shape": ["H", "W", 3], "stored": "|u1",
             "doc": "left (reference) camera image, RGB"},
    "right": {"dtype": "uint8", "shape": ["H", "W", 3], "stored": "|u1",
              "doc": "second camera image, RGB (below the left one for a vertical rig)"},
    "depth": {"dtype": "float32", "shape": ["H", "W"], "stored": "<f4",
              "doc": "left-camera z in metres, NaN where no surface; any float dtype is cast "
                     "to float32. Disparity is not stored: the reader computes it with "
                     "StereoRig.depth_to_disparity"},
    "mask": {"dtype": "bool", "shape": ["H", "W"], "stored": "|b1",
             "doc": "head pixels in the left image (bool, or integers 0/1)"},
    "pose": {"dtype": "float32", "shape": [3], "stored": "<f4",
             "doc": "head pose pan, tilt, roll in degrees (stereohead.pose convention)"},
    "landmarks_3d": {"dtype": "float32", "shape": ["L", 3], "stored": "<f4",
                     "doc": "landmarks in the left-camera frame, metres, order of landmark_names"},
    "landmarks_2d": {"dtype": "float32", "shape": ["L", 2], "stored": "<f4",
                     "doc": "landmarks in left-image pixels (x, y), order of landmark_names"},
    "identity": {"dtype": "int", "shape": [], "stored": "<i8", "doc": "head identity id"},
    "lighting": {"dtype": "str", "shape": [], "stored": "<U", "doc": "lighting preset name"},
    "lux": {"dtype": "float", "shape": [], "stored": "<f8", "doc": "illuminance at the head, lux"},
    "scenario": {"dtype": "str", "shape": [], "stored": "<U", "doc": "scenario name"},
    "sequence": {"dtype": "int", "shape": [], "stored": "<i8", "doc": "sequence id"},
    "frame": {"dtype": "int", "shape": [], "stored": "<i8", "doc": "frame number in the sequence"},
    "head_box": {"dtype": "int32", "shape": [4], "stored": "<i4", "optional": True,
                 "doc": "x0, y0, x1, y1 (x1, y1 exclusive) of the mask, -1s if the mask is "
                        "empty; computed by the writer from the mask (if given it must match)"},
    "meta": {"dtype": "dict", "shape": [], "stored": "<U", "optional": True,
             "doc": "JSON-able per-sample extras (exposure, gain, person position, room id...), "
                    "stored as JSON text with sorted keys; default {}"},
}
#: Fields the renderer must provide in every sample dict.
REQUIRED_FIELDS = tuple(k for k, v in SAMPLE_FIELDS.items() if not v.get("optional"))

#: Filters applied before deflate, by stored member name (others: "raw").
ENCODINGS = {"left": "up-delta", "right": "up-delta", "depth": "byte-shuffle"}


# --------------------------------------------------------------------------- errors


class DatasetError(Exception):
    """Base class of the dataset errors."""


class DatasetMismatchError(DatasetError, ValueError):
    """An existing dataset was made with other settings than this run's.

    Attributes
    ----------
    differences : list of str
        One line per differing key: ``"key: existing vs this run"``.
    """

    def __init__(self, path: Path, differences: list[str]):
        self.path = Path(path)
        self.differences = list(differences)
        lines = "\n  ".join(self.differences)
        super().__init__(
            f"{path} holds a dataset made with other settings; refusing to mix them "
            f"(nothing was changed). Differing keys (existing vs this run):\n  {lines}\n"
            "Write to a new folder, or rerun with the original settings.")


class NotADatasetError(DatasetError, ValueError):
    """The folder exists but is not a stereohead dataset."""


class CorruptShardError(DatasetError, IOError):
    """A shard file is missing, truncated or does not match its manifest checksum."""


class DatasetLockedError(DatasetError, RuntimeError):
    """Another writer holds the dataset folder."""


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


def head_box_from_mask(mask: np.ndarray) -> np.ndarray:
    """Bounding box ``(x0, y0, x1, y1)`` (exclusive end) of a boolean mask, -1s if empty.

    Parameters
    ----------
    mask : (H, W) bool array

    Returns
    -------
    (4,) int32 array
    """
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return np.full(4, -1, dtype=np.int32)
    cols = np.flatnonzero(mask.any(axis=0))
    return np.array([cols[0], rows[0], cols[-1] + 1, rows[-1] + 1], dtype=np.int32)


def _json_default(obj: Any) -> Any:
    """``json.dumps`` fallback for numpy scalars and arrays."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON-able")


def _canonical(obj: Any) -> Any:
    """JSON round trip with sorted keys: tuples become lists, numpy scalars Python numbers."""
    return json.loads(json.dumps(obj, sort_keys=True, default=_json_default))


def _leaf_text(obj: Any, limit: int = 160) -> str:
    text = "<missing>" if obj is _MISSING else json.dumps(obj, sort_keys=True)
    return text if len(text) <= limit else text[: limit - 3] + "..."


_MISSING = object()


def _differences(old: Any, new: Any, prefix: str) -> list[str]:
    """Dotted keys whose values differ between two JSON-like trees, as readable lines."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for key in sorted(set(old) | set(new), key=str):
            out += _differences(old.get(key, _MISSING), new.get(key, _MISSING), f"{prefix}.{key}")
        return out
    if old is not _MISSING and new is not _MISSING and _leaf_text(old, 10**9) == _leaf_text(new, 10**9):
        return []
    return [f"{prefix}: {_leaf_text(old)} vs {_leaf_text(new)}"]


def _package_version(name: str) -> str | None:
    """Installed version of a distribution without importing it (None if absent)."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def package_versions() -> dict[str, str | None]:
    """Versions that can change the bytes of a dataset (python, numpy, zlib, renderer)."""
    import stereohead

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "zlib": zlib.ZLIB_RUNTIME_VERSION,
        "stereohead": _package_version("stereohead") or stereohead.__version__,
        "mitsuba": _package_version("mitsuba"),
        "drjit": _package_version("drjit"),
    }


def _rig_entry(rig: StereoRig) -> dict[str, Any]:
    """``rig.to_dict()`` plus the OpenCV calibration (K1, D1, K2, D2, R, T, image_size)."""
    cal = rig.opencv_calibration()
    entry = dict(rig.to_dict())
    for key in ("K1", "D1", "K2", "D2", "R", "T"):
        entry[key] = (np.asarray(cal[key], dtype=np.float64) + 0.0).tolist()  # + 0.0: no "-0.0"
    entry["image_size"] = list(cal["image_size"])
    return _canonical(entry)


def _fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (no-op where directories cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. Windows
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _atomic_write(path: Path, data: bytes, prefix: str) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder + fsync + replace."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=prefix, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    _fsync_dir(path.parent)


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _is_temp_artefact(name: str) -> bool:
    """Names of the temporary files this module creates (safe to delete when stale)."""
    return name.startswith(".") and name.endswith(".tmp")


def _read_manifest(path: Path) -> dict[str, Any]:
    """Load and sanity-check ``path/manifest.json``."""
    file = path / MANIFEST_NAME
    try:
        manifest = json.loads(file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise NotADatasetError(f"{file} is not a readable stereohead manifest: {exc}") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise NotADatasetError(f"{file} is not a stereohead dataset manifest (no format {FORMAT!r})")
    version = manifest.get("format_version")
    if version != FORMAT_VERSION:
        raise NotADatasetError(
            f"{file} has dataset format version {version}; this stereohead reads version {FORMAT_VERSION}")
    return manifest


def _manifest_bytes(manifest: dict[str, Any]) -> bytes:
    """Serialise with a stable key order: fixed top level, shards sorted by index."""
    shards = manifest["shards"]
    ordered = dict(manifest)
    ordered["shards"] = {k: shards[k] for k in sorted(shards, key=int)}
    return (json.dumps(ordered, indent=2, allow_nan=True) + "\n").encode("utf-8")


# --------------------------------------------------------------------------- shard encoding


def _as_int(value: Any, name: str) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"sample field {name!r} must be an integer, got {value!r}")
    return int(value)


def _as_float(value: Any, name: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"sample field {name!r} must be a real number, got {value!r}")
    return float(value)


def _as_array(value: Any, name: str, shape: tuple[int, ...], kind: str) -> np.ndarray:
    """Check shape and dtype kind of one sample array; floats are cast to float32."""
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


def _sample_columns(samples: list[dict], height: int, width: int, n_landmarks: int) -> dict[str, list]:
    """Validate the sample dicts and gather each field into a list (one entry per sample)."""
    cols: dict[str, list] = {k: [] for k in SAMPLE_FIELDS}
    for pos, sample in enumerate(samples):
        missing = [k for k in REQUIRED_FIELDS if k not in sample]
        unknown = [k for k in sample if k not in SAMPLE_FIELDS]
        if missing or unknown:
            raise ValueError(f"sample {pos} of the shard: missing fields {missing}, unknown fields {unknown}")
        mask = _as_array(sample["mask"], "mask", (height, width), "bool")
        box = head_box_from_mask(mask)
        if sample.get("head_box") is not None and not np.array_equal(np.asarray(sample["head_box"]), box):
            raise ValueError(f"sample {pos}: head_box {np.asarray(sample['head_box']).tolist()} does not "
                             f"match the mask's box {box.tolist()}")
        meta = sample.get("meta") or {}
        if not isinstance(meta, dict):
            raise TypeError(f"sample {pos}: meta must be a dict, got {type(meta).__name__}")
        cols["left"].append(_as_array(sample["left"], "left", (height, width, 3), "u8"))
        cols["right"].append(_as_array(sample["right"], "right", (height, width, 3), "u8"))
        cols["depth"].append(_as_array(sample["depth"], "depth", (height, width), "float"))
        cols["mask"].append(mask)
        cols["pose"].append(_as_array(sample["pose"], "pose", (3,), "float"))
        cols["landmarks_3d"].append(_as_array(sample["landmarks_3d"], "landmarks_3d", (n_landmarks, 3), "float"))
        cols["landmarks_2d"].append(_as_array(sample["landmarks_2d"], "landmarks_2d", (n_landmarks, 2), "float"))
        for key in ("identity", "sequence", "frame"):
            cols[key].append(_as_int(sample[key], key))
        cols["lux"].append(_as_float(sample["lux"], "lux"))
        for key in ("lighting", "scenario"):
            if not isinstance(sample[key], str):
                raise TypeError(f"sample field {key!r} must be a str, got {sample[key]!r}")
            cols[key].append(sample[key])
        cols["head_box"].append(box)
        cols["meta"].append(json.dumps(meta, sort_keys=True, separators=(",", ":"), default=_json_default))
    return cols


def _stack(cols: dict[str, list]) -> dict[str, np.ndarray]:
    """Stack the per-sample columns into little-endian arrays (decoded form)."""
    out: dict[str, np.ndarray] = {}
    for key, spec in SAMPLE_FIELDS.items():
        stored = spec["stored"]
        if stored == "<U":
            out[key] = np.array(cols[key], dtype=str)
            out[key] = out[key].astype(out[key].dtype.newbyteorder("<"), copy=False)
        else:
            out[key] = np.asarray(np.stack(cols[key]) if spec["shape"] else cols[key], dtype=stored)
    return out


def _encode(name: str, arr: np.ndarray) -> np.ndarray:
    """Apply the member's filter (see ``ENCODINGS``)."""
    encoding = ENCODINGS.get(name, "raw")
    if encoding == "up-delta":  # (N, H, W, C) uint8: row differences modulo 256
        out = arr.copy()
        np.subtract(arr[:, 1:], arr[:, :-1], out=out[:, 1:])
        return out
    if encoding == "byte-shuffle":  # (N, H, W) <f4 -> (N, 4, H*W) uint8 byte planes
        planes = arr.view(np.uint8).reshape(arr.shape[0], -1, 4)
        return np.ascontiguousarray(planes.transpose(0, 2, 1))
    return arr


def _decode(name: str, arr: np.ndarray, info: dict[str, Any]) -> np.ndarray:
    """Invert :func:`_encode` using the member description from ``header.json``."""
    encoding = info.get("encoding", "raw")
    if encoding == "up-delta":
        return np.cumsum(arr, axis=1, dtype=np.uint8)
    if encoding == "byte-shuffle":
        flat = np.ascontiguousarray(arr.transpose(0, 2, 1))
        return flat.view(info["dtype"]).reshape(info["shape"])
    if encoding != "raw":
        raise CorruptShardError(f"unknown encoding {encoding!r} of member {name!r}")
    return arr


def _npy_parts(arr: np.ndarray) -> tuple[bytes, memoryview]:
    """``.npy`` file of ``arr`` as (header, data view): the bytes of ``np.save``, without copies."""
    arr = np.ascontiguousarray(arr)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, np.lib.format.header_data_from_array_1_0(arr))
    return header.getvalue(), memoryview(arr.reshape(-1).view(np.uint8))


_ZIP_LOCAL = struct.Struct("<4s5H3L2H")
_ZIP_CENTRAL = struct.Struct("<4s4B4H3L5H2L")
_ZIP_END = struct.Struct("<4s4H2LH")
_DOS_TIME, _DOS_DATE = 0, (1 << 5) | 1  # 1980-01-01 00:00:00, the zip epoch


def _deflate(parts: Sequence[bytes | memoryview], strategy: int) -> bytes:
    comp = zlib.compressobj(COMPRESSION_LEVEL, zlib.DEFLATED, -15, 8, strategy)
    return b"".join([comp.compress(p) for p in parts] + [comp.flush()])


def _best_strategy(data: memoryview, trial: int = 1 << 17) -> int:
    """Deflate strategy for a filtered image member, chosen on a slice from its middle.

    Noisy images (the sensor model adds noise) compress better *and* faster with
    Huffman-only coding of the residuals; clean renders need LZ77 matching. The
    choice depends only on the data, so the bytes stay deterministic.
    """
    mid = max(0, len(data) // 2 - trial // 2)
    chunk = [data[mid: mid + trial]]
    huffman = len(_deflate(chunk, zlib.Z_HUFFMAN_ONLY))
    return zlib.Z_HUFFMAN_ONLY if huffman <= len(_deflate(chunk, zlib.Z_DEFAULT_STRATEGY)) else zlib.Z_DEFAULT_STRATEGY


#: Threads compressing the members of a shard in parallel: the render worker's own
#: cores are idle while it writes, so this shortens the write without slowing others.
_COMPRESS_THREADS = max(1, min(4, os.cpu_count() or 1))


def _pack_member(parts: Sequence[bytes | memoryview], strategy: int) -> tuple[int, int, int, bytes]:
    """``(crc32, size, zip method, payload)`` of one member: deflated, or stored if that is smaller."""
    size = sum(len(p) for p in parts)
    crc = 0
    for p in parts:
        crc = zlib.crc32(p, crc)
    packed = _deflate(parts, strategy)
    if len(packed) < size:
        return crc, size, 8, packed
    return crc, size, 0, b"".join(parts)


def _zip_bytes(members: list[tuple[str, Sequence[bytes | memoryview], int]]) -> bytes:
    """A zip archive of ``(name, data parts, deflate strategy)`` members with fixed metadata.

    Written by hand rather than with :mod:`zipfile` so that the deflate strategy can
    be chosen per member, no data is copied, and every header byte is fixed here
    (date 1980-01-01, permissions 0644, Unix host) independently of the Python
    version. Members that do not shrink are stored. Readable by :mod:`zipfile` and
    ``np.load``.
    """
    with ThreadPoolExecutor(max_workers=_COMPRESS_THREADS) as pool:  # zlib releases the GIL
        packed_members = list(pool.map(lambda m: _pack_member(m[1], m[2]), members))
    out = io.BytesIO()
    central = []
    for (name, parts, _), (crc, size, method, payload) in zip(members, packed_members):
        raw_name = name.encode("ascii")
        offset = out.tell()
        if max(size, offset + len(payload)) >= 0xFFFFFFFF:
            raise ValueError("shard too large for a plain zip file (4 GiB); use a smaller shard_size")
        out.write(_ZIP_LOCAL.pack(b"PK\x03\x04", 20, 0, method, _DOS_TIME, _DOS_DATE, crc, len(payload),
                                  size, len(raw_name), 0))
        out.write(raw_name)
        out.write(payload)
        central.append(_ZIP_CENTRAL.pack(b"PK\x01\x02", 20, 3, 20, 0, 0, method, _DOS_TIME, _DOS_DATE, crc,
                                         len(payload), size, len(raw_name), 0, 0, 0, 0, 0o644 << 16, offset)
                       + raw_name)
    start = out.tell()
    for entry in central:
        out.write(entry)
    out.write(_ZIP_END.pack(b"PK\x05\x06", 0, 0, len(central), len(central), out.tell() - start, start, 0))
    return out.getvalue()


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
    members: list[tuple[str, list, int]] = []
    infos = []
    arrays = {"index": np.arange(start, stop, dtype="<i8"), **arrays}
    for name, arr in arrays.items():
        encoding = ENCODINGS.get(name, "raw")
        header, data = _npy_parts(_encode(name, arr))
        strategy = _best_strategy(data) if encoding == "up-delta" else zlib.Z_DEFAULT_STRATEGY
        members.append((f"{name}.npy", [header, data], strategy))
        infos.append({"name": name, "encoding": encoding, "dtype": arr.dtype.str, "shape": list(arr.shape)})
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "index": int(index),
              "start": int(start), "stop": int(stop), "members": infos}
    header_bytes = json.dumps(header, indent=1).encode("utf-8")
    return _zip_bytes([("header.json", [header_bytes], zlib.Z_DEFAULT_STRATEGY)] + members)


def decode_shard(data: bytes, label: str = "shard") -> dict[str, np.ndarray]:
    """Decode shard bytes into stacked arrays (``index`` plus every field of ``SAMPLE_FIELDS``).

    Raises
    ------
    CorruptShardError
        If the bytes are not a readable shard.
    """
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            header = json.loads(zf.read("header.json"))
            out = {}
            for info in header["members"]:
                raw = np.lib.format.read_array(io.BytesIO(zf.read(info["name"] + ".npy")),
                                               allow_pickle=False)
                out[info["name"]] = _decode(info["name"], raw, info)
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, zlib.error) as exc:
        raise CorruptShardError(f"{label} is corrupt or truncated: {exc}") from exc
    return out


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
    manifest = _read_manifest(root)
    shard_index, start, stop = int(shard_index), int(start), int(stop)
    size = int(manifest["shard_size"])
    if start != shard_index * size or not (start < stop <= start + size):
        raise ValueError(f"shard {shard_index} of size {size} cannot cover samples [{start}, {stop})")
    if len(samples) != stop - start:
        raise ValueError(f"shard {shard_index} covers {stop - start} samples, got {len(samples)}")
    rig = manifest["rig"]
    cols = _sample_columns(samples, int(rig["height"]), int(rig["width"]), len(manifest["landmark_names"]))
    data = encode_shard(shard_index, start, stop, _stack(cols))
    rel = shard_filename(shard_index)
    target = root / rel
    target.parent.mkdir(exist_ok=True)
    _atomic_write(target, data, prefix=f".{target.name}.")
    return {"index": shard_index, "start": start, "stop": stop, "file": rel,
            "sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}


def read_shard(file: str | os.PathLike, sha256: str | None = None) -> dict[str, np.ndarray]:
    """Read and decode one shard file into stacked arrays.

    Parameters
    ----------
    file : path-like
        A ``shard-NNNNNN.npz`` file.
    sha256 : str, optional
        Expected checksum (from the manifest); a mismatch raises.

    Returns
    -------
    dict of str to ndarray
        ``index`` and every field of ``SAMPLE_FIELDS`` (``meta`` as JSON strings),
        samples along axis 0.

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
                                    f"the manifest's {sha256[:12]}...; rerun the render command to redo it")
    return decode_shard(data, label=f"shard {file}")


# --------------------------------------------------------------------------- writer


class DatasetWriter:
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
        Camera rig; fixes the image size.
    n : int
        Number of samples this run should make sure exist.
    shard_size : int
        Samples per shard file.
    extra_meta : dict, optional
        JSON-able metadata stored in the manifest and checked like the settings on
        resume (so it must not contain run-specific values such as times).
        ``extra_meta['landmark_names']`` names the landmark rows.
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

    write_shard = staticmethod(write_shard)

    def __init__(self, path: str | os.PathLike, settings: dict, rig: StereoRig, n: int,
                 shard_size: int, extra_meta: dict | None = None, *, verify: bool = True):
        self._lock_fd: int | None = None
        self.path = Path(path)
        self.n = int(n)
        self.shard_size = int(shard_size)
        self._ranges = shard_ranges(self.n, self.shard_size)
        wanted = self._identity(settings, rig, extra_meta)
        existing = self._inspect_folder(wanted)  # read-only: raises before touching anything
        self.path.mkdir(parents=True, exist_ok=True)
        self._acquire_lock()
        try:
            existing = self._inspect_folder(wanted)  # again, now that we hold the lock
            self._remove_stale_temps()
            self.manifest = self._new_manifest(wanted) if existing is None else existing
            self.manifest["n"] = self.n
            self._drop_invalid_records(verify)
            self._write_manifest()
            (self.path / SHARD_DIR).mkdir(exist_ok=True)
        except BaseException:
            self.close()
            raise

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

    def _inspect_folder(self, wanted: dict[str, Any]) -> dict[str, Any] | None:
        """Existing manifest checked against ``wanted``, or None for a new/empty folder."""
        if self.path.exists() and not self.path.is_dir():
            raise NotADatasetError(f"{self.path} exists and is not a folder")
        if not self.path.exists():
            return None
        if not (self.path / MANIFEST_NAME).exists():
            foreign = [p.name for p in self.path.iterdir() if not _is_temp_artefact(p.name)]
            if foreign:
                shown = ", ".join(sorted(foreign)[:5]) + (" ..." if len(foreign) > 5 else "")
                raise NotADatasetError(
                    f"{self.path} is not empty and has no {MANIFEST_NAME}, so it is not a stereohead "
                    f"dataset (contains {shown}); nothing was changed. Choose an empty or new folder.")
            return None
        manifest = _read_manifest(self.path)
        diffs: list[str] = []
        for key in ("shard_size", "seed", "settings", "rig", "landmark_names", "storage",
                    "versions", "extra_meta"):
            diffs += _differences(manifest.get(key, _MISSING), wanted[key], key)
        if diffs:
            raise DatasetMismatchError(self.path, diffs)
        return manifest

    def _new_manifest(self, wanted: dict[str, Any]) -> dict[str, Any]:
        """Manifest of a new dataset (top-level key order is the file's order)."""
        return {
            "format": FORMAT, "format_version": FORMAT_VERSION, "complete": False,
            "n": self.n, "shard_size": self.shard_size, "seed": wanted["seed"],
            "settings": wanted["settings"], "rig": wanted["rig"],
            "landmark_names": wanted["landmark_names"],
            "fields": _canonical(SAMPLE_FIELDS), "storage": wanted["storage"],
            "versions": wanted["versions"], "extra_meta": wanted["extra_meta"], "shards": {},
        }

    def _acquire_lock(self) -> None:
        if fcntl is None:  # pragma: no cover
            return
        fd = os.open(self.path, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise DatasetLockedError(f"another writer is writing to {self.path}; "
                                         "wait for it to finish or stop it") from exc
            raise
        self._lock_fd = fd

    def _remove_stale_temps(self) -> None:
        """Delete temporary files left by a killed run (we hold the lock, so none is live)."""
        for folder in (self.path, self.path / SHARD_DIR):
            if folder.is_dir():
                for p in folder.iterdir():
                    if _is_temp_artefact(p.name) and p.is_file():
                        p.unlink()

    def _record_is_valid(self, index: int, start: int, stop: int, verify: bool) -> bool:
        """Whether the recorded shard ``index`` covers ``[start, stop)`` and its file is intact."""
        rec = self.manifest["shards"].get(str(index))
        if rec is None or rec.get("start") != start or not (stop <= rec.get("stop", -1) <= start + self.shard_size):
            return False
        file = self.path / rec.get("file", "")
        if rec.get("file") != shard_filename(index) or not file.is_file() or file.stat().st_size != rec.get("bytes"):
            return False
        return not verify or _sha256_file(file) == rec.get("sha256")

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
        _atomic_write(self.path / MANIFEST_NAME, _manifest_bytes(self.manifest), prefix=f".{MANIFEST_NAME}.")

    # ---- public API

    @property
    def landmark_names(self) -> list[str]:
        """Names of the landmark rows of ``landmarks_3d`` / ``landmarks_2d``."""
        return list(self.manifest["landmark_names"])

    def pending_shards(self) -> list[tuple[int, int, int]]:
        """Shards of ``[0, n)`` still to write: ``(shard_index, start, stop)`` in index order."""
        done = self.manifest["shards"]
        return [(i, s, e) for i, (s, e) in enumerate(self._ranges) if str(i) not in done]

    def record_shard(self, info: dict[str, Any]) -> None:
        """Record a shard written by :func:`write_shard` in the manifest (atomic rewrite).

        Parameters
        ----------
        info : dict
            The dict returned by :func:`write_shard`.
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

    def __enter__(self) -> "DatasetWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"DatasetWriter({str(self.path)!r}, n={self.n}, shard_size={self.shard_size}, "
                f"pending={len(self.pending_shards())})")


# --------------------------------------------------------------------------- reader


@dataclass
class Sample:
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
    """

    index: int
    left: np.ndarray
    right: np.ndarray
    depth: np.ndarray
    disparity: np.ndarray
    mask: np.ndarray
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

    @property
    def pan(self) -> float:
        return float(self.pose[0])

    @property
    def tilt(self) -> float:
        return float(self.pose[1])

    @property
    def roll(self) -> float:
        return float(self.pose[2])

    @property
    def landmarks(self) -> dict[str, dict[str, np.ndarray]]:
        """``{name: {'3d': (3,) metres, '2d': (2,) pixels}}`` in landmark order."""
        return {name: {"3d": self.landmarks_3d[i], "2d": self.landmarks_2d[i]}
                for i, name in enumerate(self.landmark_names)}


class RenderDataset(Sequence):
    """Read-only view of a dataset folder, indexable by sample.

    Serves the longest run of complete shards from sample 0: shards recorded in the
    manifest, in index order, with no gap. A dataset still being written (or
    interrupted) is therefore readable up to its first missing shard; a warning says
    how many recorded samples lie beyond such a gap. ``len`` may exceed the
    manifest's ``n`` if an earlier run asked for more samples.

    Parameters
    ----------
    path : path-like
        Dataset folder.
    cache_shards : int
        Decoded shards kept in memory (LRU), so that sequential access decodes each
        shard once.

    Attributes
    ----------
    path : Path
    manifest : dict
    rig : StereoRig
    landmark_names : tuple of str
    """

    def __init__(self, path: str | os.PathLike, cache_shards: int = 2):
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"dataset folder {self.path} does not exist")
        if not self.path.is_dir() or not (self.path / MANIFEST_NAME).is_file():
            raise NotADatasetError(f"{self.path} is not a stereohead dataset (no {MANIFEST_NAME})")
        self.manifest = _read_manifest(self.path)
        self.rig = StereoRig.from_dict(self.manifest["rig"])
        self.landmark_names = tuple(self.manifest["landmark_names"])
        self._cache_size = max(1, int(cache_shards))
        self._cache: OrderedDict[int, dict[str, np.ndarray]] = OrderedDict()
        self._shards = self._contiguous_shards()
        self._starts = [rec["start"] for rec in self._shards]
        self._len = self._shards[-1]["stop"] if self._shards else 0

    def _contiguous_shards(self) -> list[dict[str, Any]]:
        """Recorded shards 0, 1, ... up to the first gap (warns about what lies beyond)."""
        recorded = self.manifest.get("shards", {})
        size = int(self.manifest["shard_size"])
        out: list[dict[str, Any]] = []
        while str(len(out)) in recorded:
            rec = recorded[str(len(out))]
            if rec["start"] != len(out) * size or (out and out[-1]["stop"] != rec["start"]):
                break
            out.append(rec)
            if rec["stop"] != rec["start"] + size:  # a short shard ends the dataset
                break
        beyond = sum(r["stop"] - r["start"] for k, r in recorded.items() if int(k) >= len(out))
        if beyond:
            warnings.warn(f"{self.path}: shard {len(out)} is not complete; reading the first "
                          f"{out[-1]['stop'] if out else 0} samples, {beyond} more recorded samples lie "
                          "beyond the gap (rerun the render command to resume)", stacklevel=3)
        return out

    # ---- metadata

    @property
    def complete(self) -> bool:
        """Whether the last render run finished all the samples it asked for."""
        return bool(self.manifest.get("complete")) and self._len >= int(self.manifest["n"])

    @property
    def settings(self) -> dict:
        return self.manifest["settings"]

    @property
    def seed(self) -> int:
        return int(self.manifest["seed"])

    def __len__(self) -> int:
        return self._len

    def __repr__(self) -> str:
        state = "complete" if self.complete else f"partial, n={self.manifest['n']}"
        return f"RenderDataset({str(self.path)!r}, {self._len} samples, {state})"

    # ---- access

    def shard_arrays(self, k: int) -> dict[str, np.ndarray]:
        """Decoded stacked arrays of the ``k``-th readable shard (cached; do not modify)."""
        if k in self._cache:
            self._cache.move_to_end(k)
            return self._cache[k]
        rec = self._shards[k]
        arrays = read_shard(self.path / rec["file"], sha256=rec["sha256"])
        if arrays["index"].shape != (rec["stop"] - rec["start"],) or arrays["index"][0] != rec["start"]:
            raise CorruptShardError(f"shard {self.path / rec['file']} does not hold samples "
                                    f"[{rec['start']}, {rec['stop']})")
        self._cache[k] = arrays
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return arrays

    def _sample(self, i: int) -> Sample:
        k = bisect.bisect_right(self._starts, i) - 1
        a = self.shard_arrays(k)
        j = i - self._shards[k]["start"]
        depth = a["depth"][j].copy()
        disparity = self.rig.depth_to_disparity(depth).astype(np.float32)
        return Sample(
            index=i, left=a["left"][j].copy(), right=a["right"][j].copy(), depth=depth,
            disparity=disparity, mask=a["mask"][j].copy(), pose=a["pose"][j].copy(),
            landmarks_3d=a["landmarks_3d"][j].copy(), landmarks_2d=a["landmarks_2d"][j].copy(),
            landmark_names=self.landmark_names, identity=int(a["identity"][j]),
            lighting=str(a["lighting"][j]), lux=float(a["lux"][j]), scenario=str(a["scenario"][j]),
            sequence=int(a["sequence"][j]), frame=int(a["frame"][j]),
            head_box=a["head_box"][j].copy(), meta=json.loads(str(a["meta"][j])),
        )

    def __getitem__(self, i):  # type: ignore[override]
        """Sample ``i`` (negative counts from the end); a slice gives a list of samples."""
        if isinstance(i, slice):
            return [self._sample(j) for j in range(*i.indices(self._len))]
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, numbers.Integral):
            raise TypeError(f"dataset indices must be integers or slices, not {type(i).__name__}")
        i = int(i)
        if i < 0:
            i += self._len
        if not 0 <= i < self._len:
            raise IndexError(f"sample index out of range for a dataset of {self._len} samples")
        return self._sample(i)

    def __iter__(self) -> Iterator[Sample]:
        for i in range(self._len):
            yield self._sample(i)

    def verify(self) -> None:
        """Check every readable shard against its manifest checksum.

        Raises
        ------
        CorruptShardError
            Naming the first bad shard.
        """
        for rec in self._shards:
            file = self.path / rec["file"]
            if not file.is_file():
                raise CorruptShardError(f"shard {file} is missing")
            if _sha256_file(file) != rec["sha256"]:
                raise CorruptShardError(f"shard {file} is corrupt: sha256 does not match the manifest")

    def __getstate__(self) -> dict[str, Any]:  # e.g. for DataLoader workers: no cached shards
        state = dict(self.__dict__)
        state["_cache"] = OrderedDict()
        return state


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
