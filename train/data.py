"""Training data from pattern datasets: detected patterns of several folders, with provenance."""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np

from stereohead.data import storage
from stereohead.data.files import relative_names
from stereohead.data.patterns import open_patterns
from stereohead.errors import UserError
from stereohead.frontend.aim import layout_aim

__all__ = ["load_pattern_sets"]

_KEEP = ("patterns", "pose", "identity")


def load_pattern_sets(paths: Sequence[str | os.PathLike], kind: str,
                      fields: Sequence[str] = _KEEP) -> tuple[dict[str, np.ndarray], list[dict]]:
    """The detected patterns of one or more pattern datasets, concatenated.

    Identity ids are taken as they are: the renderer's ids name the same head in
    every dataset, so a held-out identity stays held out across datasets.

    Parameters
    ----------
    paths : sequence of path-like
        Pattern dataset folders.
    kind : {"gray", "depth", "depth+gray"}
    fields : sequence of str
        Columns of :meth:`PatternDataset.arrays` to keep (default patterns, pose, identity).

    Returns
    -------
    arrays : dict
        The ``fields``, e.g. ``patterns`` (N, C, 32, 24) float32, ``pose`` (N, 3), ``identity`` (N,).
    sources : list of dict
        Per dataset: ``path``, ``manifest_sha256`` (of its manifest.json), ``n``
        (patterns in it), ``n_used`` (detected ones), its ``settings``, and the ``rig``,
        ``distance`` band and ``scenario`` list of the renders it came from.
    """
    if not paths:
        raise UserError("no pattern dataset given")
    parts, sources = [], []
    for path in paths:
        ds = open_patterns(path, kind=kind)
        a = ds.arrays(detected_only=True)
        parts.append({k: a[k] for k in fields})
        sources.append({"path": None,  # named below, relative to the folder the datasets share
                        "manifest_sha256": storage.sha256_file(ds.path / storage.MANIFEST_NAME),
                        "n": len(ds), "n_used": int(len(a["patterns"])),
                        # crop, detector and stereo settings: the estimator runs the front end the model saw
                        "settings": ds.manifest["settings"],
                        # the camera and distance band the renders had: the estimator says when it runs
                        # on another (stereohead.runtime.coverage)
                        "rig": ds.manifest.get("rig"),
                        "distance": (ds.manifest.get("source") or {}).get("distance"),
                        "scenario": (ds.manifest.get("source") or {}).get("scenario", [])})
    for source, name in zip(sources, relative_names(paths)):
        source["path"] = name
    # The poses of patterns aimed at the head are against the aim, the others against the camera:
    # one network learns one of them.
    aims = {layout_aim(s["settings"].get("pattern")) for s in sources}
    if len(aims) > 1:
        raise UserError(f"the pattern datasets mix aims ({', '.join(sorted(aims))}): their poses are in other "
                        "frames; build them all with the same --aim")
    arrays = {k: np.concatenate([p[k] for p in parts]) for k in fields}
    if len(arrays["patterns"]) == 0:
        raise UserError(f"no detected patterns in {', '.join(map(str, paths))}")
    return arrays, sources
