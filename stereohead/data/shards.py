"""The shard file codec: stacked numpy arrays to deterministic zip bytes and back.

A shard file is a zip archive holding ``header.json`` (format, shard index, item
range, member encodings) and one ``.npy`` member per field, items stacked along
axis 0, deflated at level :data:`COMPRESSION_LEVEL`, written with fixed member
dates and attributes so its bytes depend only on its arrays (and the zlib/numpy
versions the manifest records). Members may be filtered before compression
(:func:`encode_member`): ``up-delta`` (uint8 images as row differences modulo 256,
the "up" predictor of PNG, Huffman-only deflate when that is smaller) and
``byte-shuffle`` (the four bytes of each float32 in separate planes).
"""

from __future__ import annotations

import io
import json
import os
import struct
import zipfile
import zlib
from collections.abc import Collection, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from stereohead.data.errors import CorruptShardError

__all__ = ["COMPRESSION_LEVEL", "encode_member", "decode_member", "encode_shard", "decode_shard"]

#: Deflate level of the shard members: 1 is the fastest; writing must stay cheap
#: next to computing the data, and on the filtered data higher levels gain little.
COMPRESSION_LEVEL = 1


def encode_member(arr: np.ndarray, encoding: str) -> np.ndarray:
    """Filter a stacked array before deflate: ``raw``, ``up-delta`` or ``byte-shuffle``."""
    if encoding == "up-delta":  # (N, H, W, C) uint8: row differences modulo 256
        out = arr.copy()
        np.subtract(arr[:, 1:], arr[:, :-1], out=out[:, 1:])
        return out
    if encoding == "byte-shuffle":  # (N, ...) <f4 -> (N, 4, prod(...)) uint8 byte planes
        planes = arr.view(np.uint8).reshape(arr.shape[0], -1, 4)
        return np.ascontiguousarray(planes.transpose(0, 2, 1))
    return arr


def decode_member(name: str, arr: np.ndarray, info: dict[str, Any]) -> np.ndarray:
    """Invert :func:`encode_member` using the member description from ``header.json``."""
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


#: Threads compressing the members of a shard in parallel: the writing worker's own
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


def encode_shard(arrays: Mapping[str, np.ndarray], *, format: str, format_version: int, index: int,
                 start: int, stop: int, encodings: Mapping[str, str]) -> bytes:
    """Deterministic bytes of a shard file holding the stacked ``arrays`` of items ``[start, stop)``.

    Parameters
    ----------
    arrays : mapping of str to ndarray
        One stacked array per field (first axis: item), in member order; an
        ``index`` member (``arange(start, stop)``) is put first.
    format, format_version : str, int
        Written into ``header.json``.
    index, start, stop : int
        Shard index and item range.
    encodings : mapping of str to str
        Filter of each member (see :func:`encode_member`); members not named are raw.

    Returns
    -------
    bytes
        Zip archive bytes that depend only on the arguments.
    """
    members: list[tuple[str, list, int]] = []
    infos = []
    arrays = {"index": np.arange(start, stop, dtype="<i8"), **arrays}
    for name, arr in arrays.items():
        encoding = encodings.get(name, "raw")
        header, data = _npy_parts(encode_member(arr, encoding))
        strategy = _best_strategy(data) if encoding == "up-delta" else zlib.Z_DEFAULT_STRATEGY
        members.append((f"{name}.npy", [header, data], strategy))
        infos.append({"name": name, "encoding": encoding, "dtype": arr.dtype.str, "shape": list(arr.shape)})
    header = {"format": format, "format_version": format_version, "index": int(index),
              "start": int(start), "stop": int(stop), "members": infos}
    header_bytes = json.dumps(header, indent=1).encode("utf-8")
    return _zip_bytes([("header.json", [header_bytes], zlib.Z_DEFAULT_STRATEGY)] + members)


def decode_shard(data: bytes, label: str = "shard", fields: Collection[str] | None = None) -> dict[str, np.ndarray]:
    """Decode shard bytes into stacked arrays (``index`` plus every stored field).

    Parameters
    ----------
    data : bytes
        A shard file's bytes.
    label : str
        Names the shard in errors.
    fields : collection of str, optional
        Decode only these members (and ``index``), skipping the cost of the others.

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
                if fields is not None and info["name"] != "index" and info["name"] not in fields:
                    continue
                raw = np.lib.format.read_array(io.BytesIO(zf.read(info["name"] + ".npy")),
                                               allow_pickle=False)
                out[info["name"]] = decode_member(info["name"], raw, info)
    except (zipfile.BadZipFile, KeyError, ValueError, OSError, zlib.error) as exc:
        raise CorruptShardError(f"{label} is corrupt or truncated: {exc}") from exc
    return out
