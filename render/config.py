"""Render settings: one dataclass, readable from TOML, overridable from the command line.

Every field except the run-only ones (``n``, ``out``, ``workers``, ``threads``,
``backend``, ``address``) defines the data: a dataset
folder remembers them in its manifest and refuses to be extended with others.
"""

from __future__ import annotations

import dataclasses
import numbers
import os
from dataclasses import dataclass, field
from pathlib import Path

from stereohead.distance import check_distance
from stereohead.errors import InputNotFoundError, UserError
from stereohead.render.camera_effects import CAMERAS, CameraModel
from stereohead.render.window import LEADS, WINDOWS, WindowPlan
from stereohead.rig import DEFAULT_BASELINE_M, DEFAULT_FOCAL_LENGTH_MM, DEFAULT_SENSOR_WIDTH_MM, DEFAULT_SIZE, StereoRig
from stereohead.scenes.lighting import load_presets
from stereohead.scenes.poses import FPS, SAMPLERS, PoseRanges
from stereohead.scenes.scenario import SCENARIOS, distance_band
from stereohead.toml import tomllib

#: What of a person is rendered: the whole figure, or the head-and-shoulders bust of earlier versions.
BODIES = ("whole", "bust")
DETAILS = ("full", "test")
#: Denoisers of the rendered radiance (``denoise``).
DENOISERS = ("oidn",)
#: Fields a rig file sets (the camera geometry).
RIG_FILE_FIELDS = ("resolution", "baseline", "rig_orientation", "focal_length_mm", "sensor_width_mm")
BACKENDS = ("local", "ray")
#: Fields that do not change what sample i looks like (how and where it is rendered).
#: Fields left out of the manifest's settings: how a run is carried out, or (``window_lead``)
#: recorded in the manifest's window plan instead.
RUN_ONLY_FIELDS = ("n", "out", "workers", "threads", "backend", "address", "window_lead")


def _range(value, name: str) -> tuple[float, float]:
    lo, hi = (float(x) for x in value)
    if not lo < hi:
        raise UserError(f"{name} range must have low < high, got {lo}:{hi}")
    return lo, hi


