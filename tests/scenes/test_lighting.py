"""Tests of stereohead.scenes.lighting: spectra, illuminance, presets and the lights built for a scene."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stereohead.scenes.frames import (
    translation,
)
from stereohead.scenes.lighting import (
    FACE_OFFSET_M,
    Light,
    build_lights,
    direct_illuminance,
    face_point,
    load_presets,
    luminous_integral,
    spectrum_samples,
)
from stereohead.scenes.scenario import (
    SCENARIOS,
    sample_setup,
)


@pytest.mark.filterwarnings("ignore:Aligning")
@pytest.mark.parametrize("name", ["D65", "D75", "A", "FL2", "FL11"])
def test_spectrum_normalisation(name):
    import colour

    wl, v = spectrum_samples(name)
    assert wl[0] == 360 and wl[-1] == 830 and len(wl) == 95 and np.all(v >= 0)
    assert np.isclose(luminous_integral(wl, v), 1.0)
    # Independent check with colour-science's own integration (5 nm, its CMF alignment).
    sd = colour.SpectralDistribution(dict(zip(wl, v)))
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    Y = colour.sd_to_XYZ(sd, cmfs, k=683.0, method="Integration")[1]
    assert abs(Y - 1.0) < 0.02
    assert spectrum_samples(name) is spectrum_samples(name)        # cached
    with pytest.raises(ValueError, match="read-only"):
        wl[0] = 1.0                                                       # read-only


def test_unknown_spectrum():
    with pytest.raises(ValueError, match="spectrum"):
        spectrum_samples("no-such-illuminant")


def _point(pos, cd):
    return Light("p", "point", "A", np.asarray(pos, float), translation(pos), cd)


def _rect(center, hu, hv, nits):
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = hu, hv, np.cross(hu, hv) / np.linalg.norm(np.cross(hu, hv)), center
    return Light("r", "area_rect", "D65", np.asarray(center, float), T, nits)


def test_point_illuminance_inverse_square_cosine():
    L = _point([0, 0, 2.0], 100.0)
    assert np.isclose(direct_illuminance([L], [0, 0, 0], [0, 0, 1]), 25.0)
    n = [np.sin(np.radians(60)), 0, np.cos(np.radians(60))]
    assert np.isclose(direct_illuminance([L], [0, 0, 0], n), 12.5)
    assert direct_illuminance([L], [0, 0, 0], [0, 0, -1]) == 0.0


def _corner_form_factor(a, b, c):
    """Differential area below a corner of a parallel a x b rectangle at distance c (Howell's C-11)."""
    A, B = a / c, b / c
    return (A / math.sqrt(1 + A * A) * math.atan(B / math.sqrt(1 + A * A))
            + B / math.sqrt(1 + B * B) * math.atan(A / math.sqrt(1 + B * B))) / (2 * math.pi)


@pytest.mark.parametrize("a,b,c", [(1.2, 0.05, 1.5), (1.5, 1.3, 0.6), (3.0, 2.0, 1.0), (0.4, 0.4, 0.15)])
def test_rectangle_illuminance_matches_analytic(a, b, c):
    # Rectangle [0, a] x [0, b] at height c, emitting down; receiver at the origin facing up.
    L = 1000.0
    light = _rect([a / 2, b / 2, c], [a / 2, 0, 0], [0, -b / 2, 0], L)
    assert np.allclose(light.normal, [0, 0, -1])
    E = direct_illuminance([light], [0, 0, 0], [0, 0, 1])
    assert E == pytest.approx(math.pi * L * _corner_form_factor(a, b, c), rel=5e-3)
    # One-sided: the back of the emitter and a receiver facing away get nothing.
    assert direct_illuminance([light], [0, 0, 2 * c], [0, 0, -1]) == 0.0
    assert direct_illuminance([light], [0, 0, 0], [0, 0, -1]) == 0.0


def test_rectangle_illuminance_oblique_converges():
    # A window-like emitter seen obliquely and partly behind the receiver's plane.
    light = _rect([0.0, 0.0, 1.5], [0.0, 0.8, 0.0], [0.0, 0.0, 0.7], 500.0)   # on the wall x = 0
    assert np.allclose(light.normal, [1, 0, 0])
    p, n = np.array([1.2, 0.5, 1.2]), np.array([0.0, -1.0, 0.0])
    E = direct_illuminance([light], p, n)
    T = light.to_world
    s = (np.arange(600) + 0.5) / 600 * 2 - 1
    Q = T[:3, 3] + s[:, None, None] * T[:3, 0] + s[None, :, None] * T[:3, 1]
    w = p - Q
    d = np.linalg.norm(w, axis=-1)
    g = np.clip((w @ light.normal) / d, 0, None) * np.clip(-(w @ n) / d, 0, None) / d ** 2
    ref = 500.0 * 4 * 0.8 * 0.7 * g.mean()
    assert E == pytest.approx(ref, rel=2e-3) and E > 0


# ----------------------------------------------------------------------------- presets

def test_builtin_presets():
    presets = load_presets()
    assert {"daylight", "neon", "side-lamp"} <= set(presets)
    day = presets["daylight"]
    assert [s.anchor for s in day.sources] == ["window", "ceiling"] and day.sources[0].spectrum == "D65"
    neon = presets["neon"]
    assert all(s.kind == "area_rect" and s.spectrum in ("FL2", "FL11") for s in neon.sources)
    assert 2 <= len(neon.light_names()) <= 4
    lamp = presets["side-lamp"].sources[0]
    assert lamp.kind == "point" and lamp.spectrum == "A" and lamp.share > 0.5
    assert lamp.params["distance"][0] >= 0.5 and lamp.params["distance"][1] <= 1.0
    for p in presets.values():
        assert math.isclose(sum(s.share for s in p.sources), 1.0)


def test_user_presets_merge_and_errors(tmp_path):
    good = tmp_path / "mine.toml"
    good.write_text('[warm]\ndescription = "one lamp"\n[[warm.sources]]\nname = "bulb"\nkind = "point"\n'
                    'anchor = "person"\nspectrum = "A"\nshare = 1.0\ndistance = 0.8\n')
    presets = load_presets(good)
    assert "warm" in presets and "daylight" in presets
    assert presets["warm"].sources[0].params["distance"] == (0.8, 0.8)

    def bad(text, *words):
        f = tmp_path / "bad.toml"
        f.write_text(text)
        with pytest.raises(ValueError) as e:
            load_presets(f)
        for w in words:
            assert w in str(e.value)

    head = '[x]\n[[x.sources]]\nname = "s"\nkind = "point"\nanchor = "person"\nspectrum = "A"\nshare = 1.0\n'
    bad(head + "colour = 3\n", "'x'", "colour")
    bad(head + "distance = [1.0, 0.5]\n", "'x'", "distance")
    bad(head + "side = 'up'\n", "'x'", "side")
    bad(head.replace('"A"', '"XYZ"'), "'x'", "spectrum")
    bad(head.replace("share = 1.0", "share = 0.5"), "'x'", "share")
    bad(head.replace('kind = "point"', 'kind = "area_rect"'), "'x'", "kind")
    bad(head + "[x.extra]\n", "'x'", "extra")
    bad("[x]\nsources = []\n", "'x'", "sources")
    bad("not toml = = 1", "invalid TOML")


# ----------------------------------------------------------------------------- build_lights

@pytest.mark.parametrize("preset", ["daylight", "neon", "side-lamp", "studio", "bare-lamp", "night-mixed"])
def test_build_lights_hits_target_lux(preset):
    names = load_presets()[preset].light_names()
    for scenario in SCENARIOS:
        for seed in range(4):
            rng = np.random.default_rng([seed, 11])
            room, pl = sample_setup(scenario, rng)
            lux = (230.0, 110.0, 35.0)[seed % 3]
            lights = build_lights(preset, lux, room, pl.head_center, pl.camera_position, rng)
            assert tuple(light.name for light in lights) == names
            face, n = face_point(pl.head_center, pl.camera_position)
            assert np.isclose(np.linalg.norm(face - pl.head_center), FACE_OFFSET_M)
            assert direct_illuminance(lights, face, n) == pytest.approx(lux, rel=0.01)
            spec = {s.name: s for s in load_presets()[preset].sources}
            for light in lights:
                assert light.intensity > 0 and np.isfinite(light.intensity)
                assert room.contains(light.position, 0.0)
                # each source delivers its share
                group = [m for m in lights if m.source == light.source]
                e = direct_illuminance(group, face, n)
                assert e == pytest.approx(spec[light.source].share * lux, rel=0.01)
                if light.kind == "area_rect":
                    assert np.all((light.corners() >= -1e-9) & (light.corners() <= room.size + 1e-9))
                    assert len(light.spectral_values()) == 95


def test_daylight_window_and_side_lamp_geometry():
    rng = np.random.default_rng(5)
    for _ in range(10):
        room, pl = sample_setup("portrait", rng)
        win, sky = build_lights("daylight", 230.0, room, pl.head_center, pl.camera_position, rng)
        assert np.allclose(win.normal, room.window.normal)          # emits into the room
        assert np.isclose(win.size[0], room.window.width) and np.isclose(win.size[1], room.window.height)
        assert np.isclose(np.dot(win.position - room.window.center, room.window.normal), 0.035)
        assert np.allclose(sky.normal, [0, 0, -1]) and sky.position[2] < room.height
        lamp, *fill = build_lights("side-lamp", 230.0, room, pl.head_center, pl.camera_position, rng)
        face, n = face_point(pl.head_center, pl.camera_position)
        assert 0.5 - 1e-9 <= np.linalg.norm(lamp.position - face) <= 1.0 + 1e-9
        assert abs(lamp.position[2] - face[2]) < 0.5                # roughly head height
        assert direct_illuminance([lamp], face, n) > 3 * direct_illuminance(fill, face, n)


def test_build_lights_rejects_bad_input():
    rng = np.random.default_rng(0)
    room, pl = sample_setup("portrait", rng)
    with pytest.raises(ValueError, match="preset"):
        build_lights("disco", 230.0, room, pl.head_center, pl.camera_position, rng)
    with pytest.raises(ValueError, match="lux"):
        build_lights("neon", -1.0, room, pl.head_center, pl.camera_position, rng)
