"""Tests of stereohead.scenes.poses: pose ranges and the samplers (random, grid, glances, natural, sequence)."""

from __future__ import annotations

import numpy as np
import pytest

from stereohead.pose import Pose
from stereohead.scenes import poses as poses_module
from stereohead.scenes.poses import FPS, PoseRanges, pose_for_index


def test_pose_ranges_validation():
    assert PoseRanges().tilt == (-40.0, 40.0)
    for kwargs, word in (({"pan": (10, -10)}, "pan"), ({"tilt": (-95, 40)}, "tilt"),
                         ({"roll": (0, 200)}, "roll"), ({"pan": (0, float("nan"))}, "pan"), ({"tilt": 5}, "tilt")):
        with pytest.raises(ValueError, match=word):
            PoseRanges(**kwargs)


def test_random_sampler():
    ranges = PoseRanges(pan=(-60, 80), tilt=(-30, 20), roll=(-10, 15))
    a = np.array([pose_for_index("random", i, 3, ranges)[0].as_array() for i in range(2000)])
    r = ranges.as_array()
    assert np.all(a >= r[:, 0]) and np.all(a <= r[:, 1])
    assert np.all(a.min(0) < r[:, 0] + 0.05 * (r[:, 1] - r[:, 0]))
    assert np.all(a.max(0) > r[:, 1] - 0.05 * (r[:, 1] - r[:, 0]))
    # depends only on (seed, i): same value in any order, different seeds differ
    assert pose_for_index("random", 1234, 3, ranges) == pose_for_index("random", 1234, 3, ranges)
    assert np.allclose(pose_for_index("random", 17, 3, ranges)[0].as_array(), a[17])
    assert pose_for_index("random", 17, 4, ranges)[0] != pose_for_index("random", 17, 3, ranges)[0]
    assert pose_for_index("random", 17, 3, ranges)[1:] == (17, 0)
    with pytest.raises(ValueError, match="sampler"):
        pose_for_index("spiral", 0, 0, ranges)


def test_grid_sampler_covers_corners_and_cycles():
    ranges = PoseRanges()
    steps = (5, 3, 2)
    n = 30
    got = [pose_for_index("grid", i, 0, ranges, grid_steps=steps) for i in range(2 * n)]
    a = np.array([g[0].as_array() for g in got[:n]])
    assert len({tuple(x) for x in a}) == n
    for corner in [(p, t, r) for p in (-90, 90) for t in (-40, 40) for r in (-20, 20)]:
        assert np.any(np.all(np.isclose(a, corner), axis=1)), corner
    assert [g[1:] for g in got[n:n + 3]] == [(1, 0), (1, 1), (1, 2)]
    assert got[n + 5][0] == got[5][0]
    assert pose_for_index("grid", 0, 0, ranges, grid_steps=(1, 1, 1))[0] == Pose(0.0, 0.0, 0.0)


def test_glances_sampler_rests_ahead_and_glances_away():
    """A person at a desk or a wheel: most of the time near straight ahead, glances across the range."""
    ranges = PoseRanges()
    L = 250
    frames = np.array([pose_for_index("glances", seq * L + f, 4, ranges, sequence_length=L)[0].as_array()
                       for seq in range(12) for f in range(L)])
    r = ranges.as_array()
    assert np.all(frames >= r[:, 0]) and np.all(frames <= r[:, 1])
    near = np.all(np.abs(frames - poses_module.AHEAD_DEG) <= 3 * np.array(poses_module.AHEAD_SPREAD_DEG) + 5, axis=1)
    uniform = np.array([pose_for_index("sequence", seq * L + f, 4, ranges, sequence_length=L)[0].as_array()
                        for seq in range(12) for f in range(L)])
    near_uniform = np.all(np.abs(uniform - poses_module.AHEAD_DEG) <= 3 * np.array(poses_module.AHEAD_SPREAD_DEG) + 5,
                          axis=1)
    assert near.mean() > 0.4 and near.mean() > 3 * near_uniform.mean()
    assert np.abs(frames[:, 0]).max() > 60                  # and glances far to the side
    steps = np.linalg.norm(np.diff(frames.reshape(12, L, 3), axis=1), axis=2)
    assert steps.max() < 8.0                                # as smooth as the sequence sampler
    assert pose_for_index("glances", 777, 4, ranges, sequence_length=L)[1:] == (3, 27)


def test_natural_sampler_turns_the_head_part_of_the_way():
    """The head makes the published share of each gaze shift: nearer frontal than ``sequence``, as smooth."""
    ranges = PoseRanges()
    L = 250
    frames = {name: np.array([pose_for_index(name, seq * L + f, 4, ranges, sequence_length=L)[0].as_array()
                              for seq in range(16) for f in range(L)]) for name in ("sequence", "natural")}
    natural, looking = frames["natural"], frames["sequence"]
    r = ranges.as_array()
    assert np.all(natural >= r[:, 0]) and np.all(natural <= r[:, 1])
    # pan: the head's share of gaze targets uniform over +-90, plus the few degrees of sway
    reach = poses_module.HEAD_SHARE_PAN * ranges.pan[1] + poses_module.DRIFT_MAX_DEG
    assert np.abs(natural[:, 0]).max() <= reach and np.abs(natural[:, 0]).max() > 0.8 * reach
    ratio = np.abs(natural[:, 0]).mean() / np.abs(looking[:, 0]).mean()
    assert 0.55 < ratio < 0.85
    # tilt: half of an upward look, almost none of a downward one
    assert natural[:, 1].max() > 15 and natural[:, 1].min() > -poses_module.DRIFT_MAX_DEG - 4
    assert np.abs(natural[:, 2]).max() > 12                 # roll as the sequence sampler's
    steps = np.linalg.norm(np.diff(natural.reshape(16, L, 3), axis=1), axis=2)
    assert steps.max() < 8.0
    assert pose_for_index("natural", 777, 4, ranges, sequence_length=L)[1:] == (3, 27)


def test_sequence_sampler_smooth_and_covering():
    ranges = PoseRanges()
    L = 150
    pans = []
    for seq in range(24):
        a = np.array([pose_for_index("sequence", seq * L + f, 9, ranges, sequence_length=L)[0].as_array()
                      for f in range(L)])
        r = ranges.as_array()
        assert np.all(a >= r[:, 0]) and np.all(a <= r[:, 1])
        step = np.abs(np.diff(a, axis=0)).max()
        assert step < 150.0 / FPS + 0.5                  # < ~150 deg/s at 25 fps (6 deg/frame)
        assert np.linalg.norm(np.diff(a, axis=0), axis=1).max() < 8.0
        assert np.ptp(a[:, 0]) > 5.0                        # the person does look around
        pans.append(a[:, 0])
    pans = np.concatenate(pans)
    assert pans.min() < -70 and pans.max() > 70             # sequences together span most of the pan range
    # ids, and frame values independent of evaluation order / earlier calls
    pose, seq, frame = pose_for_index("sequence", 5 * L + 37, 9, ranges, sequence_length=L)
    assert (seq, frame) == (5, 37)
    poses_module._sequence_params.cache_clear()
    assert pose_for_index("sequence", 5 * L + 37, 9, ranges, sequence_length=L)[0] == pose
    assert pose_for_index("sequence", 5 * L + 37, 10, ranges, sequence_length=L)[0] != pose
