"""The default validation suite: rendered once, cached, of people no default training run sees.

``stereohead validate MODEL`` without ``--data`` renders these datasets into a
cache folder (``--suite-dir``, default ``validation-suite-v3`` in stereohead's
cache folder, :func:`stereohead.cache.cache_root`) and reuses them afterwards: the
renders are deterministic and resumable, so an interrupted first run resumes.

The suite: identities 1000-1019 (training defaults to 0:80; earlier test sets
used 80:100 and 700:720), all three lighting presets at 230, 110 and 35 lux, the
``portrait`` scenario at 320x240 and at 640x480 (the paper's resolution) and the
``robot`` scenario (2.5-4.5 m) at 640x480, each with random poses and with 25 fps
sequences.
"""

from __future__ import annotations

import os
from pathlib import Path

from stereohead.cache import CACHE_ENV, cache_root
from stereohead.errors import UserError

__all__ = ["SUITE", "SUITE_VERSION", "default_suite_dir", "render_suite"]

SUITE_VERSION = 3  # 3: portrait at 640x480 too; 2: whole people (1: busts)
# Small shards, so that a suite still being rendered can already be scored on its complete shards.
_COMMON = {"identities": "1000:1020", "lighting": "daylight,neon,side-lamp", "lux": "230,110,35", "shard_size": 25}
#: name -> render settings (the keys of ``stereohead render``'s config).
SUITE = {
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


def default_suite_dir() -> Path:
    """Where the suite is cached unless ``--suite-dir`` says otherwise (a UserError when caching is off)."""
    root = cache_root()
    if root is None:
        raise UserError(f"{CACHE_ENV}={os.environ.get(CACHE_ENV)!r} keeps no cache, so the default suite has no "
                        "folder: give --suite-dir FOLDER (or --data DATASET ...)")
    return root / f"validation-suite-v{SUITE_VERSION}"


def render_suite(folder: str | os.PathLike | None = None, *, progress: bool = True, **overrides) -> list[Path]:
    """Render (or resume, or just find) the suite's datasets; returns their folders.

    ``overrides`` (e.g. ``spp=4, head_detail="test"`` in tests) change every
    dataset's settings; a folder rendered with other settings is refused by the
    renderer, so use another ``folder`` for them.
    """
    from stereohead.data.files import MANIFEST_NAME
    from stereohead.data.renders import open_dataset
    from stereohead.render.config import load_config
    from stereohead.render.runner import render_dataset

    root = Path(folder) if folder is not None else default_suite_dir()
    out = []
    for name, settings in SUITE.items():
        path = root / name
        config = load_config(None, **{**settings, **overrides, "out": str(path)})
        if not (path / MANIFEST_NAME).is_file() or len(open_dataset(path)) < config.n:
            render_dataset(config, progress=progress)
        out.append(path)
    return out

