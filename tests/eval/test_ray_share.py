"""The ray share: fitted from the estimator's answers, recorded with a model, refused where it cannot be told."""

from __future__ import annotations

import numpy as np
import pytest

from stereohead.cli import main
from stereohead.eval.frames import GROUPS, FrameRecords
from stereohead.eval.ray_share import fit_angle, fit_ray_share
from stereohead.model.loading import load_model


def _records(n: int, share=(0.4, 0.2), seed: int = 0) -> FrameRecords:
    rng = np.random.default_rng(seed)
    truth = np.stack([rng.uniform(-80, 80, n), rng.uniform(-30, 30, n), rng.uniform(-15, 15, n)], axis=1)
    ray = np.stack([rng.uniform(-25, 25, n), rng.uniform(-8, 8, n)], axis=1)
    raw = truth.copy()
    raw[:, 0] = 0.9 * truth[:, 0] + share[0] * ray[:, 0] + 1.0 + rng.normal(0, 2.0, n)
    raw[:, 1] = 0.95 * truth[:, 1] + share[1] * ray[:, 1] - 0.5 + rng.normal(0, 1.0, n)
    found = np.ones(n, bool)
    iou = np.full(n, 0.8)
    # frames whose box is not on the head, with answers that would spoil the fit: left out
    found[:10], iou[:10], raw[:10, :2] = True, 0.1, 80.0
    return FrameRecords(truth=truth, estimate=raw.copy(), raw=raw, found=found, predicted=np.zeros(n, bool), iou=iou,
                        ray=ray, ms=np.full(n, 10.0), timings={}, labels={g: np.array(["x"] * n) for g in GROUPS},
                        sequence=np.arange(n), is_sequence=np.zeros(n, bool), datasets=["x"])


def test_the_fit_recovers_slope_share_and_offset_with_an_honest_error():
    fit = fit_ray_share(_records(400))
    assert fit.pan.n == fit.tilt.n == 390  # the ten boxes off the head are not fitted
    assert fit.pan.a == pytest.approx(0.9, abs=0.02) and fit.pan.c == pytest.approx(1.0, abs=0.4)
    assert abs(fit.pan.b - 0.4) < 3 * fit.pan.b_error < 0.1
    assert abs(fit.tilt.b - 0.2) < 3 * fit.tilt.b_error < 0.2
    assert fit.shares == (fit.pan.b, fit.tilt.b)
    assert fit.pan.spread == pytest.approx(50 / np.sqrt(12), rel=0.1)


def test_a_share_taken_off_leaves_none_to_fit():
    rec = _records(400)
    corrected = rec.raw.copy()
    fit = fit_ray_share(rec)
    corrected[:, 0] -= fit.pan.b * rec.ray[:, 0]
    corrected[:, 1] -= fit.tilt.b * rec.ray[:, 1]
    again = fit_ray_share(FrameRecords(**{**rec.__dict__, "raw": corrected}))
    assert abs(again.pan.b) < 1e-9 and abs(again.tilt.b) < 1e-9


def test_too_few_heads_cannot_be_fitted():
    with pytest.raises(ValueError, match="at least 4 heads"):
        fit_angle([1.0, 2.0], [1.0, 2.0], [0.0, 1.0])


def test_the_command_refuses_renders_that_cannot_tell_the_share(render_small, model_dir, tmp_path, capsys):
    renders = render_small(tmp_path / "r", n=6, identities="900:902", sequence_length=3, shard_size=6)
    out = tmp_path / "m"
    assert main(["ray-share", str(model_dir), "--data", str(renders), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a ray share needs at least" in err[0]
    assert not out.exists()  # nothing written


def test_the_command_records_the_fitted_share(render_small, model_dir, tmp_path, monkeypatch, capsys):
    import json

    import stereohead.eval.ray_share as ray_share

    fitted = fit_ray_share(_records(200))
    seen = []
    monkeypatch.setattr(ray_share, "measure_ray_share", lambda model, datasets, progress: seen.append(
        (model, [d.path for d in datasets])) or fitted)
    renders = render_small(tmp_path / "r", n=2, identities="900:901", sequence_length=2, shard_size=2)
    out = tmp_path / "m"
    assert main(["ray-share", str(model_dir), "--data", str(renders), "--out", str(out), "--json",
                 str(tmp_path / "fit.json"), "--quiet"]) == 0
    assert [str(p) for p in seen[0][1]] == [str(renders)]
    assert f"{fitted.pan.b:+.3f}" in capsys.readouterr().out
    assert json.loads((tmp_path / "fit.json").read_text()) == fitted.to_dict()
    saved = load_model(out)
    assert saved.ray_share == pytest.approx(fitted.shares)
    # the weights are the model's own
    for name, tensor in load_model(model_dir).net.state_dict().items():
        np.testing.assert_array_equal(saved.net.state_dict()[name].numpy(), tensor.numpy())
    # and an existing model is not replaced without --overwrite
    assert main(["ray-share", str(model_dir), "--data", str(renders), "--out", str(out), "--quiet"]) == 2
