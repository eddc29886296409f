"""Eyeballs: UV spheres fitted to MakeHuman's eye helpers, iris and pupil facing forward.

Each eyeball is a latitude-longitude sphere whose pole points along the gaze
(-z, straight ahead in the head frame). Its texture is laid out in polar
coordinates around the gaze: u = azimuth around the gaze axis, v = 1 - polar
angle / pi, so the top image rows are the pupil, then the iris, the limbus and
the sclera further down.
"""

from __future__ import annotations

import numpy as np

from stereohead.heads import noise

#: Angular radius (degrees) of the pupil and iris on MakeHuman's 15 mm-radius
#: eyeball (an 11.8 mm iris subtends about 23 degrees from its centre).
PUPIL_DEG = 8.0
IRIS_DEG = 23.0


def sphere_topology(n_lat: int, n_lon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Faces, UVs and unit directions of a UV sphere with its pole on -z.

    Parameters
    ----------
    n_lat : int
        Rings from the front pole to the back pole (inclusive of both).
    n_lon : int
        Segments around the gaze axis (one extra seam column is added).

    Returns
    -------
    faces : (M, 3) int32
    uv : (N, 2) float32
    dirs : (N, 3) float64
        Unit vectors from the eye centre, head frame.
    """
    theta = np.linspace(0.0, np.pi, n_lat)  # polar angle from the gaze direction
    phi = np.linspace(0.0, 2 * np.pi, n_lon + 1)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    # Gaze = -z; azimuth measured from +x towards -y (image up) so the texture is not mirrored.
    dirs = np.stack([np.sin(th) * np.cos(ph), -np.sin(th) * np.sin(ph), -np.cos(th)], axis=-1).reshape(-1, 3)
    uv = np.stack([ph / (2 * np.pi), 1.0 - th / np.pi], axis=-1).reshape(-1, 2)
    idx = np.arange(n_lat * (n_lon + 1)).reshape(n_lat, n_lon + 1)
    a, b = idx[:-1, :-1], idx[:-1, 1:]
    c, d = idx[1:, :-1], idx[1:, 1:]
    # Winding chosen so normals point outwards (checked in the tests).
    faces = np.concatenate([np.stack([a, d, b], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return faces.astype(np.int32), uv.astype(np.float32), dirs


def fit_sphere(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of MakeHuman's eye helper (a sphere sampled by vertices)."""
    c = points.mean(axis=0)
    return c, float(np.linalg.norm(points - c, axis=1).mean())


def eye_albedo(shape: tuple, iris_rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Linear-RGB eyeball texture in the polar layout of :func:`sphere_topology`.

    Parameters
    ----------
    shape : (H, W)
        Rows span polar angle 0..180 degrees, columns the azimuth.
    iris_rgb : (3,) array
        Mean iris colour.
    rng : numpy Generator

    Returns
    -------
    (H, W, 3) float32 in [0, 1]
    """
    h, w = shape
    theta = (np.arange(h) + 0.5) / h * 180.0
    t = theta[:, None] * np.ones((1, w))
    # Iris: radial fibres = streaks along theta (rows), thin across azimuth (columns).
    fibres = noise.field2((h, w), (max(1.0, h / 40), 0.6), rng)
    crypts = noise.field2((h, w), (max(1.0, h / 90), max(1.0, w / 60)), rng)
    ring = np.exp(-(((t - 0.55 * IRIS_DEG) / (0.12 * IRIS_DEG)) ** 2))  # collarette, lighter
    iris = np.asarray(iris_rgb)[None, None, :] * np.exp(0.35 * fibres + 0.25 * crypts + 0.35 * ring)[..., None]
    limbus = np.exp(-(((t - IRIS_DEG) / 2.0) ** 2))[..., None]
    iris = iris * (1.0 - 0.6 * limbus)
    # Sclera: off-white, faint vessels, greyer towards the back (never seen anyway).
    vessels = np.clip(noise.field2((h, w), (max(1.0, h / 30), max(1.0, w / 120)), rng), 0, None)
    sclera = np.array([0.62, 0.56, 0.52])[None, None, :] * (1.0 - 0.05 * vessels[..., None] * np.array([0.0, 1.0, 1.0]))
    sclera = sclera * (1.0 - 0.1 * np.clip((t - 60.0) / 60.0, 0, 1))[..., None]
    pupil = np.array([0.008, 0.008, 0.008])
    a_iris = _step(t, IRIS_DEG + 1.0, IRIS_DEG - 1.0)[..., None]
    a_pupil = _step(t, PUPIL_DEG + 0.7, PUPIL_DEG - 0.7)[..., None]
    out = sclera * (1 - a_iris) + iris * a_iris
    out = out * (1 - a_pupil) + pupil * a_pupil
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def _step(x: np.ndarray, outer: float, inner: float) -> np.ndarray:
    # 1 inside `inner`, 0 beyond `outer`, smooth in between (anti-aliased edge).
    s = np.clip((outer - x) / (outer - inner), 0.0, 1.0)
    return s * s * (3 - 2 * s)