@dataclass
class RenderConfig:
    """Everything that defines a rendered dataset (see ``stereohead render --help``).

    Angles in degrees, lengths in metres, lux at the face.
    """

    n: int = 200
    out: str = "data/renders"
    workers: int = 1
    threads: int | None = None  # Dr.Jit threads per worker; None: the cores divided among the workers
    backend: str = "local"
    address: str | None = None  # Ray cluster to join ("auto", "HOST:PORT"); None starts a local instance
    seed: int = 0
    lighting: list[str] = field(default_factory=lambda: ["daylight", "neon", "side-lamp"])
    lux: list[float] = field(default_factory=lambda: [230.0])
    scenario: list[str] = field(default_factory=lambda: ["portrait"])
    resolution: tuple[int, int] = DEFAULT_SIZE
    spp: int = 16
    max_depth: int = 2  # direct light only; the presets carry fill sources for the bounce light (see README)
    # Light samples per camera sample with Mitsuba's direct integrator (needs max_depth 2); None: the
    # path tracer's one. Cheaper than spp against the light-sampling noise that dominates 16-spp renders.
    emitter_samples: int | None = None
    identities: tuple[int, int] = (0, 80)
    sampler: str = "random"
    sequence_length: int = 300
    # Frames per second of the sequence samplers: a lower rate spreads the same frame count over a
    # longer stretch of looking around (frame k at rate r is the person at time k / r).
    frame_rate: float = FPS
    grid_steps: tuple[float, float, float] = (15.0, 10.0, 10.0)
    pan: tuple[float, float] = (-90.0, 90.0)
    tilt: tuple[float, float] = (-40.0, 40.0)
    roll: tuple[float, float] = (-20.0, 20.0)
    baseline: float = DEFAULT_BASELINE_M
    rig_orientation: str = "horizontal"
    focal_length_mm: float | None = DEFAULT_FOCAL_LENGTH_MM
    sensor_width_mm: float | None = DEFAULT_SENSOR_WIDTH_MM
    # A rig file (stereohead calibrate / rig convert): the camera's rectified geometry replaces the
    # lens, resolution, baseline and orientation settings above (see rig()).
    rig_file: str | None = None
    camera_height: float | None = None
    camera_tilt: float | None = None
    # Camera-to-head band in metres for every scenario; None: each scenario's own (DISTANCE_RANGES).
    distance: tuple[float, float] | None = None
    # Degrees the rig is moved about the vertical through the head (person, room and light stay): the
    # same scenes as seen by a second rig of a camera set; None (or 0): the scenario's own rig.
    orbit: float | None = None
    # "head": render only each sample's head window of both views (render/window.py); None: full frames.
    window: str | None = None
    # What a head window holds beside the head for the second view (render/window.py LEADS): the
    # head's own disparity ("head"), or the whole search range ("search", the windows of earlier
    # datasets; a resumed one keeps its own).
    window_lead: str = "head"
    # "oidn": Intel Open Image Denoise on each view's radiance (with albedo and normals) before the
    # sensor model; None: the renderer's own noise stays in the images.
    denoise: str | None = None
    # False: the sensor model adds no shot or read noise (exposure, gain, white balance and the tone
    # curve stay): what the camera's own noise costs a model, measured against the renderer's.
    sensor_noise: bool = True
    # "ideal": the sensor model alone (the renders of the shipped model); "real": camera effects drawn
    # per sample from camera_ranges over the defaults of render/camera_effects.CameraModel.
    camera: str = "ideal"
    camera_ranges: dict | None = None  # overrides of CameraModel's ranges (camera "real" only)
    head_detail: str = "full"
    body: str = "whole"
    hands_near_face: float = 0.15  # share of samples with one hand at the face (whole bodies only)
    lighting_file: str | None = None
    variant: str | None = None
    spectral: bool = False
    shard_size: int = 50

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first setting that is out of bounds."""
        if self.n < 0:
            raise UserError(f"n must be >= 0, got {self.n}")
        if self.workers < 1:
            raise UserError(f"workers must be >= 1, got {self.workers}")
        if self.threads is not None and not 1 <= self.threads <= 1024:
            raise UserError(f"threads must be in [1, 1024], got {self.threads}")
        if self.backend not in BACKENDS:
            raise UserError(f"backend must be one of {', '.join(BACKENDS)}, not {self.backend!r}")
        if self.address is not None and self.backend != "ray":
            raise UserError(f"--address {self.address} needs --backend ray")
        if not (1 <= self.spp <= 4096):
            raise UserError(f"spp must be in [1, 4096], got {self.spp}")
        if not (1 <= self.max_depth <= 32):
            raise UserError(f"max_depth must be in [1, 32], got {self.max_depth}")
        if self.emitter_samples is not None:
            if not (1 <= self.emitter_samples <= 256):
                raise UserError(f"emitter_samples must be in [1, 256], got {self.emitter_samples}")
            if self.max_depth != 2:
                raise UserError("emitter_samples renders direct light only and needs max_depth 2, "
                                 f"got {self.max_depth}")
        w, h = self.resolution
        if not (16 <= w <= 4096 and 16 <= h <= 4096):
            raise UserError(f"resolution {w}x{h} is outside 16..4096 pixels")
        lo, hi = self.identities
        if not (0 <= lo < hi):
            raise UserError(f"identities must be a range lo:hi with 0 <= lo < hi, got {lo}:{hi}")
        if self.sampler not in SAMPLERS:
            raise UserError(f"sampler must be one of {', '.join(SAMPLERS)}, not {self.sampler!r}")
        if self.body not in BODIES:
            raise UserError(f"body must be one of {', '.join(BODIES)}, not {self.body!r}")
        if not 0.0 <= self.hands_near_face <= 1.0:
            raise UserError(f"hands_near_face must be in [0, 1], got {self.hands_near_face}")
        if self.head_detail not in DETAILS:
            raise UserError(f"head_detail must be one of {', '.join(DETAILS)}, not {self.head_detail!r}")
        if not self.lux or any(not (0.1 <= x <= 100000) for x in self.lux):
            raise UserError(f"lux values must lie in [0.1, 100000], got {self.lux}")
        if not self.lighting:
            raise UserError("at least one lighting preset is needed")
        if self.lighting_file is not None and not Path(self.lighting_file).is_file():
            raise InputNotFoundError(f"lighting file {self.lighting_file} does not exist")
        presets = load_presets(self.lighting_file)
        unknown = [name for name in self.lighting if name not in presets]
        if unknown:
            raise UserError(f"unknown lighting preset(s) {', '.join(unknown)}; known: {', '.join(sorted(presets))}")
        if not self.scenario:
            raise UserError("at least one scenario is needed")
        unknown = [name for name in self.scenario if name not in SCENARIOS]
        if unknown:
            raise UserError(f"unknown scenario(s) {', '.join(unknown)}; known: {', '.join(SCENARIOS)}")
        if self.shard_size < 1:
            raise UserError(f"shard_size must be >= 1, got {self.shard_size}")
        if self.sequence_length < 2:
            raise UserError(f"sequence_length must be >= 2, got {self.sequence_length}")
        if not 0.01 <= float(self.frame_rate) <= 1000:
            raise UserError(f"frame_rate must be in [0.01, 1000] frames per second, got {self.frame_rate}")
        for name in ("pan", "tilt", "roll"):
            setattr(self, name, _range(getattr(self, name), name))
        if self.distance is not None:
            self.distance = check_distance(self.distance)
        if self.denoise is not None and self.denoise not in DENOISERS:
            raise UserError(f"denoise must be one of {', '.join(DENOISERS)} (or unset), not {self.denoise!r}")
        if self.window_lead not in LEADS:
            raise UserError(f"window_lead must be one of {', '.join(LEADS)}, not {self.window_lead!r}")
        if self.window is not None and self.window not in WINDOWS:
            raise UserError(f"window must be one of {', '.join(WINDOWS)} (or unset for full frames), "
                             f"not {self.window!r}")
        if self.camera not in CAMERAS:
            raise UserError(f"camera must be one of {', '.join(CAMERAS)}, not {self.camera!r}")
        if self.camera_ranges is not None and self.camera != "real":
            raise UserError("camera_ranges sets the ranges of camera \"real\"; set camera = \"real\" or drop them")
        self.camera_model()  # names a bad range
        if self.orbit is not None and not -90.0 <= float(self.orbit) <= 90.0:
            raise UserError(f"orbit must be in [-90, 90] degrees, got {self.orbit}")
        PoseRanges(pan=self.pan, tilt=self.tilt, roll=self.roll)  # the convention's domain, naming the angle
        if self.rig_file is not None:
            self._adopt_rig_file()
        self.rig()  # validates baseline, orientation and optics

    def _adopt_rig_file(self) -> None:
        """Take the geometry from the rig file; a differing explicit setting is an error, not overridden."""
        from stereohead.camera.rigfile import load_rig

        rig = load_rig(self.rig_file)
        if abs(rig.fx - rig.fy) > 1e-6 * rig.fx:
            raise UserError(f"rig file {self.rig_file} has fx={rig.fx} and fy={rig.fy}; renders need square pixels "
                             "(a rectification by cv2.stereoRectify gives them)")
        defaults = {f.name: f.default for f in dataclasses.fields(RenderConfig)}
        from_rig = dict(zip(RIG_FILE_FIELDS, ((rig.width, rig.height), rig.baseline, rig.orientation, None, None)))
        for name, value in from_rig.items():
            given = getattr(self, name)
            if given != value and given != defaults[name] and not (
                    name == "baseline" and abs(given - value) <= 1e-9 * value):
                raise UserError(f"rig file {self.rig_file} sets {name} to {value}; drop the {name} setting "
                                 f"({given}) or the rig file")
            setattr(self, name, tuple(value) if isinstance(value, tuple) else value)
        self._rig = rig

    def rig(self) -> StereoRig:
        """The camera rig of the renders: the rig file's rectified rig, else one from the lens settings."""
        if self.rig_file is not None:
            return self._rig
        if self.focal_length_mm is None or self.sensor_width_mm is None:
            raise UserError("focal_length_mm and sensor_width_mm are needed without a rig file")
        w, h = self.resolution
        return StereoRig.from_lens(w, h, self.focal_length_mm, self.sensor_width_mm, self.baseline,
                                   self.rig_orientation)

    def camera_model(self) -> CameraModel | None:
        """The ranges of the camera effects (None for camera "ideal": the sensor model alone)."""
        return None if self.camera == "ideal" else CameraModel.from_settings(self.camera_ranges)

    def window_plan(self) -> WindowPlan | None:
        """How the samples' windows are cut (None for full frames)."""
        return None if self.window is None else WindowPlan.for_band(self.rig(), self.distance_band(),
                                                                    lead=self.window_lead)

    def distance_band(self) -> tuple[float, float]:
        """The camera-to-head band the data covers, m: ``distance``, else its scenarios' bands together."""
        return distance_band(self.scenario, self.distance)

    def settings(self) -> dict:
        """The JSON-able settings that define the data (all but the run-only fields)."""
        d = dataclasses.asdict(self)
        for k in RUN_ONLY_FIELDS:
            d.pop(k)
        if d["frame_rate"] == FPS:  # the setting is newer than most data: at its default, keys stay as they were
            d.pop("frame_rate")
        if d["sensor_noise"]:  # and for the sensor's noise
            d.pop("sensor_noise")
        if d["camera"] == "ideal":  # the same for the camera model (ideal has no ranges)
            d.pop("camera")
            d.pop("camera_ranges")
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = list(v)
        if self.lighting_file:
            d["lighting_file"] = str(Path(self.lighting_file).resolve())
            d["lighting_file_text"] = Path(self.lighting_file).read_text()
        if self.rig_file:
            import json

            # the whole file (rectified rig and the camera's raw calibration) travels with the data
            d["rig_file"] = str(Path(self.rig_file).resolve())
            d["rig_file_content"] = json.loads(Path(self.rig_file).read_text())
        return d

    def replace(self, **changes) -> "RenderConfig":
        """A copy with the given fields changed (validated again, like any new config)."""
        return dataclasses.replace(self, **changes)


