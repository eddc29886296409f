"""Head windows (`stereohead render --window head`): a window is a crop of the same frame."""

import dataclasses

import numpy as np
import pytest

from stereohead.cli import main
from stereohead.data.renders import open_dataset
from stereohead.render.config import load_config
from stereohead.render.recipe import sample_spec
from stereohead.render.runner import render_dataset, resolved_config
from stereohead.render.window import WindowPlan, metering_rig, projected_box
from stereohead.rig import StereoRig

SMALL = dict(resolution="320x240", spp=4, head_detail="test", lux="230,35", shard_size=3)


@pytest.fixture(scope="module")
def window_and_frame(mi):
    """The same four samples rendered as windows and as full frames by one worker."""
    from stereohead.render.worker import Worker

    config = resolved_config(load_config(n=4, window="head", **SMALL))
    worker = Worker(config, mi)
    pairs = []
    for i in range(4):
        spec = sample_spec(config, i)
        worker.window_plan = config.window_plan()
        window = worker.render_sample(spec)
        worker.window_plan = None
        pairs.append((window, worker.render_sample(spec)))
    return config, pairs


def test_rig_crop_projects_points_to_the_frame_pixel_minus_the_offset():
    rig = StereoRig.from_fov(640, 480)
    window = rig.cropped((100, 50, 300, 250))
    points = np.array([[0.1, -0.05, 2.0], [-0.3, 0.2, 1.2]])
    np.testing.assert_allclose(window.project(points), rig.project(points) - [100, 50], atol=1e-9)
    assert (window.width, window.height, window.fx, window.baseline) == (200, 200, rig.fx, rig.baseline)
    with pytest.raises(ValueError, match="not inside"):
        rig.cropped((600, 0, 700, 100))


def test_window_holds_the_widened_box_and_the_search_range_and_stays_in_the_frame():
    rig = StereoRig.from_fov(640, 480)
    plan = WindowPlan.for_band(rig, (1.7, 2.3), lead="search")
    box = (300.0, 200.0, 370.0, 310.0)
    x0, y0, x1, y1 = plan.window(rig, box)
    mx, my = plan.box_margin
    assert x0 <= box[0] - 70 * mx - plan.search_px - plan.margin_px and x1 >= box[2] + 70 * mx + plan.margin_px
    assert y0 <= box[1] - 110 * my - plan.margin_px and y1 >= box[3] + 110 * my + plan.margin_px
    assert (x1 - x0) % 16 == 0 and (y1 - y0) % 16 == 0
    assert x1 - x0 <= plan.capacity[0] and y1 - y0 <= plan.capacity[1]
    # a head at the frame's edge: the window moves inside, its size kept
    edge = plan.window(rig, (600.0, 10.0, 660.0, 100.0))
    assert edge[2] == 640 and edge[1] == 0 and edge[2] - edge[0] == plan.window(rig, (300, 10, 360, 100))[2] - \
        plan.window(rig, (300, 10, 360, 100))[0]
    # a vertical rig searches along the columns: the range goes above the head
    vertical = dataclasses.replace(rig, orientation="vertical")
    vx0, vy0, vx1, vy1 = plan.window(vertical, box)
    assert vy0 <= box[1] - 110 * my - plan.search_px - plan.margin_px
    assert projected_box(rig, np.array([[0.0, 0.0, 2.0]]))[:2] == pytest.approx((rig.cx, rig.cy))
    meter = metering_rig(rig)
    assert (meter.width, meter.height) == (80, 60)
    np.testing.assert_allclose(meter.project(np.array([[0.2, 0.1, 2.0]])) * 8 + 3.5,
                               rig.project(np.array([[0.2, 0.1, 2.0]])), atol=1e-9)


