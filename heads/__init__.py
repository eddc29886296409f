"""Parametric, textured people for stereo head-pose rendering: a head on a whole body.

Built from the CC0 MakeHuman assets shipped in the ``anny`` package::

    import numpy as np
    from stereohead.heads.identity import sample_identity
    from stereohead.heads.assemble import build_head, pose_head
    from stereohead.heads.body import pose_body, sample_posture
    from stereohead.pose import pose_to_matrix

    asset = build_head(sample_identity(7))           # parts, textures, landmarks, joints
    R = pose_to_matrix(30, 10, 0)                    # the head relative to the torso
    posed = pose_head(asset, R)
    posture = sample_posture(seated=True, rng=np.random.default_rng(0), hands_near_face=0.5)
    vertices = pose_body(asset, posed, posture, R)   # per part, the whole person posed

Coordinates are the head frame of :mod:`stereohead.pose` (metres; x = the
person's left, y down, z away from the camera; the face looks along -z) with the
origin at the neck pivot (MakeHuman's ``joint-head``, the head-neck joint).
"""

from stereohead.heads.assemble import (
    LANDMARK_NAMES,
    PART_NAMES,
    HeadAsset,
    MeshPart,
    PosedHead,
    Stature,
    build_head,
    pose_head,
)
from stereohead.heads.body import GESTURES, Posture, pose_body, sample_posture
from stereohead.heads.identity import HAIR_STYLES, HeadIdentity, sample_identity

__all__ = [
    "GESTURES",
    "HAIR_STYLES",
    "LANDMARK_NAMES",
    "PART_NAMES",
    "HeadAsset",
    "HeadIdentity",
    "MeshPart",
    "PosedHead",
    "Posture",
    "Stature",
    "build_head",
    "pose_body",
    "pose_head",
    "sample_identity",
    "sample_posture",
]
