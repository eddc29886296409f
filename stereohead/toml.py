"""The TOML reader: the standard library's ``tomllib`` (Python 3.11+) or its backport ``tomli`` (3.10).

One place for the version switch, so that every module reading TOML (configs,
lighting presets, thresholds, sweeps, the real-data benchmark's recordings) writes
``from stereohead.toml import tomllib`` and uses ``tomllib.load``, ``tomllib.loads``
and ``tomllib.TOMLDecodeError`` as usual. Imports nothing but the reader.
"""

from __future__ import annotations

import sys

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10 (tomli is a dependency there)
    import tomli as tomllib

__all__ = ["tomllib"]
