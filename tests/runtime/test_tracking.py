"""The Kalman filter over head angles and the network-free cog yaw (no rendering)."""

import math

import numpy as np
import pytest

from stereohead.frontend.cog import cog_yaw
from stereohead.runtime.tracking import FilterSettings, PoseFilter


def _ramp(n=200, fps=25.0, speed=30.0, noise=6.0, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fps
    truth = np.stack([speed * t - 60.0, 10 * np.sin(t), np.zeros(n)], axis=1)
    return truth, truth + rng.normal(0, noise, truth.shape)


def test_filter_lowers_error_and_jitter_on_a_noisy_turn():
    truth, measured = _ramp()
    f = PoseFilter(FilterSettings(acceleration=100.0, measurement=6.0))
    out = np.array([f.update(m).angles for m in measured])
    skip = 25  # the first second: the velocity is still being learnt
    raw_mae = np.mean(np.abs(measured[skip:] - truth[skip:]))
    filt_mae = np.mean(np.abs(out[skip:] - truth[skip:]))
    assert filt_mae < 0.6 * raw_mae
    assert np.mean(np.abs(np.diff(out[skip:, 0]))) < 0.5 * np.mean(np.abs(np.diff(measured[skip:, 0])))


def test_filter_follows_a_constant_velocity_without_lag():
    truth, _ = _ramp(noise=0.0)
    f = PoseFilter(FilterSettings(acceleration=600.0, measurement=6.0))
    out = np.array([f.update(m).angles for m in truth])
    np.testing.assert_allclose(out[50:, 0], truth[50:, 0], atol=0.05)  # constant velocity is the model: no lag
    np.testing.assert_allclose(out[50:, 1], truth[50:, 1], atol=0.2)   # a slow sine: a small lag
    smooth = PoseFilter(FilterSettings(acceleration=50.0, measurement=6.0))
    lagged = np.array([smooth.update(m).angles for m in truth])
    np.testing.assert_allclose(lagged[50:, 0], truth[50:, 0], atol=0.05)  # any tuning: a ramp is followed
    assert np.max(np.abs(lagged[50:, 1] - truth[50:, 1])) > np.max(np.abs(out[50:, 1] - truth[50:, 1]))


def test_dropouts_are_predicted_then_the_track_is_dropped():
    truth, _ = _ramp(n=60, noise=0.0)
    f = PoseFilter(FilterSettings(max_predicted=3))
    for m in truth[:50]:
        assert not f.update(m).predicted
    step = truth[1, 0] - truth[0, 0]
    for k in range(1, 4):
        out = f.update(None)
        assert out.predicted and out.angles is not None
        assert out.angles[0] == pytest.approx(truth[49, 0] + k * step, abs=0.05)  # extrapolated along the turn
    out = f.update(np.array([np.nan, 0.0, 0.0]))  # a NaN angle is no measurement: the 4th miss drops the track
    assert out.angles is None and not out.predicted and not f.tracking
    restart = f.update(np.array([5.0, 1.0, 2.0]))
    np.testing.assert_array_equal(restart.angles, [5.0, 1.0, 2.0])  # a new track starts at the measurement


def test_reset_and_single_angle_filter():
    f = PoseFilter(n=1)
    f.update(np.array([40.0]))
    f.reset()
    assert f.update(None).angles is None
    assert f.update(np.array([-3.0])).angles.tolist() == [-3.0]
    with pytest.raises(ValueError, match="expected 1 angle"):
        f.update(np.array([1.0, 2.0]))


@pytest.mark.parametrize("bad", [{"fps": 0}, {"measurement": -1}, {"max_predicted": 1.5}, {"acceleration": math.nan}])
def test_bad_filter_settings_are_refused(bad):
    with pytest.raises(ValueError, match="filter"):
        FilterSettings(**bad)


def _feature_with_mass_at(offset_px: float, shape=(120, 160), box=(40, 20, 100, 100)):
    """A feature mask whose pixels in the head box's middle band lie around column c_head + offset."""
    feature = np.zeros(shape, bool)
    x0, y0, x1, y1 = box
    c = (x0 + x1 - 1) / 2 + offset_px
    feature[50:70, int(round(c)) - 3:int(round(c)) + 4] = True  # symmetric about c: the COG is c
    return feature, box


@pytest.mark.parametrize("offset", [-15.0, -6.0, 0.0, 6.0, 15.0])
def test_cog_yaw_is_eq3_of_the_second_paper(offset):
    feature, box = _feature_with_mass_at(offset)
    half_width = (box[2] - box[0]) / 2
    expected = 90.0 * (round((box[0] + box[2] - 1) / 2 + offset) - (box[0] + box[2] - 1) / 2) / half_width
    assert cog_yaw(feature, box, scale_deg=90.0) == pytest.approx(expected)
    mirrored = feature[:, ::-1]
    w = feature.shape[1]
    mbox = (w - box[2], box[1], w - box[0], box[3])
    assert cog_yaw(mirrored, mbox, scale_deg=90.0) == pytest.approx(-expected)


def test_cog_yaw_ignores_pixels_off_the_head_and_needs_enough_of_them():
    feature, box = _feature_with_mass_at(10.0)
    mask = np.zeros_like(feature)
    assert math.isnan(cog_yaw(feature, box, head_mask=mask))
    sparse = np.zeros_like(feature)
    sparse[60, 75] = True
    assert math.isnan(cog_yaw(sparse, box))
    with pytest.raises(ValueError, match="outside"):
        cog_yaw(feature, (100, 20, 90, 80))


def test_per_angle_tuning_smooths_each_angle_by_its_own_noise():
    rng = np.random.default_rng(3)
    truth = np.zeros((200, 3))
    noisy = truth + rng.normal(0, [2.0, 8.0, 2.0], size=(200, 3))
    # a large tilt measurement noise smooths tilt more than the pan and roll of the same filter
    f = PoseFilter(FilterSettings(acceleration=(200.0, 200.0, 200.0), measurement=(2.0, 30.0, 2.0)))
    out = np.array([f.update(z).angles for z in noisy])
    same = PoseFilter(FilterSettings(acceleration=200.0, measurement=2.0))
    plain = np.array([same.update(z).angles for z in noisy])
    np.testing.assert_allclose(out[:, [0, 2]], plain[:, [0, 2]])
    assert np.abs(out[50:, 1]).mean() < 0.7 * np.abs(plain[50:, 1]).mean()
    assert FilterSettings(measurement=(1, 2, 3)).per_angle("measurement", 1).tolist() == [1.0]
    with pytest.raises(ValueError, match="three"):
        FilterSettings(measurement=(1.0, 2.0))
