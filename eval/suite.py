"""The default validation suite: rendered once, cached, of people no default training run sees.

``stereohead validate MODEL`` without ``--data`` renders the datasets of a suite
version (``--suite``, default :data:`SUITE_VERSION`) into a cache folder
(``--suite-dir``, default ``validation-suite-v<version>`` in stereohead's cache
folder, :func:`stereohead.cache.cache_root`) and reuses them afterwards: the
renders are deterministic and resumable, so an interrupted first run resumes.

Every version draws identities 1000-1019 (training defaults to 0:80; earlier test
sets used 80:100 and 700:720), all three lighting presets at 230, 110 and 35 lux.
:data:`SUITES` holds each version's datasets (the settings of ``stereohead render``):

* version 4 (the default): random poses are the headline, one dataset per case the
  gate covers (portrait, robot and desk at 640x480, portrait and desk at 320x240,
  and portrait at 640x480 through the ``real`` camera model), each with its own
  thresholds written down in ``thresholds_v4.toml`` before any model was scored
  (:func:`suite_thresholds`); sequences of ten different people are reported apart
  (the Kalman filter on and off) and are not gated.
* version 3 (the first shipped model's record): portrait at 320x240 and 640x480 and robot
  at 640x480, random poses and sequences, all pooled under one set of thresholds
  (``stereohead validate``'s threshold flags).
"""

from __future__ import annotations

import os
from pathlib import Path

from stereohead.cache import CACHE_ENV, cache_root
from stereohead.errors import UserError
from stereohead.scenes.poses import SEQUENCE_SAMPLERS

__all__ = ["SUITES", "SUITE", "SUITE_VERSION", "suite_sets", "random_pose_sets", "suite_thresholds",
           "thresholds_file", "default_suite_dir", "render_suite"]

SUITE_VERSION = 4  # 4: per-set gate on random poses, desk, real camera; 3: portrait at 640x480 too; 2: whole people
# Small shards, so that a suite still being rendered can already be scored on its complete shards.
_COMMON = {"identities": "1000:1020", "lighting": "daylight,neon,side-lamp", "lux": "230,110,35", "shard_size": 25}
_V3 = {
    "portrait-random": {**_COMMON, "n": 150, "seed": 101, "scenario": "portrait", "resolution": "320x240"},
    "portrait-sequence": {**_COMMON, "n": 100, "seed": 102, "scenario": "portrait", "resolution": "320x240",
                          "sampler": "sequence", "sequence_length": 50},
    "portrait640-random": {**_COMMON, "n": 100, "seed": 105, "scenario": "portrait", "resolution": "640x480"},
    "portrait640-sequence": {**_COMMON, "n": 100, "seed": 106, "scenario": "portrait", "resolution": "640x480",
                             "sampler": "sequence", "sequence_length": 50},
    "robot-random": {**_COMMON, "n": 60, "seed": 103, "scenario": "robot", "resolution": "640x480"},
    "robot-sequence": {**_COMMON, "n": 50, "seed": 104, "scenario": "robot", "resolution": "640x480",
                       "sampler": "sequence", "sequence_length": 50},
}
# Sizes: enough frames for a set's rates to be read at the gate's limits, few enough that a first
# render of the whole suite stays a small machine's job. No set sets `distance`: each scenario
# renders its own band, and the estimator runs at its defaults (no --distance).
_V4 = {
    "portrait640-random": {**_COMMON, "n": 100, "seed": 401, "scenario": "portrait", "resolution": "640x480"},
    "portrait320-random": {**_COMMON, "n": 150, "seed": 402, "scenario": "portrait", "resolution": "320x240"},
    "robot640-random": {**_COMMON, "n": 100, "seed": 403, "scenario": "robot", "resolution": "640x480"},
    "desk640-random": {**_COMMON, "n": 100, "seed": 404, "scenario": "desk", "resolution": "640x480"},
    "desk320-random": {**_COMMON, "n": 150, "seed": 405, "scenario": "desk", "resolution": "320x240"},
    # The scenes of portrait640-random (its seed) through drawn real cameras: the two sets differ
    # only by the camera effects, so their rows side by side are what those effects cost.
    "portrait640-real-random": {**_COMMON, "n": 100, "seed": 401, "scenario": "portrait", "resolution": "640x480",
                                "camera": "real"},
    # Identities are drawn per sequence: this seed gives ten sequences of ten different people
    # (a test counts them through the recipe). One sequence a shard.
    "portrait640-sequence": {**_COMMON, "n": 150, "seed": 432, "scenario": "portrait", "resolution": "640x480",
                             "sampler": "sequence", "sequence_length": 15, "shard_size": 15},
}
#: version -> dataset name -> render settings (the keys of ``stereohead render``'s config).
SUITES = {3: _V3, 4: _V4}
#: The default version's datasets.
SUITE = SUITES[SUITE_VERSION]
# version -> the file of its per-set thresholds, beside this module; a version without one is
# gated by one set of thresholds over all its frames.
_THRESHOLD_FILES = {4: "thresholds_v4.toml"}


