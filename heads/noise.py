"""Procedural noise for albedo textures.

Two kinds:

* :func:`value_noise3` / :func:`fbm3` evaluate smooth lattice noise at 3D points
  (metres). Skin and shirt textures are baked by evaluating them at the surface
  point behind every texel, so features have the same physical size (mm) whatever
  the UV layout stretches.
* :func:`field2` makes anisotropic Gaussian-filtered white noise on a regular 2D
  grid, for parts whose UVs we generate ourselves (hair strands, iris fibres).

All functions are deterministic given their ``seed``; all return unit-ish
variance fields so callers state contrast as an explicit amplitude.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

_TABLE_BITS = 16


def _lattice_values(seed: int) -> np.ndarray:
    # Uniform values in [-1, 1] (std ~0.58) indexed by a hash of the lattice corner.
    return np.random.default_rng([int(seed) & 0xFFFFFFFF, 0x7A1E]).uniform(-1.0, 1.0, 1 << _TABLE_BITS)


def _hash3(ix: np.ndarray, iy: np.ndarray, iz: np.ndarray) -> np.ndarray:
    # Large-prime spatial hash (Teschner et al. 2003), folded into the table size.
    h = (ix * 73856093) ^ (iy * 19349663) ^ (iz * 83492791)
    return (h ^ (h >> 16)) & ((1 << _TABLE_BITS) - 1)


def value_noise3(points: np.ndarray, cell: float, seed: int, rotate: bool = True) -> np.ndarray:
    """Smooth value noise at 3D points.

    Parameters
    ----------
    points : (N, 3) array
        Positions in metres.
    cell : float
        Lattice spacing in metres (the feature size).
    seed : int
    rotate : bool
        Randomly rotate the lattice (default). Anisotropic callers that pre-scale
        the axes (:func:`aniso_noise3`) turn it off to keep their axes.

    Returns
    -------
    (N,) float32
        Values with zero mean and standard deviation of roughly 0.4.
    """
    table = _lattice_values(seed)
    # A per-seed rotation and offset keeps lattice axes from lining up between
    # octaves and with the mesh (axis-aligned streaks would bias stereo matching).
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, 0xB0B])
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    p = np.asarray(points, dtype=np.float64)
    p = (p @ q if rotate else p) / cell + rng.uniform(0, 1000, 3)
    i0 = np.floor(p).astype(np.int64)
    f = p - i0
    f = f * f * f * (f * (f * 6 - 15) + 10)  # quintic fade: C2-smooth, no grid creases
    out = np.zeros(len(p), dtype=np.float64)
    for dx in (0, 1):
        wx = f[:, 0] if dx else 1 - f[:, 0]
        for dy in (0, 1):
            wy = f[:, 1] if dy else 1 - f[:, 1]
            for dz in (0, 1):
                wz = f[:, 2] if dz else 1 - f[:, 2]
                out += wx * wy * wz * table[_hash3(i0[:, 0] + dx, i0[:, 1] + dy, i0[:, 2] + dz)]
    return out.astype(np.float32)


def aniso_noise3(points: np.ndarray, cells: tuple, seed: int) -> np.ndarray:
    """Value noise with a different feature size along x, y and z (metres each).

    Used for hair-like streaks painted on the skin (eyebrows, stubble), which
    run along a known head-frame direction.
    """
    return value_noise3(np.asarray(points, dtype=np.float64) / np.asarray(cells, dtype=np.float64), 1.0, seed,
                        rotate=False)


def fbm3(points: np.ndarray, cell: float, octaves: int, seed: int, gain: float = 0.6) -> np.ndarray:
    """Fractal sum of :func:`value_noise3` octaves, normalised to unit standard deviation.

    Parameters
    ----------
    points : (N, 3) array
        Positions in metres.
    cell : float
        Largest feature size (metres); each further octave halves it.
    octaves : int
    seed : int
    gain : float
        Amplitude ratio between successive octaves.
    """
    total = np.zeros(len(points), dtype=np.float32)
    amp, norm = 1.0, 0.0
    for k in range(octaves):
        total += amp * value_noise3(points, cell / 2**k, seed * 131 + k)
        norm += amp * amp
        amp *= gain
    return total / (0.40 * np.sqrt(norm))


def field2(shape: tuple, sigma: tuple, rng: np.random.Generator, wrap_cols: bool = True) -> np.ndarray:
    """Gaussian-filtered white noise on a grid, normalised to zero mean and unit std.

    Parameters
    ----------
    shape : (rows, cols)
    sigma : (sigma_rows, sigma_cols)
        Filter widths in texels; unequal widths give streaks (hair, iris fibres).
    rng : numpy Generator
    wrap_cols : bool
        Wrap around the columns (textures whose u coordinate is periodic).
    """
    white = rng.standard_normal(shape).astype(np.float32)
    mode = ("nearest", "wrap" if wrap_cols else "nearest")
    f = ndimage.gaussian_filter(white, sigma, mode=mode, truncate=3.0)
    f -= f.mean()
    return f / max(float(f.std()), 1e-12)
