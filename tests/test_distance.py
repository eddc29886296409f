"""The camera-to-head band a user gives: one rule and one message for `render --distance` and `estimate --distance`."""

import pytest

from stereohead.cli import main
from stereohead.distance import DISTANCE_LIMITS, check_distance
from stereohead.render.config import load_config

RULE = r"need lo:hi in metres with 0\.3 <= lo < hi <= 20\.0"


def test_band_from_text_or_pair():
    assert DISTANCE_LIMITS == (0.3, 20.0)
    assert check_distance("0.5:0.7") == (0.5, 0.7) and check_distance([0.3, 20]) == (0.3, 20.0)
    assert load_config(None, distance="0.5:0.7").distance == (0.5, 0.7)


@pytest.mark.parametrize("band, shown", [
    ("2:1", "2:1"), ("0.1:1", "0.1:1"), ("1:25", "1:25"), ("near", "near"), ("1:2:3", "1:2:3"), ("nan:1", "nan:1"),
    ((1.0, 0.5), "1.0:0.5"), ([0.5, "x"], r"\[0\.5, 'x'\]"),
])
def test_every_bad_band_gets_the_one_message(band, shown):
    with pytest.raises(ValueError, match=rf"^distance band {shown}: {RULE}, e\.g\. 0\.5:0\.7$"):
        check_distance(band)


@pytest.mark.parametrize("band", ["2:1", "0.1:1"])
def test_render_and_estimate_refuse_a_bad_band_alike(band, tmp_path, capsys):
    assert main(["render", "--distance", band, "--out", str(tmp_path / "r"), "--quiet"]) == 2
    render_err = capsys.readouterr().err
    assert main(["estimate", "--left", str(tmp_path / "l*.png"), "--right", str(tmp_path / "r*.png"),
                 "--rig", str(tmp_path / "rig.json"), "--distance", band, "--out", str(tmp_path / "p.csv")]) == 2
    estimate_err = capsys.readouterr().err
    words = f"error: distance band {band}: need lo:hi in metres with 0.3 <= lo < hi <= 20.0, e.g. 0.5:0.7\n"
    assert render_err == f"stereohead render: {words}" and estimate_err == f"stereohead estimate: {words}"
    assert not (tmp_path / "r").exists() and not (tmp_path / "p.csv").exists()
