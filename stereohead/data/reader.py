"""Reading a sharded dataset folder back (no Mitsuba, no cv2): the base of the format readers.

:class:`ShardedReader` serves the items of a folder that :class:`stereohead.data.storage.ShardedWriter`
wrote (the layout and guarantees are :mod:`stereohead.data.storage`'s), checking each shard
against the manifest's checksum as it is decoded; :class:`PoseAngles` gives a stored item's
pose as named angles. :class:`stereohead.data.renders.RenderDataset` and
:class:`stereohead.data.patterns.PatternDataset` are its two formats.
"""

from __future__ import annotations

import bisect
import numbers
import os
import warnings
from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from stereohead.data.errors import CorruptShardError, NotADatasetError
from stereohead.data.files import MANIFEST_NAME, sha256_file
from stereohead.data.storage import read_manifest, read_shard
from stereohead.errors import InputNotFoundError
from stereohead.rig import StereoRig

__all__ = ["PoseAngles", "ShardedReader"]


class PoseAngles:
    """``pan``, ``tilt`` and ``roll`` (degrees, floats) of a stored item's ``pose`` (3,) array."""

    pose: np.ndarray

    @property
    def pan(self) -> float:
        """Pan, degrees (``pose[0]``)."""
        return float(self.pose[0])

    @property
    def tilt(self) -> float:
        """Tilt, degrees (``pose[1]``)."""
        return float(self.pose[1])

    @property
    def roll(self) -> float:
        """Roll, degrees (``pose[2]``)."""
        return float(self.pose[2])


class ShardedReader(Sequence):
    """Read-only view of a sharded dataset folder; base class of the format-specific readers.

    Serves the longest run of complete shards from item 0: shards recorded in the
    manifest, in index order, with no gap. A folder still being written (or
    interrupted) is therefore readable up to its first missing shard; a warning says
    how many recorded items lie beyond such a gap. ``len`` may exceed the
    manifest's ``n`` if an earlier run asked for more. A subclass sets
    :attr:`FORMAT`, :attr:`FORMAT_VERSION`, :attr:`REDO_HINT` and implements
    ``_item(i)``.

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
    """

    FORMAT = ""
    FORMAT_VERSION = 0
    #: Command the user reruns to resume or repair the folder (used in messages).
    REDO_HINT = "rerun the command that wrote the dataset"

    def __init__(self, path: str | os.PathLike, cache_shards: int = 2):
        self.path = Path(path)
        if not self.path.exists():
            raise InputNotFoundError(f"dataset folder {self.path} does not exist")
        if not self.path.is_dir() or not (self.path / MANIFEST_NAME).is_file():
            raise NotADatasetError(f"{self.path} is not a stereohead dataset (no {MANIFEST_NAME})")
        self.manifest = read_manifest(self.path, self.FORMAT, self.FORMAT_VERSION)
        self.rig = StereoRig.from_dict(self.manifest["rig"])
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
                          f"beyond the gap ({self.REDO_HINT} to resume)", stacklevel=4)
        return out

    # ---- metadata

    @property
    def complete(self) -> bool:
        """Whether the last writing run finished all the items it asked for."""
        return bool(self.manifest.get("complete")) and self._len >= int(self.manifest["n"])

    @property
    def settings(self) -> dict:
        """The settings the data were written with, from the manifest (the manifest's own dict: do not modify)."""
        return self.manifest["settings"]

    @property
    def shard_records(self) -> list[dict[str, Any]]:
        """Manifest records of the readable shards, in index order (do not modify)."""
        return self._shards

    def __len__(self) -> int:
        return self._len

    # ---- access

    def shard_arrays(self, k: int) -> dict[str, np.ndarray]:
        """Decoded stacked arrays of the ``k``-th readable shard (cached; do not modify)."""
        if k in self._cache:
            self._cache.move_to_end(k)
            return self._cache[k]
        rec = self._shards[k]
        arrays = read_shard(self.path / rec["file"], sha256=rec["sha256"], redo_hint=f"{self.REDO_HINT} to redo it")
        if arrays["index"].shape != (rec["stop"] - rec["start"],) or arrays["index"][0] != rec["start"]:
            raise CorruptShardError(f"shard {self.path / rec['file']} does not hold samples "
                                    f"[{rec['start']}, {rec['stop']})")
        self._cache[k] = arrays
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return arrays

    def _locate(self, i: int) -> tuple[dict[str, np.ndarray], int]:
        """Decoded arrays of the shard holding item ``i`` (in range) and ``i``'s row in them."""
        k = bisect.bisect_right(self._starts, i) - 1
        return self.shard_arrays(k), i - self._shards[k]["start"]

    def _item(self, i: int) -> Any:
        raise NotImplementedError

    def __getitem__(self, i):  # type: ignore[override]
        """Item ``i`` (negative counts from the end); a slice gives a list of items."""
        if isinstance(i, slice):
            return [self._item(j) for j in range(*i.indices(self._len))]
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, numbers.Integral):
            raise TypeError(f"dataset indices must be integers or slices, not {type(i).__name__}")
        i = int(i)
        if i < 0:
            i += self._len
        if not 0 <= i < self._len:
            raise IndexError(f"sample index out of range for a dataset of {self._len} samples")
        return self._item(i)

    def __iter__(self) -> Iterator[Any]:
        for i in range(self._len):
            yield self._item(i)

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
            if sha256_file(file) != rec["sha256"]:
                raise CorruptShardError(f"shard {file} is corrupt: sha256 does not match the manifest")

    def __getstate__(self) -> dict[str, Any]:  # e.g. for DataLoader workers: no cached shards
        state = dict(self.__dict__)
        state["_cache"] = OrderedDict()
        return state