def test_a_head_lead_holds_the_heads_own_disparity_and_is_narrower_for_a_far_head():
    from stereohead.render.window import LEAD_PAD_PX, LEAD_SHARE

    rig = StereoRig.from_fov(640, 480)
    head, search = (WindowPlan.for_band(rig, (0.4, 4.5), lead=lead) for lead in ("head", "search"))
    assert head.capacity == search.capacity  # the stored size holds either
    box = (300.0, 200.0, 340.0, 250.0)  # a head about 3.5 m away
    nearest = 3.4
    disparity = rig.disparity_focal * rig.baseline / nearest
    x0, y0, x1, y1 = head.window(rig, box, nearest)
    mx = head.box_margin[0]
    assert x0 <= box[0] - 40 * mx - disparity * (1 + LEAD_SHARE) - LEAD_PAD_PX - head.margin_px
    assert x1 >= box[2] + 40 * mx + head.margin_px
    sx0, _, sx1, _ = search.window(rig, box, nearest)
    assert x1 - x0 < 0.6 * (sx1 - sx0)  # the search range is most of a far head's search-lead window
    assert (y0, y1) == search.window(rig, box, nearest)[1::2]
    # a near head's lead reaches the whole search range and no further; without a depth it is the whole range
    assert head.lead_px(rig, 0.2) == head.search_px == head.lead_px(rig, None)
    assert head.lead_px(rig, nearest) < head.search_px
    # a plan recorded before the lead was a choice reads as the search range's
    assert "lead" not in search.to_dict() and head.to_dict()["lead"] == "head"
    assert WindowPlan.from_dict(search.to_dict()) == search and WindowPlan.from_dict(head.to_dict()) == head
    with pytest.raises(ValueError, match="window lead must be one of"):
        WindowPlan(64, (320, 240), lead="body")


def test_resuming_a_dataset_of_search_lead_windows_keeps_its_windows(mi, tmp_path):
    import json

    out = tmp_path / "old"
    small = {**SMALL, "shard_size": 1, "scenario": "portrait,desk"}
    render_dataset(load_config(n=1, window="head", window_lead="search", out=str(out), **small), progress=False)
    assert "lead" not in json.loads((out / "manifest.json").read_text())["window"]  # as written before the choice
    render_dataset(load_config(n=2, window="head", out=str(out), **small), progress=False)
    ds = open_dataset(out)
    plan = WindowPlan.from_dict(ds.manifest["window"])
    assert plan.lead == "search" and len(ds) == 2
    for s in ds:
        x0, _, x1, _ = s.window
        box_w = float(s.head_box[2] - s.head_box[0])
        assert x1 - x0 >= box_w + plan.search_px + 2 * plan.margin_px or x1 - x0 == plan.capacity[0]


def test_window_is_the_crop_of_its_frame(window_and_frame):
    config, pairs = window_and_frame
    for window, frame in pairs:
        x0, y0, x1, y1 = window["window"]
        crop = (slice(y0, y1), slice(x0, x1))
        # the same rays: exact depth, the same head mask and classes
        np.testing.assert_array_equal(np.isnan(window["depth"]), np.isnan(frame["depth"][crop]))
        np.testing.assert_allclose(window["depth"], frame["depth"][crop], rtol=1e-6, equal_nan=True)
        np.testing.assert_array_equal(window["mask"], frame["mask"][crop])
        np.testing.assert_array_equal(window["classes"], frame["classes"][crop])
        assert frame["mask"].sum() == window["mask"].sum(), "the whole head is inside the window"
        np.testing.assert_allclose(window["landmarks_2d"], frame["landmarks_2d"] - [x0, y0], atol=1e-3)
        np.testing.assert_array_equal(window["pose"], frame["pose"])
        # the same image up to render and sensor noise, exposed like the frame (metered on the frame)
        assert window["meta"]["gain"] * window["meta"]["exposure_s"] == pytest.approx(
            frame["meta"]["gain"] * frame["meta"]["exposure_s"], rel=0.08)
        for view in ("left", "right"):
            a, b = window[view].astype(float), frame[view][crop].astype(float)
            assert abs(a.mean() - b.mean()) < 3.0
            assert np.corrcoef(a.ravel(), b.ravel())[0, 1] > 0.9


