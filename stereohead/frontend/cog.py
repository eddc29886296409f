"""The second paper's network-free yaw: centre of gravity of the confident disparity in the head.

Jun, Park and Lee threshold the disparity by its matching confidence; what stays
(eyes, nose, mouth: the textured parts of a face) forms the *morphological
feature* ``M`` (their eq. 1, :func:`stereohead.frontend.stereo.morphological_feature`).
As the head turns, that mass moves towards the side the face turns to. In a
window at the centre of the head region, sized by the region, its centre of
gravity ``C_gravity`` (eq. 2, every feature pixel weighted alike) gives the yaw
(eq. 3)::

    yaw = s * (C_gravity - C_head) / (E_head - C_head)

with ``C_head`` the head region's horizontal centre, ``E_head`` its (right) edge
and ``s`` a scale factor. Here yaw is the project's pan (> 0: the nose turns to
image right, so the feature mass moves right). ``s``, the window and the
confidence threshold were chosen on renders of training identities
(``benchmarks/cog_scale.py``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["cog_yaw", "COG_SCALE_DEG", "COG_WINDOW", "COG_CONFIDENCE", "COG_MIN_PIXELS", "COG_LIMIT_DEG"]

#: ``s`` of eq. 3 in degrees: least-squares slope of pan on the normalised offset, 246
#: portrait renders of training identities 0-79 (``python benchmarks/cog_scale.py T --n 250
#: --windows 0.6,0.8,1.0 --thresholds 0.8,0.85,0.9``, T as in docs/benchmarks.md).
COG_SCALE_DEG = 255.5
#: Window at the head region's centre, as shares of its width and height (chosen with the
#: scale above: 0.8 of the height beat 0.6 and 1.0).
COG_WINDOW = (1.0, 0.8)
#: Matching confidence above which a pixel belongs to the feature. The detector's 0.5 keeps
#: nearly all of a rendered head (skin and hair carry texture), so the mass does not move
#: with the face; above 0.85 (the median on head pixels) it is the eyes, brows, nostrils
#: and lips, as in the paper's Fig. 2 (correlation with pan 0.61 against -0.2 at 0.5).
COG_CONFIDENCE = 0.85
#: Fewer feature pixels in the window than this: no estimate.
COG_MIN_PIXELS = 10
#: The answer is clipped to the pan range the networks cover.
COG_LIMIT_DEG = 90.0


def cog_yaw(feature: np.ndarray, box, *, head_mask: np.ndarray | None = None, scale_deg: float = COG_SCALE_DEG,
            window: tuple[float, float] = COG_WINDOW, min_pixels: int = COG_MIN_PIXELS,
            limit_deg: float = COG_LIMIT_DEG) -> float:
    """Pan (yaw) in degrees from the centre of gravity of the morphological feature in the head.

    Parameters
    ----------
    feature : (H, W) bool
        The morphological feature (confident, valid disparity).
    box : (4,) ints
        Head region ``x0, y0, x1, y1`` (exclusive ends) in the image.
    head_mask : (H, W) bool, optional
        Head pixels as the detector found them; feature pixels outside are ignored.
    scale_deg : float
        ``s`` of eq. 3.
    window : (float, float)
        Window width and height as shares of the head region's, centred on it.
    min_pixels : int
        Fewest feature pixels in the window for an estimate.
    limit_deg : float
        The answer is clipped to +-``limit_deg``.

    Returns
    -------
    float
        Pan in degrees, NaN when the window holds fewer than ``min_pixels`` feature pixels.
    """
    feature = np.asarray(feature, dtype=bool)
    if feature.ndim != 2:
        raise ValueError(f"feature must be a 2-D mask, got shape {feature.shape}")
    x0, y0, x1, y1 = (int(v) for v in box)
    if not (0 <= x0 < x1 <= feature.shape[1] and 0 <= y0 < y1 <= feature.shape[0]):
        raise ValueError(f"head box {x0, y0, x1, y1} is empty or outside the "
                         f"{feature.shape[1]}x{feature.shape[0]} image")
    if not (0 < window[0] <= 1 and 0 < window[1] <= 1):
        raise ValueError(f"window shares must lie in (0, 1], got {window}")
    if head_mask is not None:
        feature = feature & np.asarray(head_mask, dtype=bool)
    # Pixel centres at integer coordinates: the region's columns x0 .. x1-1.
    c_head = (x0 + x1 - 1) / 2.0
    half_width = (x1 - x0) / 2.0          # E_head - C_head
    cy = (y0 + y1 - 1) / 2.0
    wx, wy = window[0] * (x1 - x0) / 2.0, window[1] * (y1 - y0) / 2.0
    cols = slice(max(0, math.ceil(c_head - wx)), min(feature.shape[1], math.floor(c_head + wx) + 1))
    rows = slice(max(0, math.ceil(cy - wy)), min(feature.shape[0], math.floor(cy + wy) + 1))
    _, xs = np.nonzero(feature[rows, cols])
    if len(xs) < min_pixels:
        return math.nan
    c_gravity = cols.start + float(np.mean(xs))
    return float(np.clip(scale_deg * (c_gravity - c_head) / half_width, -limit_deg, limit_deg))
