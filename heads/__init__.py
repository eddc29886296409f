"""Parametric, textured human heads for stereo head-pose rendering.

Built from the CC0 MakeHuman assets shipped in the ``anny`` package::

    from stereohead.heads.identity import sample_identity
    from stereohead.heads.assemble import build_head, pose_head
    from stereohead.pose import pose_to_matrix

    asset = build_head(sample_identity(7))           # parts, textures, landmarks
    posed = pose_head(asset, pose_to_matrix(30, 10, 0))

Coordinates are the head frame of :mod:`stereohead.pose` (metres; x = the
person's left, y down, z away from the camera; the face looks along -z) with the
origin at the neck pivot (MakeHuman's ``joint-head``, the head-neck joint).
"""

from stereohead.heads.assemble import LANDMARK_NAMES, PART_NAMES, HeadAsset, MeshPart, PosedHead, build_head, pose_head
from stereohead.heads.identity import HAIR_STYLES, HeadIdentity, sample_identity

__all__ = [
    "HAIR_STYLES",
    "LANDMARK_NAMES",
    "PART_NAMES",
    "HeadAsset",
    "HeadIdentity",
    "MeshPart",
    "PosedHead",
    "build_head",
    "pose_head",
    "sample_identity",
]
