"""Rendering of labelled stereo head datasets (the reader below needs no Mitsuba)."""

from .dataset import (
    CorruptShardError,
    DatasetError,
    DatasetMismatchError,
    NotADatasetError,
    RenderDataset,
    Sample,
    open_dataset,
)

__all__ = [
    "CorruptShardError", "DatasetError", "DatasetMismatchError", "NotADatasetError",
    "RenderDataset", "Sample", "open_dataset",
]