def suite_sets(version: int = SUITE_VERSION) -> dict:
    """The datasets of suite ``version``: name -> render settings (a UserError for an unknown version)."""
    if isinstance(version, bool) or version not in SUITES:
        raise UserError(f"no validation suite version {version!r}; known: {', '.join(map(str, SUITES))}")
    return SUITES[version]


def random_pose_sets(version: int = SUITE_VERSION) -> list[str]:
    """The names of suite ``version``'s datasets of random poses (the others are sequences)."""
    return [name for name, settings in suite_sets(version).items()
            if settings.get("sampler", "random") not in SEQUENCE_SAMPLERS]


def thresholds_file(version: int = SUITE_VERSION) -> Path | None:
    """The per-set thresholds file of suite ``version`` (None: the version has one gate for all frames)."""
    suite_sets(version)
    name = _THRESHOLD_FILES.get(version)
    return None if name is None else Path(__file__).with_name(name)


def suite_thresholds(version: int = SUITE_VERSION, path: str | os.PathLike | None = None) -> dict | None:
    """Suite ``version``'s gate: random-pose set name -> :class:`~stereohead.eval.gate.Thresholds`.

    Parameters
    ----------
    version : int
    path : path, optional
        A thresholds file of the same form to read instead of the version's own
        (a UserError when it names a set the suite lacks or misses one).

    Returns
    -------
    dict or None
        None for a version gated by one set of thresholds over all its frames
        (version 3: the threshold flags of ``stereohead validate``) and no ``path``.
    """
    from stereohead.eval.gate import set_thresholds_from_toml

    path = thresholds_file(version) if path is None else Path(path)
    return None if path is None else set_thresholds_from_toml(path, random_pose_sets(version))


def default_suite_dir(version: int = SUITE_VERSION) -> Path:
    """Where suite ``version`` is cached unless ``--suite-dir`` says otherwise (a UserError when caching is off)."""
    suite_sets(version)
    root = cache_root()
    if root is None:
        raise UserError(f"{CACHE_ENV}={os.environ.get(CACHE_ENV)!r} keeps no cache, so the default suite has no "
                        "folder: give --suite-dir FOLDER (or --data DATASET ...)")
    return root / f"validation-suite-v{version}"


def render_suite(folder: str | os.PathLike | None = None, *, version: int = SUITE_VERSION, progress: bool = True,
                 **overrides) -> list[Path]:
    """Render (or resume, or just find) the datasets of suite ``version``; returns their folders.

    ``overrides`` (e.g. ``spp=4, head_detail="test"`` in tests) change every
    dataset's settings; a folder rendered with other settings is refused by the
    renderer, so use another ``folder`` for them.
    """
    from stereohead.data.files import MANIFEST_NAME
    from stereohead.data.renders import open_dataset
    from stereohead.render.config import load_config
    from stereohead.render.runner import render_dataset

    sets = suite_sets(version)
    root = Path(folder) if folder is not None else default_suite_dir(version)
    out = []
    for name, settings in sets.items():
        path = root / name
        config = load_config(None, **{**settings, **overrides, "out": str(path)})
        if not (path / MANIFEST_NAME).is_file() or len(open_dataset(path)) < config.n:
            render_dataset(config, progress=progress)
        out.append(path)
    return out