def parse_list(text: str, kind=str) -> list:
    """'a,b,c' -> ['a', 'b', 'c'] (converted with ``kind``)."""
    items = [t.strip() for t in str(text).split(",") if t.strip()]
    if not items:
        raise UserError(f"empty list {text!r}")
    return [kind(t) for t in items]


def parse_span(text: str, kind=float) -> tuple:
    """'lo:hi' -> (lo, hi)."""
    parts = str(text).split(":")
    if len(parts) != 2:
        raise UserError(f"expected a range lo:hi, got {text!r}")
    return kind(parts[0]), kind(parts[1])


def parse_resolution(text: str) -> tuple[int, int]:
    """'WIDTHxHEIGHT' (case-insensitive x) -> (width, height)."""
    parts = str(text).lower().split("x")
    if len(parts) != 2:
        raise UserError(f"expected a resolution WIDTHxHEIGHT such as 320x240, got {text!r}")
    return int(parts[0]), int(parts[1])


def _is_int(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _items(is_item, count: int | None = None):
    """A check of a list or tuple (of ``count`` items, if given) whose items all pass ``is_item``."""
    def check(value) -> bool:
        return (isinstance(value, (list, tuple)) and (count is None or len(value) == count)
                and all(is_item(v) for v in value))
    return check


#: A field's annotated type -> a check of a value (after _coerce) and what the setting takes, in words.
_KINDS = {
    "int": (_is_int, "an integer"),
    "float": (_is_number, "a number"),
    "str": (lambda v: isinstance(v, str), "a string"),
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "list[str]": (_items(lambda v: isinstance(v, str)), "a name or a list of names"),
    "list[float]": (_items(_is_number), "a number or a list of numbers"),
    "tuple[int, int]": (_items(_is_int, 2), "a range lo:hi of integers or a list of two integers"),
    "tuple[float, float]": (_items(_is_number, 2), "a range lo:hi or a list of two numbers"),
    "tuple[float, float, float]": (_items(_is_number, 3), "three numbers, as a list or comma-separated"),
    "dict": (lambda v: isinstance(v, dict), "a table"),
}
#: Settings whose words differ from their type's.
_EXPECTED = {
    "resolution": "a resolution WIDTHxHEIGHT such as 320x240 or a list of two integers",
    "grid_steps": "three numbers pan,tilt,roll (degrees)",
    "rig_file": "a file path",
    "lighting_file": "a file path",
    "camera_ranges": "a table of camera-effect ranges ([render.camera_ranges] in TOML)",
}
#: Settings that name a file: a path object does as well as a string.
_PATH_FIELDS = ("rig_file", "lighting_file")


def _is_path(value) -> bool:
    return isinstance(value, (str, os.PathLike))


def _kind(name: str):
    """The check of the setting ``name``'s values and what it takes, in words (see _KINDS)."""
    annotation = RenderConfig.__dataclass_fields__[name].type
    optional = annotation.endswith(" | None")
    is_kind, words = _KINDS[annotation.removesuffix(" | None")]
    if name in _PATH_FIELDS:
        is_kind = _is_path

    def check(value) -> bool:
        return (optional and value is None) or is_kind(value)
    return check, _EXPECTED.get(name, words)


def _coerce(name: str, value, current):
    """Turn a TOML or CLI value into the field's type."""
    if name == "resolution" and isinstance(value, str):
        return parse_resolution(value)
    if name == "identities" and isinstance(value, str):
        return parse_span(value, int)
    if name in ("pan", "tilt", "roll") and isinstance(value, str):
        return parse_span(value, float)
    if name in ("lighting", "scenario") and isinstance(value, str):
        return parse_list(value)
    if name == "lux":
        items = parse_list(value, float) if isinstance(value, str) else (
            value if isinstance(value, (list, tuple)) else [value])
        return [float(x) if _is_number(x) else x for x in items]  # true is not a number of lux
    if name == "grid_steps" and isinstance(value, str):
        return tuple(parse_list(value, float))
    if isinstance(current, tuple) and isinstance(value, list):
        return tuple(value)
    return value


def _setting(name: str, value, current):
    """``value`` of the setting ``name`` in the field's type; a value of the wrong kind is a one-line ValueError.

    The message names the setting, what it takes and the value given (``render setting lux: expected a
    number or a list of numbers, got 'bright'``); whether the value is in bounds is RenderConfig.validate's.
    """
    if name == "distance":  # "LO:HI" or a pair: the one rule and message of `stereohead estimate --distance` too
        return check_distance(value)
    is_kind, expected = _kind(name)
    try:
        coerced = _coerce(name, value, current)
        if is_kind(coerced):
            return coerced
    except (ValueError, TypeError):  # float("bright"), int("x"), a span without its colon, ...
        pass
    raise UserError(f"render setting {name}: expected {expected}, got {value!r}")


def load_config(path: str | Path | None = None, **overrides) -> RenderConfig:
    """Build a :class:`RenderConfig` from an optional TOML file (``[render]`` table or top-level keys), then overrides.

    Unknown keys are an error naming the key, so a typo is never silently ignored.
    """
    values: dict = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise InputNotFoundError(f"config file {path} does not exist")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise UserError(f"config file {path} is not valid TOML: {exc}") from exc
        values.update(data.get("render", data))
    values.update({k: v for k, v in overrides.items() if v is not None})
    defaults = RenderConfig.__dataclass_fields__
    unknown = sorted(set(values) - set(defaults))
    if unknown:
        raise UserError(f"unknown render setting(s): {', '.join(unknown)}; known: {', '.join(defaults)}")
    if values.get("rig_file") is not None:
        clash = [k for k in RIG_FILE_FIELDS if k in values]
        if clash:
            raise UserError(f"the rig file {values['rig_file']} gives the camera geometry; drop the "
                             f"{', '.join(clash)} setting(s)")
    base = RenderConfig()
    coerced = {k: _setting(k, v, getattr(base, k)) for k, v in values.items()}
    return RenderConfig(**{**dataclasses.asdict(base), **coerced})
