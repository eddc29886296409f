"""Camera effects: what real stereo cameras add to their images and the ideal sensor model lacks.

The renderer's sensor (:mod:`stereohead.render.sensor`) is an ideal camera: a perfect
lens, an exact white balance, the sRGB curve, raw 8-bit output and a perfectly
rectified pair. Real webcams and stereo heads differ from it in ways that a pose
net trained on renders never sees. :class:`CameraModel` lists them, each as a
range that training data is spread over (domain randomisation); :func:`sample_effects`
draws one concrete camera per sample (:class:`CameraEffects`), and the functions
below apply it where a real camera does:

1. optics, on the linear radiance before the sensor: defocus (:func:`defocus`), motion
   blur (:func:`motion_blur`), vignetting (:func:`vignette`) and, on the second view
   only, the residual of a real calibration (:func:`calibration_residual`);
2. metering: auto exposure that weighs the face, with a bias
   (:func:`stereohead.render.sensor.auto_expose`'s ``face_box``, ``face_weight``, ``bias_ev``);
3. the sensor's noise and gain, with the white balance missed by a colour cast
   (:func:`cast_gains`);
4. encoding through a response curve other than sRGB's (:func:`response_lut`);
5. JPEG compression of the 8-bit images (:func:`jpeg`).

Effects that depend on where a pixel lies in the frame (vignetting, the calibration
residual's rotation, JPEG's block grid) take full-frame coordinates, so that a head
window (:mod:`stereohead.render.window`) gets the pixels of the same place of the
full frame. Blur near a window's edge sees the window's edge instead of the frame
beyond it; the window's margins keep that away from the head.

``camera = "ideal"`` (the render default) applies none of this and leaves the
renders byte for byte as they were; ``camera = "real"`` draws from the ranges below.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from stereohead.errors import UserError

# the one warp, drawn here and measured and undone on the robot side
from stereohead.frontend.residual import residual_warp
from stereohead.render.sensor import (
    LUMA,
    LUT_MAX,
    Exposure,
    SensorModel,
    auto_expose,
    capture,
    radiance_to_luminance_units,
    srgb_encode,
)

#: Camera models of the ``camera`` render setting.
CAMERAS = ("ideal", "real")
#: The width, pixels, at which blur sizes are given; they scale with the frame's width.
BLUR_REFERENCE_WIDTH = 640
#: JPEG's block grid (a 4:2:0 macroblock) that a window is aligned to in the full frame.
JPEG_BLOCK = 16

Range = tuple[float, float] | None


def _effect(default: Range, limits: tuple[float, float], unit: str, what: str):
    """A :class:`CameraModel` field: its default range, the values it may take, its unit and meaning."""
    return field(default=default, metadata={"limits": limits, "unit": unit, "what": what})


@dataclass(frozen=True)
class CameraModel:
    """The ranges of the camera effects a real camera adds (``camera = "real"``).

    Each field is a range ``(lo, hi)`` drawn uniformly per sample, or None for off (a
    range of one value, ``(v, v)``, fixes the effect). The defaults are chosen to span
    what webcams and low-cost stereo heads give, not one camera:

    Parameters
    ----------
    warmth : range, log2 of the red gain over the blue gain
        Auto white balance misses by about a quarter to a third of a stop on the
        blue-red axis under mixed or tungsten light; +-0.35 covers warm and cold casts.
    tint : range, log2 of the green gain over red and blue
        The green-magenta miss (fluorescent light, cheap Bayer filters); a yellow-green
        image such as the desk rig's is warmth > 0 with tint > 0.
    vignetting : range, share of light lost at the frame's corners
        Wide, fast, cheap lenses lose a third to a half at the corners, good ones a few
        per cent (a cos^4-like fall-off, :func:`vignette`).
    gamma : range, exponent on the sRGB-encoded value
        Webcams' response curves are brighter or darker in the mid-tones than sRGB.
    contrast : range, S-curve strength
        < 0 flattens, > 0 steepens the mid-tones (:func:`response_lut`).
    defocus_px : range, Gaussian sigma in pixels at 640 pixels width
        A fixed-focus lens sharp at one distance; drawn for each view apart (two lenses
        are never focused alike).
    motion_px : range, length of a straight motion streak in pixels at 640 pixels width
        A head turning at tens of degrees a second through a 1/30 s exposure moves a few
        pixels; the direction is drawn uniformly, the same in both views.
    jpeg_quality : range, JPEG quality (libjpeg's 1-100 scale)
        USB webcams send MJPEG at 50-95 to fit the bus; None: uncompressed output.
    row_offset_px : range, magnitude in pixels of the second view's vertical offset
        The rectified rows of a real calibration stay 0.3-2 px apart; the sign is drawn.
    rotation_deg : range, magnitude of the second view's in-plane rotation, degrees
        A small rotation between the rectified views that the calibration missed, about the
        frame's centre; the sign is drawn.
    face_weight : range, share of the metering given to the head's box
        Cameras with face-priority exposure give the face most of the meter; without it a
        lamp or window in view leaves the face dark, or bright walls blow it out.
    exposure_bias_ev : range, stops
        Cameras expose a little brighter or darker than the meter's mid-grey.
    """

    warmth: Range = _effect((-0.35, 0.35), (-1.5, 1.5), "log2", "red over blue gain (white balance miss)")
    tint: Range = _effect((-0.2, 0.2), (-1.0, 1.0), "log2", "green over red and blue gain")
    vignetting: Range = _effect((0.0, 0.45), (0.0, 0.9), "share", "light lost at the frame's corners")
    gamma: Range = _effect((0.8, 1.25), (0.4, 2.5), "exponent", "on the sRGB-encoded value")
    contrast: Range = _effect((-0.2, 0.4), (-0.9, 0.9), "strength", "S-curve of the tone curve")
    defocus_px: Range = _effect((0.0, 1.2), (0.0, 8.0), "px at 640 wide", "Gaussian blur sigma, each view")
    motion_px: Range = _effect((0.0, 4.0), (0.0, 32.0), "px at 640 wide", "motion streak length, both views")
    jpeg_quality: Range = _effect((50.0, 95.0), (5.0, 100.0), "quality", "JPEG compression of both views")
    row_offset_px: Range = _effect((0.3, 2.0), (0.0, 10.0), "px", "second view's vertical offset, either sign")
    rotation_deg: Range = _effect((0.0, 0.2), (0.0, 2.0), "deg", "second view's in-plane rotation, either sign")
    face_weight: Range = _effect((0.3, 0.8), (0.0, 1.0), "share", "of auto exposure's meter on the head")
    exposure_bias_ev: Range = _effect((-0.5, 0.5), (-3.0, 3.0), "EV", "exposure against the meter")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            lo, hi = f.metadata["limits"]
            if not (isinstance(value, tuple) and len(value) == 2 and value[0] <= value[1]
                    and lo <= value[0] and value[1] <= hi):
                raise UserError(f"camera_ranges.{f.name}: expected a range lo:hi with {lo} <= lo <= hi <= {hi} "
                                 f"({f.metadata['unit']}), got {value!r}")

    @classmethod
    def ideal(cls) -> "CameraModel":
        """Every effect off."""
        return cls(**{f.name: None for f in dataclasses.fields(cls)})

    @classmethod
    def from_settings(cls, overrides: dict | None) -> "CameraModel":
        """The default ranges with ``overrides`` (a TOML table): a range, one number (fixed) or false (off).

        An unknown key or a value of the wrong kind is a one-line UserError naming the key.
        """
        names = [f.name for f in dataclasses.fields(cls)]
        values = {}
        for key, value in (overrides or {}).items():
            if key not in names:
                raise UserError(f"unknown camera_ranges key {key!r}; known: {', '.join(names)}")
            values[key] = _as_range(key, value)
        return cls(**values)

    def to_dict(self) -> dict:
        """The ranges as plain data (lists, None for off) for a manifest."""
        return {k: None if v is None else [float(x) for x in v] for k, v in asdict(self).items()}


def _as_range(key: str, value) -> Range:
    if value is False or value is None or value == "off":
        return None
    if isinstance(value, bool):
        raise UserError(f"camera_ranges.{key}: true is not a range; give lo:hi, a number or false (off)")
    if isinstance(value, (int, float)):
        return float(value), float(value)
    if isinstance(value, str) and ":" in value:
        value = value.split(":")
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise UserError(f"camera_ranges.{key}: expected a range lo:hi, a number or false (off), "
                         f"got {value!r}") from None
    return lo, hi


@dataclass(frozen=True)
class CameraEffects:
    """One camera drawn from a :class:`CameraModel` (the sample's ``meta["camera"]``); defaults: no effect."""

    warmth: float = 0.0
    tint: float = 0.0
    vignetting: float = 0.0
    gamma: float = 1.0
    contrast: float = 0.0
    defocus_left_px: float = 0.0
    defocus_right_px: float = 0.0
    motion_px: float = 0.0
    motion_angle_deg: float = 0.0
    jpeg_quality: int | None = None
    row_offset_px: float = 0.0
    rotation_deg: float = 0.0
    face_weight: float = 0.0
    exposure_bias_ev: float = 0.0

    def to_dict(self) -> dict:
        """The drawn values as plain data."""
        return {k: (v if v is None or isinstance(v, int) else round(float(v), 6)) for k, v in asdict(self).items()}


def sample_effects(model: CameraModel, camera_rng: np.random.Generator,
                   frame_rng: np.random.Generator) -> CameraEffects:
    """One concrete camera from ``model``'s ranges.

    ``camera_rng`` draws what belongs to the camera (the same through a sequence when it is
    seeded by the sequence), ``frame_rng`` what changes every frame (the motion streak). Every
    range takes one uniform draw whether it is on or not, so switching one effect off or
    changing its range leaves the others' values as they were.
    """
    u = camera_rng.random(14)
    m = frame_rng.random(2)

    def draw(name: str, v: float, off: float) -> float:
        r = getattr(model, name)
        return off if r is None else float(r[0] + v * (r[1] - r[0]))

    def signed(name: str, v: float, sign: float) -> float:
        return draw(name, v, 0.0) * (1.0 if sign < 0.5 else -1.0)

    quality = draw("jpeg_quality", u[8], -1.0)
    angle = 0.0 if model.motion_px is None else float(180.0 * m[1])
    return CameraEffects(
        warmth=draw("warmth", u[0], 0.0), tint=draw("tint", u[1], 0.0), vignetting=draw("vignetting", u[2], 0.0),
        gamma=draw("gamma", u[3], 1.0), contrast=draw("contrast", u[4], 0.0),
        defocus_left_px=draw("defocus_px", u[5], 0.0), defocus_right_px=draw("defocus_px", u[6], 0.0),
        motion_px=draw("motion_px", m[0], 0.0), motion_angle_deg=angle,
        jpeg_quality=None if quality < 0 else int(round(quality)),
        row_offset_px=signed("row_offset_px", u[9], u[10]), rotation_deg=signed("rotation_deg", u[11], u[7]),
        face_weight=draw("face_weight", u[12], 0.0), exposure_bias_ev=draw("exposure_bias_ev", u[13], 0.0),
    )


# -------------------------------------------------------------------------------------- colour and tone
def cast_gains(warmth: float, tint: float) -> np.ndarray:
    """Per-channel (R, G, B) gains of a white-balance miss, scaled to keep the luminance of gray."""
    gains = np.array([2.0 ** (0.5 * warmth), 2.0 ** tint, 2.0 ** (-0.5 * warmth)])
    return gains / float(gains @ LUMA)


def response_lut(gamma: float, contrast: float) -> np.ndarray:
    """8-bit code of each 16-bit linear level through sRGB, then ``gamma`` and an S-curve of ``contrast``.

    The S-curve blends the value with its smoothstep, ``(1 - c) y + c (3y^2 - 2y^3)``:
    monotonic for ``-2 < c <= 1``, black and white stay where they are.
    """
    y = np.power(srgb_encode((np.arange(LUT_MAX + 1) + 0.5) / LUT_MAX), gamma)
    y = (1.0 - contrast) * y + contrast * y * y * (3.0 - 2.0 * y)
    return np.round(np.clip(y, 0.0, 1.0) * 255.0).astype(np.uint8)


# -------------------------------------------------------------------------------------- optics
def _frame_grid(shape: tuple[int, int], frame_size: tuple[int, int], origin: tuple[int, int]):
    """Full-frame x and y, relative to the frame's centre, of an image of ``shape`` at ``origin``."""
    w, h = frame_size
    x = np.arange(shape[1], dtype=np.float32) + np.float32(origin[0] - (w - 1) / 2)
    y = np.arange(shape[0], dtype=np.float32) + np.float32(origin[1] - (h - 1) / 2)
    return x, y


def vignette_gain(shape: tuple[int, int], strength: float, frame_size: tuple[int, int],
                  origin: tuple[int, int] = (0, 0)) -> np.ndarray:
    """The (H, W) float32 share of light kept at each pixel of an image of ``shape`` at ``origin`` of the frame.

    The fall-off is the cos^4 law's shape, ``(1 + k rho^2)^-2`` with ``rho`` the distance from
    the frame's centre over the centre-to-corner distance, ``k`` set so that a corner keeps
    ``1 - strength``. ``frame_size`` is the full frame's (width, height).
    """
    x, y = _frame_grid(shape, frame_size, origin)
    corner2 = ((frame_size[0] - 1) / 2) ** 2 + ((frame_size[1] - 1) / 2) ** 2
    k = np.float32(((1.0 - strength) ** -0.5 - 1.0) / corner2)
    gain = np.add.outer(k * y * y, k * x * x) + np.float32(1.0)
    return np.reciprocal(gain * gain, out=gain)


def vignette(image: np.ndarray, strength: float, frame_size: tuple[int, int],
             origin: tuple[int, int] = (0, 0)) -> np.ndarray:
    """``image`` darkened towards the frame's corners (:func:`vignette_gain`), by ``strength`` at a corner."""
    if strength <= 0:
        return image
    return image * vignette_gain(image.shape[:2], strength, frame_size, origin)[..., None]


def defocus(image: np.ndarray, sigma_px: float) -> np.ndarray:
    """A Gaussian blur of ``sigma_px`` (a lens focused off the subject)."""
    import cv2

    if sigma_px <= 0:
        return image
    return cv2.GaussianBlur(image, (0, 0), sigmaX=float(sigma_px), borderType=cv2.BORDER_REPLICATE)


def motion_kernel(length_px: float, angle_deg: float) -> np.ndarray:
    """A normalised straight streak of ``length_px`` at ``angle_deg`` (from the image's x axis, y down)."""
    half = int(math.ceil(length_px / 2)) + 1
    kernel = np.zeros((2 * half + 1, 2 * half + 1), np.float64)
    steps = max(2, int(math.ceil(4 * length_px)))
    t = np.linspace(-length_px / 2, length_px / 2, steps)
    a = math.radians(angle_deg)
    xs, ys = half + t * math.cos(a), half + t * math.sin(a)
    x0, y0 = np.floor(xs).astype(int), np.floor(ys).astype(int)
    fx, fy = xs - x0, ys - y0
    for dx, dy, wgt in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        np.add.at(kernel, (y0 + dy, x0 + dx), wgt)  # bilinear splats: a sub-pixel streak keeps its centre
    return (kernel / kernel.sum()).astype(np.float32)


def motion_blur(image: np.ndarray, length_px: float, angle_deg: float) -> np.ndarray:
    """``image`` smeared along a straight streak (:func:`motion_kernel`)."""
    import cv2

    if length_px <= 0:
        return image
    return cv2.filter2D(image, -1, motion_kernel(length_px, angle_deg), borderType=cv2.BORDER_REPLICATE)


def calibration_residual(image: np.ndarray, row_offset_px: float, rotation_deg: float,
                         frame_size: tuple[int, int], origin: tuple[int, int] = (0, 0)) -> np.ndarray:
    """The second view as a real calibration leaves it: moved by :func:`residual_matrix` (:func:`residual_warp`)."""
    return residual_warp(image, row_offset_px, rotation_deg, frame_size, origin)


def blur_scale(frame_size: tuple[int, int]) -> float:
    """Blur sizes are given at :data:`BLUR_REFERENCE_WIDTH`; this frame's pixels per such pixel."""
    return frame_size[0] / BLUR_REFERENCE_WIDTH


def apply_optics(left: np.ndarray, right: np.ndarray, fx: CameraEffects, frame_size: tuple[int, int],
                 origin: tuple[int, int] = (0, 0)) -> tuple[np.ndarray, np.ndarray]:
    """Both views' linear radiance through the drawn lenses: blur, vignetting, the calibration residual."""
    s = blur_scale(frame_size)
    gain = None if fx.vignetting <= 0 else vignette_gain(left.shape[:2], fx.vignetting, frame_size, origin)[..., None]
    out = []
    for image, sigma in ((left, fx.defocus_left_px), (right, fx.defocus_right_px)):
        image = motion_blur(defocus(image, sigma * s), fx.motion_px * s, fx.motion_angle_deg)
        out.append(image if gain is None else image * gain)
    return out[0], calibration_residual(out[1], fx.row_offset_px, fx.rotation_deg, frame_size, origin)


# -------------------------------------------------------------------------------------- capture
def expose(left: np.ndarray, sensor: SensorModel, fx: CameraEffects, face_box=None) -> Exposure:
    """Auto exposure of the left view's radiance (after :func:`apply_optics`), weighing the face as drawn.

    ``face_box`` is the head's ``(x0, y0, x1, y1)`` in ``left``'s pixels.
    """
    return auto_expose(radiance_to_luminance_units(left), sensor, face_box=face_box,
                       face_weight=fx.face_weight, bias_ev=fx.exposure_bias_ev)


def jpeg(image: np.ndarray, quality: int | None, origin: tuple[int, int] = (0, 0)) -> np.ndarray:
    """``image`` (uint8 RGB) through JPEG at ``quality``, its blocks on the full frame's grid.

    An image whose top-left is ``origin`` of the frame is padded (edge pixels repeated) to
    the block boundary before it, so that a window is compressed in the full frame's blocks.
    """
    import cv2

    if quality is None:
        return image
    pad_y, pad_x = origin[1] % JPEG_BLOCK, origin[0] % JPEG_BLOCK
    bgr = np.ascontiguousarray(image[..., ::-1])
    if pad_x or pad_y:
        bgr = cv2.copyMakeBorder(bgr, pad_y, 0, pad_x, 0, cv2.BORDER_REPLICATE)
    ok, data = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover - OpenCV always encodes uint8 RGB
        raise RuntimeError("JPEG encoding failed")
    out = cv2.imdecode(data, cv2.IMREAD_COLOR)[pad_y:, pad_x:]
    return np.ascontiguousarray(out[..., ::-1])


def capture_real(left: np.ndarray, right: np.ndarray, fx: CameraEffects, sensor: SensorModel,
                 rng: np.random.Generator, frame_size: tuple[int, int], origin: tuple[int, int] = (0, 0),
                 face_box=None, exposure: Exposure | None = None):
    """Both views through the drawn camera; returns (left_u8, right_u8, Exposure) as ``capture_pair`` does.

    Parameters
    ----------
    left, right : (H, W, 3) float32
        Rendered linear radiance of the two views (a window of the frame at ``origin``).
    fx : CameraEffects
    sensor : SensorModel
    rng : numpy Generator
        Source of the sensor noise.
    frame_size : (width, height)
        The full frame's size.
    origin : (x0, y0)
        The images' top-left in the full frame.
    face_box : (x0, y0, x1, y1) or None
        The head's box in the images' pixels, for the metering.
    exposure : Exposure or None
        The exposure to use instead of metering the images (a window's, metered on its full frame
        by :func:`expose` after :func:`vignette`).
    """
    left, right = apply_optics(left, right, fx, frame_size, origin)
    if exposure is None:
        exposure = expose(left, sensor, fx, face_box)
    cast = dataclasses.replace(exposure, wb_gains=tuple(float(g) for g in np.asarray(exposure.wb_gains)
                                                        * cast_gains(fx.warmth, fx.tint)))
    lut = response_lut(fx.gamma, fx.contrast)
    views = [jpeg(capture(image, cast, sensor, rng, lut=lut), fx.jpeg_quality, origin) for image in (left, right)]
    return views[0], views[1], exposure


# -------------------------------------------------------------------------------------- reference
def reference_table() -> str:
    """The Markdown table of the default ranges (docs/rendering.md holds it; a test keeps the two equal)."""
    rows = ["| Setting | Default range (`real`) | Allowed | Unit | What |", "|---|---|---|---|---|"]
    for f in dataclasses.fields(CameraModel):
        r = f.default
        text = "off" if r is None else f"{r[0]:g}:{r[1]:g}"
        lo, hi = f.metadata["limits"]
        rows.append(f"| `{f.name}` | {text} | {lo:g}:{hi:g} | {f.metadata['unit']} | {f.metadata['what']} |")
    return "\n".join(rows)
