"""What sample i of a dataset shows: a pure function of (settings, seed, i).

Every random choice for sample i draws from a generator seeded with
``(seed, key, stream)``, where ``key`` is the sample index, or the sequence id
for the ``sequence`` sampler (the same person, room and light through a whole
sequence, only the head moving). No state is carried from one sample to the
next, so any subset of samples can be rendered in any order, by any worker,
and an interrupted run can resume.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereohead.pose import Pose
from stereohead.render.config import RenderConfig
from stereohead.scenes.poses import SEQUENCE_SAMPLERS, PoseRanges, pose_for_index

# Stream tags keep the generators of different aspects independent.
_IDENTITY, _LIGHTING, _LUX, _SCENARIO, _SCENE, _RENDER, _NOISE, _CAMERA, _SHAKE = range(101, 110)


def rng_for(seed: int, key: int, stream: int) -> np.random.Generator:
    """The generator for one aspect (``stream``) of one sample or sequence (``key``)."""
    return np.random.default_rng([int(seed), int(key), int(stream)])


@dataclass(frozen=True)
class SampleSpec:
    """The choices that define sample ``index`` (geometry follows from them in the renderer)."""

    index: int
    identity: int
    pose: Pose
    sequence: int
    frame: int
    lighting: str
    lux: float
    scenario: str
    scene_seed: int  # room, placement and lights
    render_seed: int  # Mitsuba's sampler seed
    noise_seed: int  # sensor noise
    # the camera model's draws (camera "real"): the camera (the same through a sequence), the frame's motion
    camera_seed: int = 0
    shake_seed: int = 0


def pose_ranges(config: RenderConfig) -> PoseRanges:
    """The pan, tilt and roll ranges (degrees) of ``config`` as :class:`PoseRanges`."""
    return PoseRanges(pan=tuple(config.pan), tilt=tuple(config.tilt), roll=tuple(config.roll))


def sample_spec(config: RenderConfig, index: int) -> SampleSpec:
    """The :class:`SampleSpec` of sample ``index`` under ``config``."""
    if index < 0:
        raise ValueError(f"sample index must be >= 0, got {index}")
    pose, sequence, frame = pose_for_index(
        config.sampler, index, config.seed, pose_ranges(config),
        grid_steps=tuple(config.grid_steps), sequence_length=config.sequence_length,
        fps=config.frame_rate,
    )
    key = sequence if config.sampler in SEQUENCE_SAMPLERS else index
    seed = config.seed
    lo, hi = config.identities
    return SampleSpec(
        index=index,
        identity=int(rng_for(seed, key, _IDENTITY).integers(lo, hi)),
        pose=pose,
        sequence=int(sequence),
        frame=int(frame),
        lighting=str(rng_for(seed, key, _LIGHTING).choice(config.lighting)),
        lux=float(rng_for(seed, key, _LUX).choice(config.lux)),
        scenario=str(rng_for(seed, key, _SCENARIO).choice(config.scenario)),
        scene_seed=int(rng_for(seed, key, _SCENE).integers(2**31)),
        render_seed=int(rng_for(seed, index, _RENDER).integers(2**31)),
        noise_seed=int(rng_for(seed, index, _NOISE).integers(2**31)),
        camera_seed=int(rng_for(seed, key, _CAMERA).integers(2**31)),
        shake_seed=int(rng_for(seed, index, _SHAKE).integers(2**31)),
    )
