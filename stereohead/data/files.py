"""Plain file handling of the dataset and model folders: atomic writes, fsync, checksums, folder locks, names.

Apart from :mod:`stereohead.data.storage` so that a module which only writes a file
safely or checks a checksum (the estimator, the rig files, the model loader) does
not load the dataset machinery, its zip codec and ``importlib.metadata``.
:mod:`stereohead.data.storage` re-exports these names.
"""

from __future__ import annotations

import errno
import hashlib
import os
import tempfile
from pathlib import Path

from stereohead.data.errors import DatasetLockedError

try:  # POSIX advisory locks; without them (Windows) the single-writer check is skipped
    import fcntl
except ImportError:  # pragma: no cover
    fcntl = None  # type: ignore[assignment]

__all__ = ["MANIFEST_NAME", "fsync_dir", "atomic_write", "sha256_file", "is_temp_artefact", "lock_folder",
           "relative_names"]

#: The manifest file of a dataset folder.
MANIFEST_NAME = "manifest.json"


def relative_names(paths: list[str | os.PathLike]) -> list[str]:
    """The names of folders a record names, relative to the deepest folder that holds them all.

    A model folder or a validation record names the datasets it was made from; an
    absolute path would record the directories of the machine that made it, which
    mean nothing on another (and would ship with the package). What tells the
    datasets apart is their path below the folder they share (``train-truth``,
    ``suite/portrait-random``); the manifest checksum recorded beside each says
    exactly which data it was.

    Parameters
    ----------
    paths : list of str or path-like
        The folders, relative or absolute (relative ones are taken from the current
        directory).

    Returns
    -------
    list of str
        POSIX-style relative names in the order given; one folder's name is its last
        component. Empty for no paths.
    """
    full = [Path(os.path.abspath(p)) for p in paths]
    if not full:
        return []
    try:  # the parents' common folder, so that a single dataset (or several siblings) keeps its own name
        root = Path(os.path.commonpath([p.parent for p in full]))
    except ValueError:  # no common folder (Windows drives): the folders' own names
        return [p.name for p in full]
    return [p.relative_to(root).as_posix() for p in full]


def fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (no-op where directories cannot be opened).

    Parameters
    ----------
    path : Path
        The folder whose entries changed.
    """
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


def atomic_write(path: Path, data: bytes, prefix: str) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder + fsync + replace.

    A kill at any moment leaves either the old or the new file, plus perhaps a stray
    ``PREFIX*.tmp`` file (see :func:`is_temp_artefact`).

    Parameters
    ----------
    path : Path
        The file to write; its folder must exist.
    data : bytes
        The whole new contents.
    prefix : str
        Start of the temporary file's name (``"." + name + "."`` makes it a
        :func:`is_temp_artefact`).
    """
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
    fsync_dir(path.parent)


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file, read in blocks.

    Parameters
    ----------
    path : Path
        The file.

    Returns
    -------
    str
        64 lowercase hex digits.
    """
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def is_temp_artefact(name: str) -> bool:
    """Names of the temporary files :func:`atomic_write` creates (safe to delete when stale).

    Parameters
    ----------
    name : str
        A file name (no folder).

    Returns
    -------
    bool
        Whether it starts with ``.`` and ends with ``.tmp``.
    """
    return name.startswith(".") and name.endswith(".tmp")


def lock_folder(path: Path) -> int | None:
    """Exclusive non-blocking ``flock`` on a folder: the descriptor to close to release it.

    Parameters
    ----------
    path : Path
        An existing folder.

    Returns
    -------
    int or None
        The descriptor holding the lock; None where advisory locks do not exist.

    Raises
    ------
    DatasetLockedError
        If another process holds the folder.
    """
    if fcntl is None:  # pragma: no cover
        return None
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
            raise DatasetLockedError(f"another writer is writing to {path}; "
                                     "wait for it to finish or stop it") from exc
        raise
    return fd
