"""Datasets on disk: rendered stereo samples and labelled patterns (numpy only).

:mod:`~stereohead.data.storage` (sharded, resumable, byte-deterministic folders),
:mod:`~stereohead.data.shards` (the bytes of one shard file),
:mod:`~stereohead.data.errors`, and the two formats stored that way:
:mod:`~stereohead.data.renders` (:func:`open_dataset`) and
:mod:`~stereohead.data.patterns` (:func:`open_patterns`). Reading needs no
Mitsuba, OpenCV or torch.
"""

from stereohead._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "stereohead.data.renders": ("RenderDataset", "Sample", "open_dataset"),
    "stereohead.data.patterns": ("PatternDataset", "PatternSample", "PatternWriter", "open_patterns"),
    "stereohead.data.errors": ("DatasetError", "DatasetMismatchError", "NotADatasetError", "CorruptShardError",
                               "DatasetLockedError"),
})
