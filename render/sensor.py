"""Camera sensor model: from rendered radiance to the 8-bit images a real stereo camera gives.

Rendered pixels are linear RGB radiance in Mitsuba's units (emitters in W/(sr nm)
scale, scene in metres). The model converts them to luminance units (cd/m^2),
integrates photo-electrons over an exposure time chosen by auto exposure,
adds shot and read noise, applies analog gain, white balance, an sRGB tone
curve and 8-bit quantisation. Auto exposure first lengthens the exposure up to
``max_exposure_s`` (the frame time), then raises the gain up to ``max_gain``;
past that the image gets darker. So a 35-lux frame is noisier (fewer
electrons, more gain) and darker than a 230-lux one, not a scaled copy.

Both cameras of the pair share one exposure and gain (a synchronised rig) and
draw independent noise. What real cameras add to this ideal one (colour casts,
other response curves, vignetting, blur, JPEG, a calibration's residual,
face-weighted metering) is :mod:`stereohead.render.camera_effects`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass

import numpy as np

#: mitsuba.MI_CIE_Y_NORMALIZATION (1 / integral of ybar over Mitsuba's CIE tables), copied so that
#: this module needs no Mitsuba variant; tests check it against Mitsuba's value.
CIE_Y_NORMALIZATION = 0.009367658735689113
#: Linear sRGB / Rec.709 luminance weights.
LUMA = np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)
#: Auto exposure ignores luminance above this multiple of the frame's median (lamps, windows in view).
METER_CLIP = 8.0


@dataclass(frozen=True)
class SensorModel:
    """Parameters of the simulated camera (defaults: a 2004-era CMOS stereo head, f/2 lens).

    The default sensitivity is that of a MEGA-D-like pixel binned to 320x240 (4x4 pixels of
    5.2 um, QE ~0.4, f/2): 1 cd/m^2 of scene luminance is ~0.2 lux on the sensor, ~2e4
    electrons per second. Indoors at 230 lux at the face (scene mean ~3 cd/m^2) auto exposure
    then runs at 1/30 s with a gain of about 2; at 35 lux it runs out of gain (8x) and the
    frame comes out darker and noisier.

    Parameters
    ----------
    electrons_per_nit_second : float
        Photo-electrons per pixel per (cd/m^2 * s) of scene luminance.
    full_well : float
        Electrons at which a pixel saturates (digital value 1.0 at gain 1).
    read_noise : float
        Read noise, electrons rms.
    target_level : float
        Auto exposure aims the mean linear signal of the frame at this fraction of full scale.
    max_exposure_s, min_exposure_s : float
        Exposure time limits (max = frame time at 30 fps).
    max_gain : float
        Largest analog gain auto exposure may use.
    white_balance : {"gray-world", "none"}
        Per-channel gains that make the frame's mean neutral (clipped to [0.5, 2]), as a camera's auto white balance.
    """

    electrons_per_nit_second: float = 20000.0
    full_well: float = 20000.0
    read_noise: float = 8.0
    target_level: float = 0.18
    max_exposure_s: float = 1.0 / 30.0
    min_exposure_s: float = 1.0e-4
    max_gain: float = 8.0
    white_balance: str = "gray-world"

    def __post_init__(self) -> None:
        if self.white_balance not in ("gray-world", "none"):
            raise ValueError(f"white_balance must be 'gray-world' or 'none', not {self.white_balance!r}")
        for name in ("electrons_per_nit_second", "full_well", "target_level", "max_exposure_s", "min_exposure_s",
                     "max_gain"):
            if not getattr(self, name) > 0:
                raise ValueError(f"sensor parameter {name} must be positive, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        """The parameters as a plain dict, field name to value."""
        return asdict(self)


@dataclass(frozen=True)
class Exposure:
    """What auto exposure chose for a frame."""

    exposure_s: float
    gain: float
    mean_luminance: float  # cd/m^2, metered
    wb_gains: tuple[float, float, float]


def radiance_to_luminance_units(rgb: np.ndarray) -> np.ndarray:
    """Scale Mitsuba RGB radiance so that its luma is luminance in cd/m^2."""
    return rgb * np.float32(683.0 / CIE_Y_NORMALIZATION)


def auto_expose(left_nits: np.ndarray, model: SensorModel, face_box=None, face_weight: float = 0.0,
                bias_ev: float = 0.0) -> Exposure:
    """Choose exposure time, gain and white balance from the left image (luminance units).

    Metering is centre-weighted (the middle half of the frame counts double), as most cameras
    do, on luminance clipped at ``METER_CLIP`` times the frame's median.

    Parameters
    ----------
    left_nits : (H, W, 3) float
        The left view in luminance units (:func:`radiance_to_luminance_units`).
    model : SensorModel
    face_box : (x0, y0, x1, y1) or None
        The head's box in the image's pixels (exclusive ends; it may reach beyond the image).
    face_weight : float
        Share of the meter given to the mean of the head's box, as face-priority exposure
        does, so that a lamp or window in view does not leave the face dark or blown out.
        0 (and no box): the whole frame, as before.
    bias_ev : float
        Stops of exposure above (> 0) or below what the meter asks for.
    """
    h, w = left_nits.shape[:2]
    luma = left_nits @ LUMA
    # A lamp in view is thousands of times brighter than the room: clip what the meter sees at
    # a few times the median so that a few such pixels do not stop the whole frame down.
    reference = float(np.median(luma))
    if reference <= 1e-3 * float(luma.mean()):
        # Half the frame unlit (a ceiling that direct-light renders leave black, seen from a low
        # camera): the median says nothing; the brighter quarter's threshold does.
        reference = float(np.percentile(luma, 75))
    luma = np.minimum(luma, METER_CLIP * reference + 1e-12)
    weights = np.ones((h, w), dtype=np.float32)
    weights[h // 4: 3 * h // 4, w // 4: 3 * w // 4] = 2.0
    mean_lum = float(max((luma * weights).sum() / weights.sum(), 1e-6))
    face = _box_mean(luma, face_box) if face_weight > 0 else None
    if face is not None:
        mean_lum = float(max((1.0 - face_weight) * mean_lum + face_weight * face, 1e-6))
    needed = model.target_level * model.full_well / (model.electrons_per_nit_second * mean_lum)  # exposure * gain
    if bias_ev:
        needed *= 2.0 ** bias_ev
    exposure = float(np.clip(needed, model.min_exposure_s, model.max_exposure_s))
    gain = float(np.clip(needed / exposure, 1.0, model.max_gain))
    if model.white_balance == "gray-world":
        channel_means = left_nits.reshape(-1, 3).mean(0) + 1e-9
        wb = np.clip(channel_means @ LUMA / channel_means, 0.5, 2.0)
    else:
        wb = np.ones(3)
    return Exposure(exposure, gain, mean_lum, tuple(float(x) for x in wb))


def _box_mean(image: np.ndarray, box) -> float | None:
    """Mean of ``image`` inside ``box`` = (x0, y0, x1, y1), clipped to the image; None if nothing is left."""
    if box is None:
        return None
    h, w = image.shape[:2]
    x0, y0 = max(int(math.floor(box[0])), 0), max(int(math.floor(box[1])), 0)
    x1, y1 = min(int(math.ceil(box[2])), w), min(int(math.ceil(box[3])), h)
    if x1 <= x0 or y1 <= y0:
        return None
    return float(image[y0:y1, x0:x1].mean())


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """The sRGB transfer curve on values in [0, 1]."""
    linear = np.clip(linear, 0.0, 1.0)
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * np.power(linear, 1.0 / 2.4) - 0.055)


_NOISE_BANK_SIZE = 1 << 22


@functools.lru_cache(maxsize=1)
def _noise_bank() -> np.ndarray:
    bank = np.random.default_rng(0x5E4503).standard_normal(_NOISE_BANK_SIZE, dtype=np.float32)
    bank.flags.writeable = False
    return bank


def gaussian_noise(shape: tuple, rng: np.random.Generator) -> np.ndarray:
    """Standard normal noise of ``shape``: a window of a fixed bank of normal deviates at an offset drawn from ``rng``.

    Drawing 230,000 fresh normal deviates per image cost more than the rest of the
    sensor model; a random window of a 4-million-value bank is as good for image
    noise (windows of different frames overlap only by chance) and costs a copy.
    """
    count = int(np.prod(shape))
    if count > _NOISE_BANK_SIZE:
        return rng.standard_normal(shape, dtype=np.float32)
    start = int(rng.integers(0, _NOISE_BANK_SIZE - count + 1))
    return _noise_bank()[start:start + count].reshape(shape).copy()


#: Full scale of the 16-bit linear levels that the tone curve's lookup table is indexed by.
LUT_MAX = 65535
#: 8-bit sRGB code of each 16-bit linear level: the tone curve and quantisation in one lookup.
_SRGB_LUT = np.round(srgb_encode((np.arange(LUT_MAX + 1) + 0.5) / LUT_MAX) * 255.0).astype(np.uint8)


def capture(radiance: np.ndarray, exposure: Exposure, model: SensorModel,
            rng: np.random.Generator | None, lut: np.ndarray | None = None) -> np.ndarray:
    """One camera's 8-bit RGB image from its linear radiance image.

    Parameters
    ----------
    radiance : (H, W, 3) float32
        Rendered linear RGB radiance.
    exposure : Exposure
        From :func:`auto_expose` (shared by both cameras of a pair).
    model : SensorModel
    rng : numpy Generator or None
        Source of the noise; seed it from the sample index for determinism. None: no shot or
        read noise (what the renderer alone gives, for noise measurements).
    lut : (65536,) uint8 or None
        8-bit code of each 16-bit linear level (a camera's response curve,
        :func:`stereohead.render.camera_effects.response_lut`); None: sRGB.
    """
    scale = np.float32(683.0 / CIE_Y_NORMALIZATION * model.electrons_per_nit_second * exposure.exposure_s)
    electrons = np.maximum(radiance.astype(np.float32) * scale, 0.0)
    # Shot noise (Poisson, Gaussian approximation: electrons are plentiful except in black areas) and read noise.
    noisy = electrons
    if rng is not None:
        noise = gaussian_noise(electrons.shape, rng)
        noise *= np.sqrt(electrons + np.float32(model.read_noise ** 2))
        noisy += noise
    noisy *= np.asarray(exposure.wb_gains, dtype=np.float32) * np.float32(exposure.gain / model.full_well * LUT_MAX)
    np.clip(noisy, 0, LUT_MAX, out=noisy)
    return (_SRGB_LUT if lut is None else lut)[noisy.astype(np.uint16)]


def capture_pair(left: np.ndarray, right: np.ndarray, model: SensorModel, rng: np.random.Generator,
                 exposure: Exposure | None = None):
    """Auto-expose on the left view and capture both views; returns (left_u8, right_u8, Exposure).

    ``exposure``: the one to capture with instead (a window's, metered on its whole frame).
    """
    if exposure is None:
        exposure = auto_expose(radiance_to_luminance_units(left), model)
    return capture(left, exposure, model, rng), capture(right, exposure, model, rng), exposure
