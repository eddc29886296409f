"""Built heads cached on disk, so that a run does not pay ~0.45 s per identity again.

A head is a pure function of its identity id, its detail level and the code and
assets that build it. The cache key holds all three: the id, the detail, and
:func:`head_model_version`, a digest of the source of this package and the
versions of the packages that shape the head (``anny``'s MakeHuman assets,
numpy's random streams, scipy's rotations). Any edit of the head code gives a
new version folder, so a stale head is never served; old folders can simply be
deleted.

Where: the ``heads/`` folder of stereohead's cache (:mod:`stereohead.cache`:
``$STEREOHEAD_CACHE``, else ``$XDG_CACHE_HOME/stereohead``, else
``~/.cache/stereohead``; ``STEREOHEAD_CACHE=off`` disables it). The variable
this cache had of its own, ``$STEREOHEAD_HEAD_CACHE`` (the heads' folder itself,
or ``off``), still works when set, with a warning that it is deprecated. A
full-detail head takes about 8 MB (its textures are float32), a test-detail
head about 0.6 MB. Entries are written atomically (temporary file, then
``os.replace``), so concurrent workers and killed runs leave only whole files,
and the first one to finish wins with identical content.

The file is a pickle of the :class:`~stereohead.heads.assemble.HeadAsset` (plain
dataclasses of numpy arrays): loading it gives bit-identical arrays, so the
rendered bytes do not depend on whether a head came from the cache. Pickles
run code when loaded; the cache folder is the user's own, like any build cache.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
import warnings
from functools import lru_cache
from pathlib import Path

from stereohead.cache import CACHE_ENV, OFF, cache_root
from stereohead.heads.assemble import HeadAsset, build_head
from stereohead.heads.identity import sample_identity

__all__ = ["head_cache_dir", "head_model_version", "cached_head"]

#: The former variable of the heads' own folder, deprecated for :data:`~stereohead.cache.CACHE_ENV`.
OLD_CACHE_ENV = "STEREOHEAD_HEAD_CACHE"
#: Packages whose versions can change a built head.
_SHAPING_PACKAGES = ("anny", "numpy", "scipy")
#: Cache folders this process found it cannot write and has warned about (one warning each, not one per head).
_UNWRITABLE: set[Path] = set()


@lru_cache(maxsize=1)
def head_model_version() -> str:
    """Digest (16 hex digits) of the head-building code and the versions of the packages it uses."""
    from importlib import metadata

    h = hashlib.sha256()
    here = Path(__file__).resolve().parent
    for path in sorted(here.glob("*.py")):
        if path.name != "cache.py":  # this file does not shape heads
            h.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    for name in _SHAPING_PACKAGES:
        try:
            version = metadata.version(name)
        except metadata.PackageNotFoundError:
            version = "absent"
        h.update(f"{name}=={version}\0".encode())
    return h.hexdigest()[:16]


def head_cache_dir() -> Path | None:
    """The folder of this head-model version's cache, or None when the cache is turned off."""
    configured = os.environ.get(OLD_CACHE_ENV)
    if configured is not None:  # set by an older set-up: it still decides, and says what replaces it
        _warn_deprecated()
        if configured.strip().lower() in OFF:
            return None
        return Path(configured).expanduser() / head_model_version()
    root = cache_root()
    return None if root is None else root / "heads" / head_model_version()


@lru_cache(maxsize=1)
def _warn_deprecated() -> None:
    """Say once per process that the heads' own variable gave way to the one cache variable."""
    warnings.warn(f"{OLD_CACHE_ENV} is deprecated: set {CACHE_ENV} to stereohead's cache folder instead (the heads "
                  f"go in its heads/ folder; {CACHE_ENV}=off keeps no cache)", FutureWarning, stacklevel=3)


def _entry(root: Path, identity: int, detail: str) -> Path:
    return root / detail / f"{int(identity):08d}.pkl"


def cached_head(identity: int, detail: str = "full") -> HeadAsset:
    """``build_head(sample_identity(identity), detail)``, read from the disk cache when it holds it.

    A missing or unreadable entry is built and (re)written; a cache folder that
    cannot be written (read-only, full disk) only costs the build, and is named
    in one warning per process.
    """
    root = head_cache_dir()
    if root is None:
        return build_head(sample_identity(identity), detail)
    path = _entry(root, identity, detail)
    try:
        with open(path, "rb") as f:
            asset = pickle.load(f)
        if isinstance(asset, HeadAsset) and asset.detail == detail and asset.identity == sample_identity(identity):
            return asset
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError, TypeError, ValueError):
        pass  # absent or damaged: build it anew below
    asset = build_head(sample_identity(identity), detail)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                pickle.dump(asset, f, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:
        _warn_unwritable(root, exc)
    return asset


def _warn_unwritable(root: Path, exc: OSError) -> None:
    """Warn, the first time in this process only, that the cache folder ``root`` cannot be written."""
    if root in _UNWRITABLE:
        return
    _UNWRITABLE.add(root)
    warnings.warn(f"head cache {root} cannot be written ({exc.strerror or exc}); renders still work, but heads are "
                  f"rebuilt each run (set {CACHE_ENV} to a writable folder, or to off)", stacklevel=3)
