"""Light sources as plain data, placed from presets and scaled to a target illuminance.

Presets live in ``lighting.toml`` next to this module (format documented at its
top); :func:`load_presets` reads them and merges a user file.

Units and spectra
-----------------
A light's emitted spectrum is ``intensity * S(lambda)`` with ``S`` from
:func:`spectrum_samples`: a CIE illuminant of ``colour.SDS_ILLUMINANTS``
resampled to 360-830 nm in 5 nm steps and **normalised photometrically**,
``683 lm/W * integral(S(lambda) ybar(lambda) dlambda) = 1`` (lambda in nm,
CIE 1931 2-degree ybar, S linearly interpolated between its samples as Mitsuba
does). Hence ``intensity`` is directly

* ``point``: the luminous intensity in candela; the renderer's spectral
  intensity is ``intensity * S`` in W/(sr nm);
* ``area_rect``: the luminance in cd/m^2; the spectral radiance is
  ``intensity * S`` in W/(m^2 sr nm) (a one-sided Lambertian rectangle).

and the illuminance at distance d is the textbook ``E = I cos(theta) / d^2``
(lux), without any extra 683 * integral factor.

Geometry
--------
``area_rect`` lights carry ``to_world``: the transform of Mitsuba's
``rectangle`` shape ([-1, 1]^2 at z = 0, normal +z) to the world; the emitting
side is the local +z side (``Light.normal``). ``point`` lights carry
``position`` (``to_world`` is the matching translation).

Target illuminance
------------------
:func:`build_lights` scales every source so that the DIRECT, unoccluded light it
delivers at the *face point* (the head position moved :data:`FACE_OFFSET_M`
towards the camera) on a surface element facing the camera equals ``share *
lux``; :func:`direct_illuminance` evaluates that quantity for any lights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from stereohead.errors import UserError
from stereohead.scenes.frames import translation
from stereohead.scenes.room import Room
from stereohead.toml import tomllib

#: Default target illuminance at the face (the second paper's bright condition), lux.
DEFAULT_LUX = 230.0
#: The face point is the head position moved this far towards the camera, m.
FACE_OFFSET_M = 0.1
#: Least share of a source's light on the face's upright frontal plane that its calibration counts
#: (see :func:`build_lights`); the portrait and studio scenes never come near it.
FRONTAL_SHARE = 0.25
#: Wavelength grid of :func:`spectrum_samples`, nm.
WAVELENGTHS_NM = np.arange(360.0, 830.0 + 0.5, 5.0)
#: Luminous efficacy of 555 nm radiation, lm/W.
KM = 683.0
PRESETS_PATH = Path(__file__).with_name("lighting.toml")
KINDS = ("point", "area_rect")
ANCHORS = {"window": "area_rect", "ceiling": "area_rect", "person": "point"}


# ----------------------------------------------------------------------------- spectra

@lru_cache(maxsize=None)
def _ybar_1nm() -> tuple[np.ndarray, np.ndarray]:
    import colour

    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    wl = np.asarray(cmfs.wavelengths, dtype=np.float64)
    y = np.asarray(cmfs.values[:, 1], dtype=np.float64)
    keep = (wl >= WAVELENGTHS_NM[0]) & (wl <= WAVELENGTHS_NM[-1])
    return wl[keep], y[keep]


def luminous_integral(wavelengths_nm: np.ndarray, values: np.ndarray) -> float:
    """``683 * integral(S ybar dlambda)`` of a sampled spectrum (linear interpolation, 1 nm steps).

    For a spectral radiance in W/(m^2 sr nm) this is the luminance in cd/m^2.
    """
    wl, ybar = _ybar_1nm()
    s = np.interp(wl, wavelengths_nm, values, left=0.0, right=0.0)
    return float(KM * np.trapezoid(s * ybar, wl)) if hasattr(np, "trapezoid") else float(KM * np.trapz(s * ybar, wl))


def available_spectra() -> tuple[str, ...]:
    """Names accepted by :func:`spectrum_samples` (``colour.SDS_ILLUMINANTS``)."""
    import colour

    return tuple(colour.SDS_ILLUMINANTS.keys())


@lru_cache(maxsize=None)
def spectrum_samples(name: str) -> tuple[np.ndarray, np.ndarray]:
    """A CIE illuminant on 360-830 nm / 5 nm, normalised to unit luminous integral.

    Parameters
    ----------
    name : str
        A key of ``colour.SDS_ILLUMINANTS`` (``'D65'``, ``'D75'``, ``'A'``, ``'FL2'``, ``'FL11'``, ...).

    Returns
    -------
    wavelengths_nm, values : (95,) ndarray
        Read-only; ``luminous_integral(wavelengths_nm, values) == 1``. Outside
        the illuminant's tabulated range the end values are held constant
        (colour-science's default extrapolation).
    """
    import colour

    if name not in colour.SDS_ILLUMINANTS:
        raise UserError(f"unknown spectrum {name!r}; expected a colour.SDS_ILLUMINANTS name such as "
                         "'D65', 'D75', 'A', 'FL2', 'FL11'")
    shape = colour.SpectralShape(WAVELENGTHS_NM[0], WAVELENGTHS_NM[-1], 5.0)
    sd = colour.SDS_ILLUMINANTS[name].copy().align(shape)
    wl = np.asarray(sd.wavelengths, dtype=np.float64)
    values = np.clip(np.asarray(sd.values, dtype=np.float64), 0.0, None)
    values = values / luminous_integral(wl, values)
    wl.setflags(write=False)
    values.setflags(write=False)
    return wl, values


# ----------------------------------------------------------------------------- lights

@dataclass(frozen=True, eq=False)
class Light:
    """One emitter, as the renderer consumes it.

    Parameters
    ----------
    name : str
        Unique within a preset and constant across samples (e.g. ``tube_2``).
    kind : {'point', 'area_rect'}
    spectrum : str
        Illuminant name for :func:`spectrum_samples`.
    position : (3,) ndarray
        World position (area: the rectangle's centre).
    to_world : (4, 4) ndarray
        ``area_rect``: Mitsuba ``rectangle`` transform, emitting side = local +z;
        ``point``: the translation to ``position``.
    intensity : float
        Scale of the normalised spectrum: candela (point) or cd/m^2 (area).
    source : str
        Name of the preset source this light belongs to.
    """

    name: str
    kind: str
    spectrum: str
    position: np.ndarray
    to_world: np.ndarray
    intensity: float
    source: str = ""

    @property
    def normal(self) -> np.ndarray:
        """Unit emitting-side normal of an area light."""
        n = np.cross(self.to_world[:3, 0], self.to_world[:3, 1])
        return n / np.linalg.norm(n)

    @property
    def size(self) -> tuple[float, float]:
        """Full extents (m) of an area light along its local x and y."""
        return (2.0 * float(np.linalg.norm(self.to_world[:3, 0])), 2.0 * float(np.linalg.norm(self.to_world[:3, 1])))

    def corners(self) -> np.ndarray:
        """(4, 3) corners of an area light, CCW seen from the emitting side."""
        T = self.to_world
        s = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
        return T[:3, 3] + s[:, :1] * T[:3, 0] + s[:, 1:] * T[:3, 1]

    def spectral_values(self) -> list[tuple[float, float]]:
        """``[(lambda_nm, intensity * S(lambda)), ...]``, ready for Mitsuba's ``{'type': 'spectrum', 'value': ...}``."""
        wl, s = spectrum_samples(self.spectrum)
        return [(float(a), float(self.intensity * b)) for a, b in zip(wl, s)]


def _rect_illuminance(T: np.ndarray, point: np.ndarray, normal: np.ndarray, luminance: float) -> float:
    """Illuminance (lux) at ``point`` (surface ``normal``) from a one-sided Lambertian rectangle.

    Midpoint rule over sub-patches no larger than a tenth of the distance to the
    rectangle (at least 16 x 16), each a small emitter with
    ``dE = L dA cos(emitter) cos(receiver) / d^2``; only directions where both
    cosines are positive count.
    """
    c, a, b = T[:3, 3], T[:3, 0], T[:3, 1]
    ne = np.cross(a, b)
    area = 4.0 * np.linalg.norm(ne)
    ne = ne / np.linalg.norm(ne)
    la, lb = np.linalg.norm(a), np.linalg.norm(b)
    rel = point - c
    q = c + np.clip(rel @ a / la ** 2, -1, 1) * a + np.clip(rel @ b / lb ** 2, -1, 1) * b
    dmin = max(float(np.linalg.norm(point - q)), 1e-4)
    na = int(np.clip(math.ceil(2 * la / (0.1 * dmin)), 16, 256))
    nb = int(np.clip(math.ceil(2 * lb / (0.1 * dmin)), 16, 256))
    s = (np.arange(na) + 0.5) / na * 2 - 1
    t = (np.arange(nb) + 0.5) / nb * 2 - 1
    Q = c + s[:, None, None] * a + t[None, :, None] * b          # (na, nb, 3) patch centres
    w = point - Q                                               # emitter -> receiver
    d2 = np.einsum("ijk,ijk->ij", w, w)
    d = np.sqrt(d2)
    cos_e = (w @ ne) / d
    cos_r = -(w @ normal) / d
    g = np.where((cos_e > 0) & (cos_r > 0), cos_e * cos_r / d2, 0.0)
    return float(luminance * area / (na * nb) * g.sum())


def direct_illuminance(lights: Sequence[Light], point: Sequence[float], normal: Sequence[float]) -> float:
    """Direct, unoccluded illuminance (lux) of ``lights`` at ``point`` on a surface with ``normal``.

    Parameters
    ----------
    lights : sequence of Light
    point : (3,) array_like
        Receiver position, world metres.
    normal : (3,) array_like
        Receiver surface normal (normalised here); light from behind it does not count.
    """
    p = np.asarray(point, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    total = 0.0
    for light in lights:
        if light.kind == "point":
            w = np.asarray(light.position, dtype=np.float64) - p
            d2 = float(w @ w)
            total += light.intensity * max(0.0, float(w @ n)) / math.sqrt(d2) / d2
        elif light.kind == "area_rect":
            total += _rect_illuminance(np.asarray(light.to_world, dtype=np.float64), p, n, light.intensity)
        else:
            raise UserError(f"light {light.name!r}: unknown kind {light.kind!r}; expected one of {KINDS}")
    return total


def face_point(head_position: Sequence[float], camera_position: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The face point and its normal: the head moved :data:`FACE_OFFSET_M` towards the camera, facing it."""
    h = np.asarray(head_position, dtype=np.float64)
    to_cam = np.asarray(camera_position, dtype=np.float64) - h
    n = to_cam / np.linalg.norm(to_cam)
    return h + FACE_OFFSET_M * n, n


# ----------------------------------------------------------------------------- presets

_RANGE, _INT, _CHOICE = "range", "int", "choice"
#: anchor -> key -> (type, default, bounds or choices). Ranges are closed intervals.
_SCHEMA: Mapping[str, Mapping[str, tuple]] = {
    "window": {"inset": (_RANGE, 0.035, (0.0, 0.5)), "scale": (_RANGE, 1.0, (0.05, 1.0))},
    "ceiling": {
        "count": (_INT, 1, (1, 64)), "length": (_RANGE, 1.2, (0.05, 10.0)), "width": (_RANGE, 0.05, (0.005, 10.0)),
        "spacing": (_RANGE, 1.0, (0.0, 5.0)), "toward_camera": (_RANGE, 0.8, (-5.0, 5.0)),
        "lateral": (_RANGE, 0.0, (-5.0, 5.0)), "drop": (_RANGE, 0.01, (0.0, 1.0)),
        "orientation": (_CHOICE, "across", ("across", "along", "random")),
    },
    "person": {
        "distance": (_RANGE, 0.75, (0.2, 5.0)), "azimuth_deg": (_RANGE, 60.0, (0.0, 85.0)),
        "elevation_deg": (_RANGE, 10.0, (-60.0, 60.0)), "side": (_CHOICE, "random", ("left", "right", "random")),
    },
}
_COMMON = ("name", "kind", "anchor", "spectrum", "share")


@dataclass(frozen=True)
class SourceSpec:
    """One validated source of a preset.

    ``params`` holds the anchor's keys with defaults filled in (ranges as ``(low, high)`` tuples).
    """

    name: str
    kind: str
    anchor: str
    spectrum: str
    share: float
    params: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class LightingPreset:
    """A validated lighting preset: its name, description and sources (their shares sum to 1)."""

    name: str
    description: str
    sources: tuple[SourceSpec, ...]

    def light_names(self) -> tuple[str, ...]:
        """Names of the lights :func:`build_lights` returns for this preset, in order."""
        out = []
        for s in self.sources:
            n = s.params.get("count", 1)
            out += [s.name] if n == 1 else [f"{s.name}_{k}" for k in range(n)]
        return tuple(out)


def _number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _parse_source(preset: str, index: int, raw: Any) -> SourceSpec:
    where = f"lighting preset {preset!r}, source {index}"
    if not isinstance(raw, dict):
        raise UserError(f"{where}: expected a table, got {type(raw).__name__}")
    if "name" in raw:
        where += f" ({raw['name']!r})"
    for key in _COMMON:
        if key not in raw:
            raise UserError(f"{where}: missing key {key!r}")
    name, kind, anchor, spectrum, share = (raw[k] for k in _COMMON)
    if not isinstance(name, str) or not name.replace("_", "").replace("-", "").isalnum():
        raise UserError(f"{where}: key 'name' must be an identifier-like string, got {name!r}")
    if anchor not in ANCHORS:
        raise UserError(f"{where}: key 'anchor' = {anchor!r} is not one of {tuple(ANCHORS)}")
    if kind != ANCHORS[anchor]:
        raise UserError(f"{where}: key 'kind' = {kind!r} does not fit anchor {anchor!r} (needs {ANCHORS[anchor]!r})")
    if not isinstance(spectrum, str) or spectrum not in available_spectra():
        raise UserError(f"{where}: key 'spectrum' = {spectrum!r} is not a colour.SDS_ILLUMINANTS name")
    if not _number(share) or not (0.0 < share <= 1.0):
        raise UserError(f"{where}: key 'share' = {share!r} must be a number in (0, 1]")
    schema = _SCHEMA[anchor]
    params: dict[str, Any] = {}
    for key, value in raw.items():
        if key in _COMMON:
            continue
        if key not in schema:
            raise UserError(f"{where}: unknown key {key!r} for anchor {anchor!r}; allowed: "
                             f"{sorted(_COMMON + tuple(schema))}")
        typ, _, bounds = schema[key]
        bad = f"{where}: key {key!r} = {value!r}"
        if typ == _CHOICE:
            if value not in bounds:
                raise UserError(f"{bad} is not one of {bounds}")
        elif typ == _INT:
            if not isinstance(value, int) or isinstance(value, bool) or not (bounds[0] <= value <= bounds[1]):
                raise UserError(f"{bad} must be an integer in [{bounds[0]}, {bounds[1]}]")
        else:
            lo_hi = (value, value) if _number(value) else value
            if (not isinstance(lo_hi, (list, tuple)) or len(lo_hi) != 2 or not all(_number(v) for v in lo_hi)):
                raise UserError(f"{bad} must be a number or a [low, high] pair")
            lo, hi = float(lo_hi[0]), float(lo_hi[1])
            if lo > hi:
                raise UserError(f"{bad}: low > high")
            if lo < bounds[0] or hi > bounds[1]:
                raise UserError(f"{bad} is outside [{bounds[0]}, {bounds[1]}]")
            value = (lo, hi)
        params[key] = value
    for key, (typ, default, _) in schema.items():
        params.setdefault(key, (float(default), float(default)) if typ == _RANGE else default)
    return SourceSpec(name, kind, anchor, spectrum, float(share), params)


def parse_preset(name: str, raw: Any) -> LightingPreset:
    """Validate one preset table (as parsed from TOML); ``ValueError`` names the preset and key."""
    if not isinstance(raw, dict):
        raise UserError(f"lighting preset {name!r}: expected a table, got {type(raw).__name__}")
    for key in raw:
        if key not in ("description", "sources"):
            raise UserError(f"lighting preset {name!r}: unknown key {key!r}; allowed: ['description', 'sources']")
    description = raw.get("description", "")
    if not isinstance(description, str):
        raise UserError(f"lighting preset {name!r}: key 'description' must be a string")
    sources_raw = raw.get("sources")
    if not isinstance(sources_raw, list) or not sources_raw:
        raise UserError(f"lighting preset {name!r}: key 'sources' must be a non-empty array of tables")
    sources = tuple(_parse_source(name, i, s) for i, s in enumerate(sources_raw))
    names = LightingPreset(name, description, sources).light_names()
    if len(set(names)) != len(names):
        raise UserError(f"lighting preset {name!r}: key 'name' repeats among sources: {names}")
    total = sum(s.share for s in sources)
    if abs(total - 1.0) > 1e-6:
        raise UserError(f"lighting preset {name!r}: key 'share' of the sources sums to {total:g}, not 1")
    return LightingPreset(name, description, sources)


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise UserError(f"lighting presets file {path}: invalid TOML: {e}") from e


@lru_cache(maxsize=1)
def _builtin_presets() -> Mapping[str, LightingPreset]:
    return {k: parse_preset(k, v) for k, v in _read_toml(PRESETS_PATH).items()}


def load_presets(extra_path: str | Path | None = None) -> dict[str, LightingPreset]:
    """The built-in presets, merged with (and overridden by) those of a user TOML file.

    Parameters
    ----------
    extra_path : path, optional
        A TOML file in the format of ``lighting.toml``; its tables add presets
        or replace built-in ones of the same name.

    Raises
    ------
    ValueError
        On unknown keys or bad values, naming the preset and the key.
    """
    presets = dict(_builtin_presets())
    if extra_path is not None:
        presets.update({k: parse_preset(k, v) for k, v in _read_toml(Path(extra_path)).items()})
    return presets


# ----------------------------------------------------------------------------- placement

def _draw(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    lo, hi = lo_hi
    return float(lo) if lo == hi else float(rng.uniform(lo, hi))


def _horizontal(v: np.ndarray, fallback=(0.0, -1.0, 0.0)) -> np.ndarray:
    h = np.array([v[0], v[1], 0.0])
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else np.asarray(fallback, dtype=np.float64)


def _rect(center: np.ndarray, long_axis: np.ndarray, length: float, width: float) -> np.ndarray:
    """Transform of a downward-emitting ceiling rectangle (local +z = -world z)."""
    short = np.cross(np.array([0.0, 0.0, -1.0]), long_axis)     # long x short = -z
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = long_axis * length / 2, short * width / 2, [0, 0, -1.0], center
    return T


def _ceiling_rects(spec: SourceSpec, room: Room, face: np.ndarray, to_cam_h: np.ndarray,
                   rng: np.random.Generator) -> list[np.ndarray]:
    p = spec.params
    count = p["count"]
    length, width = _draw(rng, p["length"]), _draw(rng, p["width"])
    spacing = _draw(rng, p["spacing"])
    toward, lateral = _draw(rng, p["toward_camera"]), _draw(rng, p["lateral"])
    orient = p["orientation"] if p["orientation"] != "random" else ("across", "along")[rng.integers(0, 2)]
    side = np.cross(np.array([0.0, 0.0, 1.0]), to_cam_h)
    long_axis, step = (side, to_cam_h) if orient == "across" else (to_cam_h, side)
    z = room.height - _draw(rng, p["drop"])
    centre = face[:2] + to_cam_h[:2] * toward + side[:2] * lateral
    # Fit the bank under the ceiling: shrink it if the room is too small, then shift it inside.
    margin = 0.05
    room_xy = np.array([room.width, room.depth]) - 2 * margin
    for _ in range(3):
        offsets = (np.arange(count) - (count - 1) / 2) * spacing
        corners = np.array([o * step[:2] + sl * long_axis[:2] * length / 2 + sw * step[:2] * width / 2
                            for o in offsets for sl in (-1, 1) for sw in (-1, 1)])
        extent = corners.max(0) - corners.min(0)
        if np.all(extent <= room_xy):
            break
        f = 0.999 * float(np.min(room_xy / np.maximum(extent, 1e-9)))
        spacing, length, width = spacing * f, length * f, width * f
    lo = margin - (centre + corners.min(0))
    hi = (room_xy + margin) - (centre + corners.max(0))
    centre = centre + np.clip(0.0, lo, hi)
    return [_rect(np.array([*(centre + o * step[:2]), z]), long_axis, length, width) for o in offsets]


def _lamp_position(spec: SourceSpec, room: Room, face: np.ndarray, to_cam_h: np.ndarray,
                   rng: np.random.Generator) -> np.ndarray:
    p = spec.params
    dist, az, el = _draw(rng, p["distance"]), _draw(rng, p["azimuth_deg"]), _draw(rng, p["elevation_deg"])
    # Image right, seen from the camera looking at the face: forward x up.
    right = np.cross(-to_cam_h, np.array([0.0, 0.0, 1.0]))
    sign = {"right": 1.0, "left": -1.0}.get(p["side"], float(rng.choice([-1.0, 1.0])))
    a, e = np.radians(az), np.radians(el)
    candidates = []
    for s in (sign, -sign):          # the other side if the lamp would be outside the room
        d = np.cos(e) * (np.cos(a) * to_cam_h + s * np.sin(a) * right) + np.sin(e) * np.array([0.0, 0.0, 1.0])
        candidates.append(face + dist * d)
        if room.contains(candidates[-1], 0.15):
            return candidates[-1]
    return np.clip(candidates[0], 0.15, room.size - 0.15)


def build_lights(preset: str | LightingPreset, lux: float, room: Room, head_position: Sequence[float],
                 camera_position: Sequence[float], rng: np.random.Generator) -> list[Light]:
    """Place a preset's sources for one scene and scale them to ``lux`` at the face.

    Parameters
    ----------
    preset : str or LightingPreset
        A built-in preset name (``'daylight'``, ``'neon'``, ``'side-lamp'``,
        ``'studio'``) or a preset from :func:`load_presets`.
    lux : float
        Target direct illuminance at the face point, lux (e.g. :data:`DEFAULT_LUX`).
    room : Room
        Supplies the window and the ceiling height / extent.
    head_position, camera_position : (3,) array_like
        World positions; the face point is :func:`face_point` of them. Pass the
        head's centre (``Placement.head_center``, eye level), not the neck pivot.
    rng : numpy.random.Generator
        Draws the geometry within the preset's ranges.

    Returns
    -------
    list[Light]
        In the order (and with the names) of ``preset.light_names()``: the
        count and names depend only on the preset.
    """
    if isinstance(preset, str):
        presets = _builtin_presets()
        if preset not in presets:
            raise UserError(f"unknown lighting preset {preset!r}; built-in: {sorted(presets)}")
        preset = presets[preset]
    if not (_number(lux) and lux > 0):
        raise UserError(f"target illuminance lux={lux!r} must be a positive number")
    face, normal = face_point(head_position, camera_position)
    to_cam_h = _horizontal(normal)
    lights: list[Light] = []
    for spec in preset.sources:
        if spec.anchor == "window":
            p = spec.params
            T = room.window.to_world(inset=_draw(rng, p["inset"]), scale=_draw(rng, p["scale"]))
            group = [(spec.name, T)]
        elif spec.anchor == "ceiling":
            rects = _ceiling_rects(spec, room, face, to_cam_h, rng)
            group = [(spec.name if len(rects) == 1 else f"{spec.name}_{k}", T) for k, T in enumerate(rects)]
        else:
            pos = _lamp_position(spec, room, face, to_cam_h, rng)
            group = [(spec.name, translation(pos))]
        unit = [Light(n, spec.kind, spec.spectrum, T[:3, 3].copy(), T, 1.0, spec.name) for n, T in group]
        e_unit = direct_illuminance(unit, face, normal)
        # A camera well below or above the eyes (a dashboard, a desk) sees the face from a side the
        # room's light barely reaches: the side it sees gets the lux, but the upright frontal plane
        # (where a lux meter held up at the face reads it) gets at most 1 / FRONTAL_SHARE times it.
        e_unit = max(e_unit, FRONTAL_SHARE * direct_illuminance(unit, face, to_cam_h))
        if not e_unit > 1e-9:
            raise UserError(f"lighting preset {preset.name!r}, source {spec.name!r}: delivers no direct light "
                             "to the face point (it is behind the face or faces away); check its geometry keys")
        scale = spec.share * lux / e_unit
        lights += [replace(light, intensity=scale) for light in unit]
    return lights
