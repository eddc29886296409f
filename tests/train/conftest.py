"""Helpers shared by the training tests."""

import numpy as np
import pytest

from stereohead.data.patterns import PatternWriter
from stereohead.rig import StereoRig
from stereohead.train.synthetic import synthetic_patterns


def _write_pattern_dataset(path, n=240, seed=5):
    """A depth+gray pattern dataset of synthetic patterns at ``path``, a tenth undetected; the detected count."""
    d = synthetic_patterns(n, kind="depth+gray", n_identities=8, seed=seed)
    detected = np.arange(n) % 10 != 3
    arrays = {
        "pattern": np.where(detected[:, None, None, None], d["patterns"], 0.0).astype(np.float32),
        "pose": d["pose"], "identity": d["identity"], "lighting": ["daylight"] * n, "lux": np.full(n, 230.0),
        "scenario": ["portrait"] * n, "sequence": np.arange(n), "frame": np.zeros(n, int), "detected": detected,
        "box": np.where(detected[:, None], [100, 60, 160, 140], -1), "source_index": np.arange(n),
    }
    with PatternWriter(path, {"crop": "truth"}, StereoRig.from_lens(), n=n, shard_size=100) as writer:
        writer.write_arrays(arrays)
        writer.finish()
    return int(detected.sum())


@pytest.fixture
def write_pattern_dataset():
    """The writer of a small pattern dataset: ``write_pattern_dataset(path, n=240, seed=5)``."""
    return _write_pattern_dataset
