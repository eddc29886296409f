"""Render settings from a TOML file: a value of the wrong kind is one line naming the setting and the value."""

import dataclasses

import pytest

from stereohead.cli import main
from stereohead.render.config import RenderConfig, _kind, load_config


def test_every_setting_has_a_kind_check():
    for f in dataclasses.fields(RenderConfig):
        _kind(f.name)  # a field of a type _KINDS lacks would raise KeyError here


def test_wrong_kind_in_config_file_names_the_setting(tmp_path):
    cfg = tmp_path / "render.toml"
    cfg.write_text('[render]\nlux = "bright"\n')
    with pytest.raises(ValueError, match=r"^render setting lux: expected a number or a list of numbers, "
                                         r"got 'bright'$"):
        load_config(cfg)


@pytest.mark.parametrize("line, words", [
    ('lux = ["230", true]', ["lux", "'230'"]),
    ('spp = "many"', ["spp", "an integer", "'many'"]),
    ("pan = 3", ["pan", "lo:hi", "3"]),
    ('resolution = "320by240"', ["resolution", "WIDTHxHEIGHT", "'320by240'"]),
    ('grid_steps = "15,10"', ["grid_steps", "three numbers", "'15,10'"]),
    ('camera_height = "high"', ["camera_height", "a number", "'high'"]),
    ('spectral = "yes"', ["spectral", "true or false", "'yes'"]),
    ("lighting = 3", ["lighting", "names", "3"]),
])
def test_other_wrong_kinds_are_one_line_naming_setting_and_value(tmp_path, line, words):
    cfg = tmp_path / "render.toml"
    cfg.write_text(f"[render]\n{line}\n")
    with pytest.raises(ValueError) as e:
        load_config(cfg)
    assert "\n" not in str(e.value) and str(e.value).startswith("render setting ")
    for w in words:
        assert w in str(e.value)


def test_values_of_the_right_kind_are_taken_as_before():
    c = load_config(None, lux="230,110", identities=(0, 3), resolution=[64, 48], distance=[0.5, 0.7],
                    grid_steps="15,10,10", camera_height=1, spectral=False)
    assert c.lux == [230.0, 110.0] and c.identities == (0, 3) and c.resolution == (64, 48)
    assert c.distance == (0.5, 0.7) and c.grid_steps == (15.0, 10.0, 10.0) and c.camera_height == 1


def test_cli_prints_the_bad_setting_as_a_user_error(tmp_path, capsys):
    cfg = tmp_path / "render.toml"
    cfg.write_text('[render]\nlux = "bright"\n')
    assert main(["render", "--config", str(cfg), "--out", str(tmp_path / "x"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "render setting lux" in err and "'bright'" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x").exists()


def test_the_default_rig_has_one_set_of_figures_and_the_help_shows_them():
    from pathlib import Path

    from stereohead.cli import build_parser
    from stereohead.rig import (
        DEFAULT_BASELINE_M,
        DEFAULT_FOCAL_LENGTH_MM,
        DEFAULT_SENSOR_WIDTH_MM,
        DEFAULT_SIZE,
        StereoRig,
    )

    config = RenderConfig()
    assert (config.resolution, config.baseline, config.focal_length_mm, config.sensor_width_mm) == \
        (DEFAULT_SIZE, DEFAULT_BASELINE_M, DEFAULT_FOCAL_LENGTH_MM, DEFAULT_SENSOR_WIDTH_MM)
    assert config.rig() == StereoRig.from_lens()
    fields = {f.name: f.default for f in dataclasses.fields(StereoRig)}
    assert (fields["width"], fields["height"], fields["baseline"]) == (*DEFAULT_SIZE, DEFAULT_BASELINE_M)
    render = build_parser("render")._subparsers._group_actions[0].choices["render"]
    helps = {a.option_strings[0]: a.help for a in render._actions if a.option_strings}
    assert f"default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}" in helps["--resolution"]
    assert f"default {DEFAULT_BASELINE_M:g})" in helps["--baseline"]
    assert f"default {DEFAULT_FOCAL_LENGTH_MM:g})" in helps["--focal-length"]
    assert f"default {DEFAULT_SENSOR_WIDTH_MM:g})" in helps["--sensor-width"]
    # the settings table of docs/rendering.md says the same
    docs = (Path(__file__).parents[2] / "docs" / "rendering.md").read_text()
    assert f"| `--baseline` | {DEFAULT_BASELINE_M:g} |" in docs
    assert f"| `--focal-length`, `--sensor-width` | {DEFAULT_FOCAL_LENGTH_MM:g}, {DEFAULT_SENSOR_WIDTH_MM:g} |" in docs


def test_camera_model_setting_from_toml_and_its_errors_name_the_key(tmp_path):
    from stereohead.render.camera_effects import CameraModel

    cfg = tmp_path / "render.toml"
    cfg.write_text('[render]\ncamera = "real"\n\n[render.camera_ranges]\nvignetting = [0.0, 0.3]\n'
                   'jpeg_quality = false\nrow_offset_px = 1.0\n')
    c = load_config(cfg)
    assert c.camera_model() == dataclasses.replace(CameraModel(), vignetting=(0.0, 0.3), jpeg_quality=None,
                                                   row_offset_px=(1.0, 1.0))
    assert c.settings()["camera"] == "real" and c.settings()["camera_ranges"]["vignetting"] == [0.0, 0.3]
    # the default is the ideal camera, and its settings are those of data made before the camera model
    assert load_config(None).camera_model() is None and "camera" not in load_config(None).settings()
    for text, words in [('camera = "fancy"', "camera must be one of ideal, real, not 'fancy'"),
                        ('camera = "real"\ncamera_ranges = {vignete = 0.1}', "unknown camera_ranges key 'vignete'"),
                        ('camera = "real"\ncamera_ranges = {gamma = [0.1, 3.0]}', "camera_ranges.gamma"),
                        ('camera_ranges = {gamma = 1.0}', 'set camera = "real"'),
                        ('camera = "real"\ncamera_ranges = 3', "render setting camera_ranges: expected a table")]:
        cfg.write_text(f"[render]\n{text}\n")
        with pytest.raises(ValueError, match=words) as e:
            load_config(cfg)
        assert "\n" not in str(e.value)
