"""Whole people in the renders: on the floor or the seat, class images, the bust as before."""

import numpy as np
import pytest

from stereohead.data.renders import CLASS_BODY, CLASS_HEAD, open_dataset
from stereohead.heads.assemble import PART_NAMES
from stereohead.render.config import load_config
from stereohead.render.recipe import sample_spec
from stereohead.render.runner import render_dataset
from stereohead.render.worker import Worker
from stereohead.scenes.room import SEAT_HEIGHT

TINY = dict(resolution="64x48", spp=4, head_detail="test", shard_size=3)


def _layouts(mi, scenario: str, n: int, **settings):
    config = load_config(scenario=scenario, identities="0:3", **{**TINY, **settings})
    worker = Worker(config, mi)
    return [worker.layout(sample_spec(config, i)) for i in range(n)], worker


def test_standing_people_stand_on_the_floor(mi):
    layouts, _ = _layouts(mi, "robot", 6)
    body = PART_NAMES.index("body")
    for layout in layouts:
        assert not layout.placement.seated and layout.posture["kind"] in ("standing", "walking")
        soles = layout.surfaces[body].vertices[:, 2].min()
        assert abs(soles) < 0.005, soles  # world z = 0 is the floor


def test_seated_people_sit_on_the_seat_with_their_feet_on_the_floor(mi):
    layouts, worker = _layouts(mi, "portrait", 4)
    body = PART_NAMES.index("body")
    for i, layout in enumerate(layouts):
        assert layout.placement.seated and layout.posture["kind"] == "seated"
        person = worker._head(sample_spec(worker.config, i).identity)
        assert layout.placement.head_pivot[2] == pytest.approx(SEAT_HEIGHT + person.stature.seated)
        z = layout.surfaces[body].vertices[:, 2]
        assert -0.005 < z.min() < 0.06, z.min()  # the soles rest on the floor, or just above it


def test_hands_near_face_share_is_the_flag(mi):
    none, _ = _layouts(mi, "studio", 8, hands_near_face=0.0)
    every, _ = _layouts(mi, "studio", 8, hands_near_face=1.0)
    assert all(x.posture["gesture"] is None for x in none)
    assert all(x.posture["gesture"] is not None for x in every)
    assert all(abs(x.posture["neck_yaw_deg"]) <= 60.0 + 1e-6 for x in none + every)
    bust, _ = _layouts(mi, "studio", 2, body="bust")
    assert all(x.posture is None for x in bust)


def test_class_image_and_the_bust_against_the_whole_person(tmp_path, mi):
    counts = {}
    for body in ("whole", "bust"):
        out = tmp_path / body
        render_dataset(load_config(n=3, out=str(out), scenario="portrait", body=body, hands_near_face=0.0,
                                   **TINY), progress=False)
        ds = open_dataset(out)
        assert ds.manifest["settings"]["body"] == body
        counts[body] = []
        for s in ds:
            assert np.array_equal(s.classes == CLASS_HEAD, s.mask)
            assert set(np.unique(s.classes)) <= {0, 1, 2}
            body_rows = np.flatnonzero((s.classes == CLASS_BODY).any(axis=1))
            head_rows = np.flatnonzero(s.mask.any(axis=1))
            assert body_rows.max() > head_rows.max()  # the body is below the head
            counts[body].append(int((s.classes == CLASS_BODY).sum()))
            assert (s.meta["posture"] is None) == (body == "bust")
    assert all(w > b for w, b in zip(counts["whole"], counts["bust"])), counts
