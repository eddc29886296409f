"""Procedural albedo textures for the room: a small fixed set, as numpy arrays.

Every texture is a tileable ``(size, size, 3)`` float32 array of *linear* RGB
albedo in [0.02, 0.9], built from multi-scale (1/f) noise so that background
surfaces carry texture at every scale the cameras resolve (stereo matching needs
it, and a flat background would be an unrealistic shortcut for the networks).

Texture coordinates (see :mod:`stereohead.scenes.room`): ``uv = (0, 0)`` is the
array's first row and column (``tex[0, 0]``, as Mitsuba's ``bitmap`` looks it
up), ``u`` runs along columns, ``v`` along rows; the textures tile (wrap) in both
directions, so ``uv`` outside [0, 1] repeats them.
"""

from __future__ import annotations

import numpy as np

#: The fixed material set; :func:`room_textures` returns exactly these keys.
MATERIALS = (
    "plaster", "paint", "wood_floor", "carpet", "fabric", "wood", "dark_wood",
    "books", "cardboard", "picture", "door", "frame", "glass",
)

#: Side length in pixels of every texture.
TEXTURE_SIZE = 256

_TAG_TEXTURES = 0x7E47


def _fbm(rng: np.random.Generator, size: int, beta: float = 1.8, stretch: tuple[float, float] = (1.0, 1.0),
         fmin: float = 1.0) -> np.ndarray:
    """Tileable fractal noise, zero mean and unit standard deviation.

    White noise filtered with a 1/f**(beta/2) amplitude spectrum in the Fourier
    domain (so it wraps around exactly). ``stretch = (sv, su)`` multiplies the
    row (v) and column (u) frequencies: a large ``su`` suppresses variation
    along u, so features become elongated along u (wood grain). Frequencies
    below ``fmin`` cycles per tile are dropped (to build fine-scale-only noise).
    """
    fv = np.fft.fftfreq(size)[:, None] * size * stretch[0]
    fu = np.fft.fftfreq(size)[None, :] * size * stretch[1]
    f = np.sqrt(fv ** 2 + fu ** 2)
    amp = np.where(f >= fmin, np.maximum(f, 1e-9) ** (-beta / 2.0), 0.0)
    noise = np.fft.ifft2(np.fft.fft2(rng.standard_normal((size, size))) * amp).real
    noise -= noise.mean()
    return noise / (noise.std() + 1e-12)


def _shade(base: tuple[float, float, float], field: np.ndarray, contrast: float) -> np.ndarray:
    """Colour ``base`` (linear RGB) modulated multiplicatively by ``exp(contrast * field)``."""
    return np.asarray(base, dtype=np.float64)[None, None, :] * np.exp(contrast * field)[..., None]


def _plaster(rng, n):
    return _shade((0.72, 0.70, 0.66), 0.6 * _fbm(rng, n, 2.2) + 0.4 * _fbm(rng, n, 0.8, fmin=16), 0.10)


def _paint(rng, n):
    # Near-neutral white: rooms get their colour from the per-mesh tint.
    roller = _fbm(rng, n, 1.2, stretch=(0.3, 1.0), fmin=8)
    return _shade((0.78, 0.78, 0.78), 0.7 * _fbm(rng, n, 2.0) + 0.3 * roller, 0.08)


