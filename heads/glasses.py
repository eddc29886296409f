"""Spectacle frames: two rims, a bridge and two temples, swept as round tubes.

The topology is fixed (same tube segment counts for every identity); the path of
each tube is fitted to the identity's face: rims centred on the eyes in a plane
just in front of the face (clear of brows, nose and cheeks, with a slight
pantoscopic tilt), the bridge over the nose, the temples back to the ears,
outside the side of the head. There are no lenses (refractive glass would need
its own BSDF; a frame alone already occludes and adds thin, high-contrast edges).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


@dataclass(frozen=True)
class GlassesResolution:
    """Segment counts of the frame tubes."""

    rim: int  # segments around each rim loop
    bridge: int  # segments along the bridge
    temple: int  # segments along each temple
    sides: int  # sides of the tube cross-section


def _tube_faces(n_along: int, sides: int, closed: bool, offset: int) -> np.ndarray:
    # Rings of (sides + 1) vertices (seam duplicated for the UV wrap).
    s1 = sides + 1
    idx = offset + np.arange(n_along * s1).reshape(n_along, s1)
    if closed:
        idx = np.vstack([idx, idx[:1]])
    a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
    return np.concatenate([np.stack([a, d, c], -1).reshape(-1, 3), np.stack([a, b, d], -1).reshape(-1, 3)])


def _pieces(res: GlassesResolution) -> list[tuple[int, bool]]:
    # (rings, closed) of: left rim, right rim, bridge, left temple, right temple.
    return [(res.rim, True), (res.rim, True), (res.bridge + 1, False), (res.temple + 1, False), (res.temple + 1, False)]


@lru_cache(maxsize=8)
def glasses_topology(res: GlassesResolution) -> tuple[np.ndarray, np.ndarray]:
    """Faces (M, 3) int32 and UVs (N, 2) float32 of the frame (u along, v around each tube)."""
    faces, uvs, offset = [], [], 0
    for rings, closed in _pieces(res):
        faces.append(_tube_faces(rings, res.sides, closed, offset))
        u = np.arange(rings) / max(rings - 1, 1)
        v = np.arange(res.sides + 1) / res.sides
        uvs.append(np.stack(np.meshgrid(u, v, indexing="ij"), -1).reshape(-1, 2))
        offset += rings * (res.sides + 1)
    return np.concatenate(faces).astype(np.int32), np.concatenate(uvs).astype(np.float32)


def _sweep(path: np.ndarray, radius: np.ndarray, sides: int, closed: bool) -> np.ndarray:
    """Rings of a tube of varying ``radius`` around a polyline (rotation-minimising frames)."""
    if closed:
        tangent = np.roll(path, -1, 0) - np.roll(path, 1, 0)
    else:
        tangent = np.gradient(path, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tangent[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    n = np.cross(tangent[0], ref)
    n /= np.linalg.norm(n)
    normals = [n]
    for k in range(1, len(path)):  # parallel transport of the frame along the path
        n = n - tangent[k] * (n @ tangent[k])
        n /= max(np.linalg.norm(n), 1e-12)
        normals.append(n)
    normals = np.asarray(normals)
    binormals = np.cross(tangent, normals)
    a = np.linspace(0.0, 2 * np.pi, sides + 1)
    ring = np.cos(a)[None, :, None] * normals[:, None, :] + np.sin(a)[None, :, None] * binormals[:, None, :]
    return (path[:, None, :] + np.asarray(radius)[:, None, None] * ring).reshape(-1, 3)


def _rim_loop(n: int, centre: np.ndarray, half_w: float, half_h: float, z_of_y) -> np.ndarray:
    # Superellipse (exponent 3): the rounded-rectangle look of most frames.
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    c, s = np.cos(t), np.sin(t)
    x = centre[0] + half_w * np.sign(c) * np.abs(c) ** (2 / 3)
    y = centre[1] + half_h * np.sign(s) * np.abs(s) ** (2 / 3)
    return np.column_stack([x, y, z_of_y(y)])


def glasses_vertices(
    res: GlassesResolution,
    landmarks: dict,
    eye_radius: float,
    head_points: np.ndarray,
    frame: tuple,
) -> np.ndarray:
    """Vertex positions of the frame for one identity (head frame, metres).

    Parameters
    ----------
    res : GlassesResolution
    landmarks : dict
        Needs the eye centres and corners, ``nose_bridge`` and the ears.
    eye_radius : float
        Eyeball radius (the rims stay a vertex distance in front of the corneas).
    head_points : (N, 3) array
        Skin vertices moving with the head (the frame is kept clear of them).
    frame : (width_scale, height_scale, tube_radius)
    """
    ws, hs, r_tube = float(frame[0]), float(frame[1]), float(frame[2])
    le, re = landmarks["left_eye_centre"], landmarks["right_eye_centre"]
    eye_w = 0.5 * (abs(landmarks["left_eye_outer"][0] - landmarks["left_eye_inner"][0])
                   + abs(landmarks["right_eye_outer"][0] - landmarks["right_eye_inner"][0]))
    # Lens centres a little outside the pupils (frame PD > pupil distance, as worn),
    # lenses sized from the eye width, leaving at least a 16 mm bridge.
    cl = le[0] + 0.003
    cr = re[0] - 0.003
    half_w = float(np.clip((0.6 * eye_w + 0.006) * ws, 0.016, min(cl, -cr) - 0.008))
    half_h = float(np.clip(0.016 * hs, 0.011, 0.022))
    yc = 0.5 * (le[1] + re[1]) + 0.003
    tilt = np.tan(np.radians(8.0))  # pantoscopic tilt: lower rim nearer the face

    # Lens plane: a vertex distance (12 mm) in front of the corneas, and in front of
    # every skin point inside the rim footprints (brows, cheeks, nose sides).
    z_plane = min(le[2], re[2]) - eye_radius - 0.012
    for cx in (cl, cr):
        # The nose is left out: frames rest on it (bridge and pads), the rims pass beside it.
        inside = (np.abs(head_points[:, 0] - cx) < half_w + 2 * r_tube) & (
            np.abs(head_points[:, 1] - yc) < half_h + 2 * r_tube) & (np.abs(head_points[:, 0]) > 0.014)
        if inside.any():
            pts = head_points[inside]
            z_plane = min(z_plane, float(np.min(pts[:, 2] - (pts[:, 1] - yc) * tilt)) - r_tube - 0.003)

    def z_of_y(y: np.ndarray) -> np.ndarray:
        return z_plane + (np.asarray(y) - yc) * tilt

    rims = [_rim_loop(res.rim, np.array([cx, yc]), half_w, half_h, z_of_y) for cx in (cl, cr)]
    radius_rim = np.full(res.rim, r_tube)

    # Bridge: from the inner top of the left rim over the nose to the right rim.
    x_left, x_right = cl - half_w, cr + half_w  # inner rim edges
    yb = yc - 0.45 * half_h
    t = np.linspace(-1.0, 1.0, res.bridge + 1)
    nb = landmarks["nose_bridge"]
    zb = min(z_of_y(yb), nb[2] - r_tube - 0.004)
    arch = 1.0 - t**2  # 1 over the nose, 0 at the rims
    bridge = np.column_stack([
        x_left + (x_right - x_left) * 0.5 * (t + 1), yb - 0.003 * arch, z_of_y(yb) + (zb - z_of_y(yb)) * arch])

    # Temples: from the outer end of each rim straight back to the ear, kept outside
    # the head side, then bent down behind the ear.
    temples = []
    yt = yc - 0.35 * half_h
    for side, cx in ((1.0, cl), (-1.0, cr)):
        ear = landmarks["left_ear" if side > 0 else "right_ear"]
        x0 = cx + side * half_w
        z0 = z_of_y(yt)
        z1 = ear[2] + 0.012
        n = res.temple + 1
        n_back = max(2, n // 5)  # last ~20%: the bend behind the ear
        zs = np.linspace(z0, z1, n - n_back)
        ys = np.full_like(zs, yt) + np.linspace(0.0, 1.0, len(zs)) * (ear[1] - 0.028 - yt)
        xs = np.empty_like(zs)
        for k, (y, z) in enumerate(zip(ys, zs)):
            band = (np.abs(head_points[:, 1] - y) < 0.012) & (np.abs(head_points[:, 2] - z) < 0.01) & (
                side * head_points[:, 0] > 0)
            env = np.max(side * head_points[band, 0]) if band.any() else side * x0
            xs[k] = side * max(side * x0 if k == 0 else 0.0, env + r_tube + 0.002)
        xs = np.maximum.accumulate(xs * side) * side  # temples splay out, never back in
        ang = np.linspace(0.0, 1.0, n_back + 1)[1:] * np.radians(60)
        tail = np.column_stack([
            np.full(n_back, xs[-1]), ys[-1] + 0.03 * np.sin(ang), zs[-1] + 0.03 * (1 - np.cos(ang)) + 0.008 * ang])
        temples.append(np.vstack([np.column_stack([xs, ys, zs]), tail]))

    def taper(n: int) -> np.ndarray:  # temple ends thin out (closed, rounded look)
        return np.concatenate([np.full(n - 1, r_tube), [0.3 * r_tube]])

    parts = [
        _sweep(rims[0], radius_rim, res.sides, True),
        _sweep(rims[1], radius_rim, res.sides, True),
        _sweep(bridge, np.full(len(bridge), 0.8 * r_tube), res.sides, False),
        _sweep(temples[0], taper(len(temples[0])), res.sides, False),
        _sweep(temples[1], taper(len(temples[1])), res.sides, False),
    ]
    return np.concatenate(parts).astype(np.float32)