def test_windowed_dataset_round_trip_and_patterns(mi, tmp_path, capsys):
    out = tmp_path / "win"
    render_dataset(load_config(n=3, window="head", out=str(out), **SMALL), progress=False)
    ds = open_dataset(out)
    assert ds.windowed and ds.manifest["window"]["capacity"][0] < 320
    for s in ds:
        x0, y0, x1, y1 = s.window
        assert s.left.shape == (y1 - y0, x1 - x0, 3) and s.mask.shape == s.left.shape[:2]
        np.testing.assert_allclose(s.landmarks_2d, ds.sample_rig(s).project(s.landmarks_3d), atol=1e-3)
    with pytest.raises(ValueError, match="needs full frames"):
        ds.require_full_frames("the full estimator")
    from stereohead.patterns.box_errors import BoxErrors
    from stereohead.patterns.build import build_patterns

    errors = BoxErrors(np.array([[0.1, -0.1, 0.1, 0.2], [-0.05, 0.05, -0.1, 0.0]]), 2, 2)
    truth = build_patterns(out, tmp_path / "truth", progress=False, preview=False)
    jitter = build_patterns(out, tmp_path / "jitter", crop="jitter", box_errors=errors, progress=False,
                            preview=False)
    build_patterns(out, tmp_path / "jitter2", crop="jitter", box_errors=errors, progress=False,
                           preview=False)
    assert truth["detected"] == jitter["detected"] == 3
    from stereohead.data.patterns import open_patterns

    t, j, j2 = (open_patterns(p) for p in (tmp_path / "truth", tmp_path / "jitter", tmp_path / "jitter2"))
    boxes_t, boxes_j = t.arrays()["box"], j.arrays()["box"]
    np.testing.assert_array_equal(boxes_j, j2.arrays()["box"])  # drawn per sample: deterministic
    assert not np.array_equal(boxes_t, boxes_j)
    for bt, bj in zip(boxes_t, boxes_j):
        w, h = bt[2] - bt[0], bt[3] - bt[1]
        assert abs((bj[0] + bj[2]) / 2 - (bt[0] + bt[2]) / 2) <= 0.1 * w + 1
        assert abs((bj[1] + bj[3]) / 2 - (bt[1] + bt[3]) / 2) <= 0.1 * h + 1
    assert main(["patterns", str(out), "--crop", "detector", "--out", str(tmp_path / "det"), "--quiet"]) == 2
    assert "the detector needs full frames" in capsys.readouterr().err
    # the windows hold the head's own disparity beside it: the border band must be matched
    assert ds.manifest["window"]["lead"] == "head"
    assert main(["patterns", str(out), "--match-border", "off", "--out", str(tmp_path / "nb"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "need the border matched" in err and "Traceback" not in err


def test_denoised_radiance_is_smoother_and_keeps_its_level(mi):
    pytest.importorskip("pyoidn")
    from stereohead.render.worker import Worker

    spec = None
    images = {}
    for denoise in (None, "oidn"):
        config = resolved_config(load_config(n=1, denoise=denoise, **SMALL))
        worker = Worker(config, mi)
        spec = spec or sample_spec(config, 0)
        sample = worker.render_sample(spec)
        images[denoise] = worker.last_radiance[0] @ np.array([0.2126, 0.7152, 0.0722])
    face = sample["mask"] & np.roll(sample["mask"], 1, axis=1)  # head pixels and their left neighbours
    noisy, clean = images[None], images["oidn"]
    assert clean[face].mean() == pytest.approx(noisy[face].mean(), rel=0.05)

    def roughness(image):  # pixel-to-pixel variation on the face, relative to its level
        return np.abs(image - np.roll(image, 1, axis=1))[face].mean() / image[face].mean()

    assert roughness(clean) < 0.8 * roughness(noisy)


def test_box_errors_round_trip_and_draws_stay_inside(tmp_path):
    from stereohead.patterns.box_errors import BoxErrors, box_error, jittered_box, load_box_errors

    errors = BoxErrors(np.array([[0.1, -0.2, np.log(1.2), np.log(0.8)]]), 1, 2, source=["a"], command="c")
    path = errors.save(tmp_path / "e.json")
    again = load_box_errors(path)
    np.testing.assert_allclose(again.errors, errors.errors, atol=1e-4)
    assert (again.found, again.heads, again.source, again.command) == (1, 2, ["a"], "c")
    truth = np.array([100, 50, 150, 130])
    box = jittered_box(truth, again, np.random.default_rng(0), (640, 480))
    np.testing.assert_allclose(box_error(box, truth), errors.errors[0], atol=0.03)  # the error drawn is the one applied
    edge = jittered_box(np.array([620, 400, 640, 480]), again, np.random.default_rng(0), (640, 480))
    assert edge[2] <= 640 and edge[3] <= 480
    shipped = load_box_errors()
    assert shipped.found <= shipped.heads and shipped.summary()["centre_y_p90"] < 0.3
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(ValueError, match="not a box error file"):
        load_box_errors(tmp_path / "bad.json")


def test_box_errors_need_full_frames(mi, tmp_path, capsys):
    out = tmp_path / "win"
    render_dataset(load_config(n=1, window="head", out=str(out), **{**SMALL, "shard_size": 1}), progress=False)
    assert main(["box-errors", str(out), "--out", str(tmp_path / "e.json"), "--quiet"]) == 2
    assert "needs full frames" in capsys.readouterr().err
    assert not (tmp_path / "e.json").exists()


def test_bad_window_or_denoiser_is_a_one_line_error(tmp_path, capsys):
    with pytest.raises(ValueError, match="window must be one of head"):
        load_config(window="face")
    with pytest.raises(ValueError, match="denoise must be one of oidn"):
        load_config(denoise="median")
    assert main(["render", "--n", "1", "--window", "face", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "window must be one of head" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()
