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

Modules: :mod:`~stereohead.heads.identity` (an identity drawn from an id),
:mod:`~stereohead.heads.assemble` (the head built and posed),
:mod:`~stereohead.heads.body` (posture and hands), :mod:`~stereohead.heads.cache`
(built heads on disk), the parts (:mod:`~stereohead.heads.eyes`,
:mod:`~stereohead.heads.hair`, :mod:`~stereohead.heads.glasses`), the MakeHuman
assets (:mod:`~stereohead.heads.makehuman`, :mod:`~stereohead.heads.template`,
:mod:`~stereohead.heads.skeleton`) and the textures
(:mod:`~stereohead.heads.textures`, :mod:`~stereohead.heads.noise`,
:mod:`~stereohead.heads.uvbake`).
"""
