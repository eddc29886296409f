"""The one cache folder of stereohead (built heads, the rendered validation suite) and the variable that names it.

``$STEREOHEAD_CACHE`` if set, else ``$XDG_CACHE_HOME/stereohead``, else
``~/.cache/stereohead``; ``STEREOHEAD_CACHE=off`` (or ``none``, ``0``, empty)
keeps no cache. Each user of the cache takes a folder of its own below it
(``heads/``, ``validation-suite-v4/``), so that one variable moves or turns off
all of them. Imports nothing but the standard library.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["CACHE_ENV", "cache_root"]

#: Environment variable naming the cache folder (``off``, ``none``, ``0`` or empty: no cache).
CACHE_ENV = "STEREOHEAD_CACHE"
#: The values of :data:`CACHE_ENV` that turn caching off.
OFF = ("off", "none", "0", "")


def cache_root() -> Path | None:
    """The cache folder (not created here), or None when :data:`CACHE_ENV` turns caching off."""
    configured = os.environ.get(CACHE_ENV)
    if configured is not None:
        return None if configured.strip().lower() in OFF else Path(configured).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "stereohead"