def _wood_floor(rng, n):
    planks = 4                                         # plank rows per tile (along v)
    rows = np.arange(n)[:, None] * planks // n         # plank index per pixel row
    cols = np.arange(n)[None, :]
    offsets = rng.integers(0, n, planks)                # staggered butt joints
    seg = ((cols + offsets[rows]) % n) // (n // 2)      # two boards per row per tile
    board = rows * 2 + seg
    tone = rng.normal(0.0, 0.18, planks * 2)[board]
    grain = _fbm(rng, n, 2.0, stretch=(0.6, 8.0))
    img = _shade((0.32, 0.17, 0.075), tone + 0.25 * grain + 0.1 * _fbm(rng, n, 1.0, fmin=20), 1.0)
    seam_v = (np.arange(n) % (n // planks) < 2)[:, None]
    seam_u = ((cols + offsets[rows]) % (n // 2)) < 2
    return img * np.where(seam_v | seam_u, 0.45, 1.0)[..., None]


def _carpet(rng, n):
    base = np.array([(0.22, 0.20, 0.18), (0.10, 0.12, 0.17), (0.25, 0.10, 0.08)][rng.integers(0, 3)])
    return _shade(tuple(base), 0.7 * _fbm(rng, n, 0.3, fmin=32) + 0.5 * _fbm(rng, n, 2.0), 0.25)


def _fabric(rng, n):
    x = np.arange(n)
    weave = (np.sin(2 * np.pi * x / 4.0)[:, None] * np.sin(2 * np.pi * x / 4.0)[None, :])
    return _shade((0.12, 0.16, 0.28), 0.5 * weave + 0.6 * _fbm(rng, n, 1.8), 0.2)


def _wood(rng, n, base=(0.36, 0.20, 0.09)):
    grain = _fbm(rng, n, 2.2, stretch=(0.6, 8.0))
    rings = np.sin(12.0 * grain + 4.0 * _fbm(rng, n, 2.5))
    return _shade(base, 0.35 * grain + 0.15 * rings + 0.1 * _fbm(rng, n, 1.0, fmin=24), 0.6)


def _books(rng, n):
    # Two shelf rows of book spines (v = rows), dark shelf boards between them.
    img = np.zeros((n, n, 3))
    palette = np.array([(0.45, 0.05, 0.04), (0.05, 0.12, 0.35), (0.05, 0.22, 0.08), (0.55, 0.45, 0.20),
                        (0.08, 0.08, 0.08), (0.60, 0.55, 0.48), (0.35, 0.12, 0.25), (0.15, 0.30, 0.35)])
    row_h = n // 2
    board = max(4, n // 24)
    for r in range(2):
        u = 0
        while u < n:
            w = int(rng.integers(max(3, n // 64), max(6, n // 18)))
            top = int(rng.integers(0, row_h // 3))            # books of different heights
            colour = palette[rng.integers(0, len(palette))] * rng.uniform(0.6, 1.2)
            img[r * row_h + board + top:(r + 1) * row_h, u:u + w] = colour
            img[r * row_h + board + top:(r + 1) * row_h, u + w - 1:u + w] *= 0.5  # gap between spines
            u += w
        img[r * row_h:r * row_h + board] = (0.20, 0.11, 0.05)     # shelf board
    img[img.sum(-1) == 0] = (0.03, 0.025, 0.02)                    # dark space above the books
    return img * np.exp(0.08 * _fbm(rng, n, 1.5))[..., None]


def _cardboard(rng, n):
    img = _shade((0.42, 0.27, 0.14), 0.5 * _fbm(rng, n, 2.0) + 0.3 * _fbm(rng, n, 0.5, fmin=30), 0.12)
    tape = (np.abs(np.arange(n) - n // 2) < n // 20)[:, None]     # packing tape across the box
    return np.where(tape[..., None], img * 1.35, img)


def _picture(rng, n):
    # A colourful abstract print: a few smooth colour fields with sharp-ish borders.
    fields = np.stack([_fbm(rng, n, 3.5) for _ in range(3)], -1)
    colours = rng.uniform(0.03, 0.75, (3, 3))
    weights = np.exp(3.0 * fields)
    img = (weights / weights.sum(-1, keepdims=True)) @ colours
    border = np.zeros((n, n), bool)
    m = n // 16
    border[:m], border[-m:], border[:, :m], border[:, -m:] = True, True, True, True
    return np.where(border[..., None], 0.8, img)


def _door(rng, n):
    img = _wood(rng, n, base=(0.55, 0.50, 0.45))
    # Two recessed panels, outlined by darker grooves.
    grooves = np.zeros((n, n), bool)
    for v0, v1 in ((0.08, 0.45), (0.55, 0.92)):
        a, b = int(v0 * n), int(v1 * n)
        left, right = int(0.15 * n), int(0.85 * n)
        grooves[a:a + 2, left:right] = grooves[b - 2:b, left:right] = True
        grooves[a:b, left:left + 2] = grooves[a:b, right - 2:right] = True
    return img * np.where(grooves, 0.5, 1.0)[..., None]


def _frame(rng, n):
    return _shade((0.70, 0.70, 0.68), _fbm(rng, n, 1.5), 0.04)


def _glass(rng, n):
    # Window glass at night / overcast: dark blue-grey with faint reflections.
    return _shade((0.04, 0.05, 0.07), _fbm(rng, n, 3.0, stretch=(0.3, 1.0)), 0.3)


_BUILDERS = {
    "plaster": _plaster, "paint": _paint, "wood_floor": _wood_floor, "carpet": _carpet,
    "fabric": _fabric, "wood": _wood, "dark_wood": lambda rng, n: _wood(rng, n, base=(0.13, 0.07, 0.035)),
    "books": _books, "cardboard": _cardboard, "picture": _picture, "door": _door,
    "frame": _frame, "glass": _glass,
}


def room_textures(seed: int = 0, size: int = TEXTURE_SIZE) -> dict[str, np.ndarray]:
    """Procedural albedo textures for every material in :data:`MATERIALS`.

    Parameters
    ----------
    seed : int
        Texture variant; the same seed gives bit-identical textures.
    size : int
        Side length in pixels (default 256).

    Returns
    -------
    dict[str, ndarray]
        ``material -> (size, size, 3)`` float32 linear-RGB albedo in [0.02, 0.9].
    """
    if size < 32:
        raise ValueError(f"texture size {size} is too small (>= 32 px)")
    out = {}
    for k, name in enumerate(MATERIALS):
        # One independent stream per material so adding a material keeps the others.
        rng = np.random.default_rng([_TAG_TEXTURES, seed, k])
        out[name] = np.clip(_BUILDERS[name](rng, size), 0.02, 0.9).astype(np.float32)
    return out
