"""The errors of dataset storage: each names the folder or shard and what to do."""

from __future__ import annotations

from pathlib import Path

from stereohead.errors import UserError

__all__ = ["DatasetError", "DatasetMismatchError", "NotADatasetError", "CorruptShardError", "DatasetLockedError"]


class DatasetError(UserError):
    """Base class of the dataset errors: a folder the user named cannot be used as asked (one line on the CLI)."""


class DatasetMismatchError(DatasetError):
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


class NotADatasetError(DatasetError):
    """The folder exists but is not a stereohead dataset (of the expected format)."""


class CorruptShardError(DatasetError, IOError):
    """A shard file is missing, truncated or does not match its manifest checksum."""


class DatasetLockedError(DatasetError, RuntimeError):
    """Another writer holds the dataset folder."""
