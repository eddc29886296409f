"""Hair as a closed, fixed-topology shell draped over the identity's scalp.

One topology serves every style. The shell is a grid of ``n_cols`` strands
radiating from the crown, each resampled to ``n_rows`` points by arc length:

* along each strand the hair first follows the scalp (at an offset that is the
  hair's thickness) down to the style's hairline, then, for styles that hang,
  falls vertically, draping clear of the face, ears and shoulders;
* an outer sheet and an inner sheet (thickness apart) joined at the strand tips
  make the shell closed, so one-sided BSDFs render it correctly;
* a ponytail tube is part of the same mesh; styles without one collapse it into a
  point hidden inside the neck (zero-area triangles), as the bald and buzz styles
  do with the whole shell (their hair is painted into the skin texture).

Strand geometry is described in spherical coordinates about the scalp centre
``c`` (head frame): polar angle ``theta`` from straight up (-y) and azimuth
``phi`` (0 = towards the face, +90 deg = the person's left, +x).

Texture layout: u = strand index / n_cols (across strands), v runs along the
strands from 1 at the crown to 0.2 at the tips; the ponytail uses v in 0..0.2.
Hair textures should therefore be streaked along image columns (rows vary slowly).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage

from stereohead.heads.template import smoothstep

#: Styles whose shell is collapsed (hair painted on the scalp instead).
PAINTED_STYLES = ("bald", "buzz")


@dataclass(frozen=True)
class HairResolution:
    """Grid sizes of the hair shell (fixed per detail level)."""

    n_cols: int
    n_rows: int
    tail_sides: int
    tail_rings: int


@dataclass(frozen=True)
class ScalpFrame:
    """Identity-specific reference points for the hair, head frame (metres).

    Attributes
    ----------
    centre : (3,)
        Scalp centre ``c``: between the ears, raised halfway to the crown.
    brow_y, eye_y, ear_y, ear_top_y, chin_y, nape_y : float
        Heights (y, down positive) of the features that bound hairlines and lengths.
    """

    centre: np.ndarray
    brow_y: float
    eye_y: float
    ear_y: float
    ear_top_y: float
    chin_y: float
    nape_y: float


def scalp_frame(landmarks: dict) -> ScalpFrame:
    """Hairline reference heights from an identity's landmarks (see :class:`ScalpFrame`)."""
    ear = 0.5 * (landmarks["left_ear"] + landmarks["right_ear"])
    crown = landmarks["crown"]
    eye_y = 0.5 * (landmarks["left_eye_centre"][1] + landmarks["right_eye_centre"][1])
    centre = np.array([0.0, 0.5 * (ear[1] + crown[1]), ear[2] - 0.005])
    return ScalpFrame(
        centre=centre,
        brow_y=float(eye_y - 0.018),
        eye_y=float(eye_y),
        ear_y=float(ear[1]),
        ear_top_y=float(ear[1] - 0.03),
        chin_y=float(landmarks["chin"][1]),
        nape_y=float(0.6 * ear[1] + 0.4 * landmarks["chin"][1] + 0.01),
    )


def to_spherical(points: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Polar angle from up (-y), azimuth (0 = face, +pi/2 = +x) and radius about ``centre``."""
    d = np.asarray(points) - centre
    r = np.linalg.norm(d, axis=1)
    theta = np.arccos(np.clip(-d[:, 1] / np.maximum(r, 1e-12), -1.0, 1.0))
    phi = np.arctan2(d[:, 0], -d[:, 2])
    return theta, phi, r


def _direction(theta: np.ndarray, phi: np.ndarray) -> np.ndarray:
    s = np.sin(theta)
    return np.stack([s * np.sin(phi), -np.cos(theta), -s * np.cos(phi)], axis=-1)


def hairline_y(phi: np.ndarray, frame: ScalpFrame, recession: float) -> np.ndarray:
    """Height (y) of the natural hairline at azimuth ``phi`` (radians).

    The hairline runs across the forehead about 5.5 cm above the brows, recedes
    at the temples (more with ``recession``), comes down in front of the ear
    (sideburn), passes above the ear, and drops to the nape at the back.
    """
    a = np.abs(np.degrees(np.angle(np.exp(1j * np.asarray(phi)))))  # |phi| in 0..180
    forehead = frame.brow_y - 0.055 - 0.01 * recession
    knots_deg = np.array([0.0, 40.0, 62.0, 78.0, 92.0, 125.0, 150.0, 180.0])
    knots_y = np.array([
        forehead,
        forehead - 0.004 - 0.03 * recession,  # temple corner
        frame.brow_y - 0.01,  # temple, coming down
        frame.ear_y,  # sideburn in front of the ear
        frame.ear_top_y - 0.004,  # over the ear
        frame.ear_y + 0.005,  # behind the ear
        frame.nape_y,
        frame.nape_y + 0.005,
    ])
    return np.interp(a, knots_deg, knots_y)


@dataclass(frozen=True)
class HairStyleParams:
    """Geometry knobs of one hair style for one identity (all lengths in metres)."""

    style: str
    top_thickness: float  # shell thickness on the crown
    side_thickness: float  # at the hairline / on the hanging part
    hang: bool  # falls below the hairline
    length_y: float  # how far below the chin the hanging hair ends (negative = above)
    fringe: bool
    ponytail: bool


def style_params(style: str, length: float, volume: float, fringe: bool) -> HairStyleParams:
    """Nominal geometry of each style, scaled by an identity's ``length`` and ``volume``."""
    v = float(volume)
    if style in ("bald", "buzz"):
        return HairStyleParams(style, 0.0, 0.0, False, 0.0, False, False)
    if style == "short":
        return HairStyleParams(style, 0.012 * v, 0.003, False, 0.0, False, False)
    if style == "ponytail":
        return HairStyleParams(style, 0.007 * v, 0.002, False, 0.0, False, True)
    if style == "medium":
        return HairStyleParams(style, 0.016 * v, 0.011 * v, True, (0.0 + 0.02 * (length - 1.0)), fringe, False)
    if style == "long":
        return HairStyleParams(style, 0.018 * v, 0.013 * v, True, 0.14 * length, fringe, False)
    raise ValueError(f"unknown hair style {style!r}")


@lru_cache(maxsize=8)
def hair_topology(res: HairResolution) -> tuple[np.ndarray, np.ndarray]:
    """Faces (M, 3) int32 and UVs (N, 2) float32 of the hair shell; see module docstring.

    Vertex order: outer sheet (n_rows x (n_cols + 1), row-major, row 0 at the
    crown), inner sheet (same), ponytail rings (tail_rings x (tail_sides + 1)).
    """
    nc, nr = res.n_cols + 1, res.n_rows  # +1: seam column duplicated for the u wrap
    grid = np.arange(nr * nc).reshape(nr, nc)
    outer, inner = grid, grid + nr * nc

    def quads(g: np.ndarray, flip: bool) -> np.ndarray:
        a, b, c, d = g[:-1, :-1], g[:-1, 1:], g[1:, :-1], g[1:, 1:]
        if flip:
            return np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
        return np.concatenate([np.stack([a, d, b], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])

    # Outer sheet faces outwards, inner sheet inwards (towards the scalp), the tip
    # strip joins them: a closed shell (the crown rows are degenerate poles).
    rim = np.stack([outer[-1], inner[-1]])
    faces = [quads(outer, False), quads(inner, True), quads(rim, False)]
    u = np.arange(nc) / res.n_cols
    s = np.arange(nr) / (nr - 1)
    vv = 1.0 - 0.8 * s
    uv_sheet = np.stack(np.meshgrid(u, vv, indexing="xy"), -1).reshape(-1, 2)
    uvs = [uv_sheet, uv_sheet]
    base = 2 * nr * nc
    ts, tr = res.tail_sides + 1, res.tail_rings
    tail = base + np.arange(tr * ts).reshape(tr, ts)
    faces.append(quads(tail, True))
    tu = np.arange(ts) / res.tail_sides
    tv = 0.2 - 0.2 * np.arange(tr) / (tr - 1)
    uvs.append(np.stack(np.meshgrid(tu, tv, indexing="xy"), -1).reshape(-1, 2))
    return np.concatenate(faces).astype(np.int32), np.concatenate(uvs).astype(np.float32)


def _binned_max(theta: np.ndarray, phi: np.ndarray, value: np.ndarray, n_t: int, n_p: int, t_max: float) -> np.ndarray:
    # Max of `value` in a (theta, phi) grid, holes filled from neighbours; the
    # max makes the hair pass over ears and other bumps instead of through them.
    ti = np.clip((theta / t_max * n_t).astype(int), 0, n_t - 1)
    pj = ((phi + np.pi) / (2 * np.pi) * n_p).astype(int) % n_p
    grid = np.full((n_t, n_p), -np.inf)
    np.maximum.at(grid, (ti, pj), value)
    grid = ndimage.maximum_filter(grid, size=(3, 3), mode=("nearest", "wrap"))
    empty = ~np.isfinite(grid)
    if empty.any():
        _, (ri, ci) = ndimage.distance_transform_edt(empty, return_indices=True)
        grid = grid[ri, ci]
    return ndimage.gaussian_filter(grid, (1.0, 1.0), mode=("nearest", "wrap"))


def _lookup(grid: np.ndarray, a: np.ndarray, phi: np.ndarray, a_max: float) -> np.ndarray:
    # Bilinear lookup in a (a, phi) grid with phi periodic.
    n_a, n_p = grid.shape
    x = np.clip(a / a_max * n_a - 0.5, 0, n_a - 1)
    y = ((phi + np.pi) / (2 * np.pi) * n_p - 0.5) % n_p
    return ndimage.map_coordinates(np.pad(grid, ((0, 0), (0, 1)), mode="wrap"), [x, y], order=1, mode="nearest")


def hair_vertices(
    res: HairResolution,
    params: HairStyleParams,
    frame: ScalpFrame,
    recession: float,
    head_points: np.ndarray,
    torso_points: np.ndarray,
    rng: np.random.Generator,
    hidden_point: np.ndarray,
) -> np.ndarray:
    """Vertex positions of the hair shell for one identity and style.

    Parameters
    ----------
    res : HairResolution
    params : HairStyleParams
    frame : ScalpFrame
    recession : float
        Temple recession (0..1), see :func:`hairline_y`.
    head_points : (N, 3) array
        Skin vertices that move with the head (scalp, face, ears), head frame.
    torso_points : (K, 3) array
        Skin vertices of the shoulders, which hanging hair must end above.
    rng : numpy Generator
        Strand-to-strand jitter.
    hidden_point : (3,) array
        Where collapsed geometry goes (inside the neck).

    Returns
    -------
    (V, 3) float32, in the vertex order of :func:`hair_topology`.
    """
    nc, nr = res.n_cols + 1, res.n_rows
    n_tail = (res.tail_sides + 1) * res.tail_rings
    total = 2 * nr * nc + n_tail
    if params.style in PAINTED_STYLES:
        return np.tile(np.asarray(hidden_point, np.float32), (total, 1))
    c = frame.centre
    theta_v, phi_v, r_v = to_spherical(head_points, c)
    t_max = np.radians(150.0)
    r_grid = _binned_max(theta_v, phi_v, r_v, 60, 72, t_max)
    # Horizontal extent of the head around the vertical axis through c, by height:
    # hanging hair keeps at least this far out (plus a clearance).
    rho_v = np.hypot(head_points[:, 0] - c[0], head_points[:, 2] - c[2])
    y_lo, y_hi = c[1] - 0.02, frame.chin_y + 0.25
    rho_grid = _binned_max(np.clip(head_points[:, 1] - y_lo, 0, None), phi_v, rho_v, 100, 72, y_hi - y_lo)

    phi = np.linspace(-np.pi, np.pi, nc)  # strand azimuths; seam at the back (first = last column)
    n_fine = 160
    th = np.linspace(0.0, t_max, n_fine)
    TH, PH = np.meshgrid(th, phi, indexing="ij")  # (n_fine, nc)
    gap = 0.0015  # keep the inner sheet off the scalp (no z-fighting)
    r_scalp = _lookup(r_grid, TH.ravel(), PH.ravel(), t_max).reshape(TH.shape) + gap
    p_scalp = c + r_scalp[..., None] * _direction(TH, PH)
    y_line = hairline_y(phi, frame, recession)
    # Phase 1 ends where the strand reaches the hairline height (first crossing).
    below = p_scalp[..., 1] >= y_line[None, :]
    i_end = np.where(below.any(axis=0), below.argmax(axis=0), n_fine - 1)
    i_end = np.maximum(i_end, 2)

    az = np.abs(phi)  # 0 = face centre, pi = back
    face_side = smoothstep(np.radians(35.0), np.radians(60.0), az)  # 0 in front of the face
    # Per-strand randomness: tip lengths (ragged ends) and clumps (the outer
    # surface bulges and dips from strand to strand, catching light like real hair).
    jitter = _periodic_noise(rng, nc, 1.2)
    clumps = _periodic_noise(rng, nc, 1.2)
    ctx = _Drape(centre=c, params=params, frame=frame, rho_grid=rho_grid, y_lo=y_lo, y_hi=y_hi, torso=torso_points)
    strands = []
    for j in range(nc):
        ie = int(i_end[j])
        pin, normal = _strand(ctx, p_scalp[: ie + 1, j], TH[: ie + 1, j], phi[j], face_side[j], jitter[j])
        s = np.linspace(0.0, 1.0, len(pin))
        thick = _thickness(s, params) * np.clip(1.0 + clumps[j] * (0.15 + 0.3 * s), 0.3, None)
        strands.append(_resample(pin, pin + thick[:, None] * normal, nr))
    inner = np.stack([s[0] for s in strands], axis=1)  # (nr, nc, 3)
    outer = np.stack([s[1] for s in strands], axis=1)
    if params.ponytail:
        tail = _ponytail(res, frame, r_grid, t_max, c)
    else:
        tail = np.tile(np.asarray(hidden_point, np.float64), (n_tail, 1))
    return np.concatenate([outer.reshape(-1, 3), inner.reshape(-1, 3), tail]).astype(np.float32)


def _periodic_noise(rng: np.random.Generator, n: int, sigma: float) -> np.ndarray:
    # Smooth unit-variance noise over the strand columns; the last column is the
    # seam copy of the first (u wraps around the head).
    x = ndimage.gaussian_filter1d(rng.normal(size=n - 1), sigma, mode="wrap")
    x = x / max(float(x.std()), 1e-12)
    return np.append(x, x[0])


@dataclass(frozen=True)
class _Drape:
    """What every strand of one head needs to fall around it."""

    centre: np.ndarray
    params: HairStyleParams
    frame: ScalpFrame
    rho_grid: np.ndarray
    y_lo: float
    y_hi: float
    torso: np.ndarray


def _strand(ctx: _Drape, cap: np.ndarray, theta: np.ndarray, phi: float, fs: float, jitter: float):
    """Inner-surface polyline of one strand and its outward normals.

    ``cap`` is the scalp-following part (polar angles ``theta``) down to the
    hairline; hanging styles continue it below. ``fs`` is 0 for strands in front
    of the face, 1 beside and behind it.
    """
    c, params, frame = ctx.centre, ctx.params, ctx.frame
    normal_cap = _direction(theta, np.full_like(theta, phi))
    if not params.hang:
        return cap, normal_cap
    horiz = np.array([np.sin(phi), 0.0, -np.cos(phi)])
    # Front strands: an optional fringe lying on the forehead down to the brows;
    # the face itself is never covered by strands that start above it.
    tip_y = frame.chin_y + params.length_y + 0.008 * jitter
    front_tip = frame.brow_y - 0.004 + 0.003 * jitter if params.fringe else None
    if fs < 1e-3:
        if front_tip is None:
            return cap, normal_cap
        tip_y = front_tip
    elif front_tip is not None or fs < 1.0:
        # Hair framing the face: interpolate the tip height between the fringe
        # (or hairline) and the full length over the temple region.
        start = front_tip if front_tip is not None else cap[-1, 1]
        tip_y = start + fs * (tip_y - start)
    rho_cap = np.hypot(cap[:, 0] - c[0], cap[:, 2] - c[2])
    # Gravity: past the crown a hanging strand never comes back in towards the axis.
    keep = theta > np.radians(45.0)
    rho_run = np.where(keep, np.maximum.accumulate(np.where(keep, rho_cap, 0.0)), rho_cap)
    cap = np.column_stack([c[0] + rho_run * np.sin(phi), cap[:, 1], c[2] - rho_run * np.cos(phi)])
    normal_cap = np.where(keep[:, None], horiz[None, :], normal_cap)
    y0 = cap[-1, 1]
    if tip_y <= y0 + 0.004:
        return cap, normal_cap
    ys = np.arange(y0 + 0.003, tip_y, 0.003)
    clear = 0.006 if fs > 0.5 else 0.004
    env = _lookup(ctx.rho_grid, np.clip(ys - ctx.y_lo, 0, None), np.full_like(ys, phi), ctx.y_hi - ctx.y_lo) + clear
    lying = fs < 0.5 and front_tip is not None  # fringe: follows the forehead down
    rho = np.maximum(env, 0.0) if lying else np.maximum.accumulate(np.maximum(env, rho_run[-1]))
    drape = np.column_stack([c[0] + rho * np.sin(phi), ys, c[2] - rho * np.cos(phi)])
    drape = _stop_above_torso(drape, ctx.torso)
    if len(drape) == 0:
        return cap, normal_cap
    return np.vstack([cap, drape]), np.vstack([normal_cap, np.tile(horiz, (len(drape), 1))])


def _stop_above_torso(drape: np.ndarray, torso: np.ndarray, margin: float = 0.012) -> np.ndarray:
    # Truncate hanging hair at the first point that would sink into the shoulders.
    if len(torso) == 0:
        return drape
    d2 = (drape[:, None, 0] - torso[None, :, 0]) ** 2 + (drape[:, None, 2] - torso[None, :, 2]) ** 2
    near = d2 < 0.02**2
    top = np.where(near, torso[None, :, 1], np.inf).min(axis=1)  # highest torso point below
    bad = drape[:, 1] > top - margin
    return drape[: int(bad.argmax())] if bad.any() else drape


def _thickness(s: np.ndarray, params: HairStyleParams) -> np.ndarray:
    # Shell thickness along a strand (s = 0 at the crown, 1 at the tip).
    t = params.top_thickness + (params.side_thickness - params.top_thickness) * smoothstep(0.15, 0.6, s)
    if not params.hang:
        # Short styles thin out to nothing at the hairline so the shell merges with the scalp paint.
        t = t * (1.0 - smoothstep(0.6, 1.0, s)) + 0.0008
    else:
        t = t * (1.0 - 0.8 * smoothstep(0.8, 1.0, s))
    return t


def _resample(pin: np.ndarray, pout: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    # Same number of rows for every strand: parameterise by arc length of the inner line.
    seg = np.linalg.norm(np.diff(pin, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 1e-9:
        return np.repeat(pin[:1], n, 0), np.repeat(pout[:1], n, 0)
    q = np.linspace(0.0, s[-1], n)
    out_in = np.column_stack([np.interp(q, s, pin[:, k]) for k in range(3)])
    out_out = np.column_stack([np.interp(q, s, pout[:, k]) for k in range(3)])
    return out_in, out_out


def _ponytail(res: HairResolution, frame: ScalpFrame, r_grid: np.ndarray, t_max: float, c: np.ndarray) -> np.ndarray:
    # A tapered tube from the back of the head (just above ear level), first out
    # backwards, then hanging down.
    theta0 = np.radians(95.0)
    r0 = float(_lookup(r_grid, np.array([theta0]), np.array([np.pi]), t_max)[0])
    root = c + r0 * _direction(np.array(theta0), np.array(np.pi))
    t = np.linspace(0.0, 1.0, res.tail_rings)
    length = 0.2
    # Centre line: back 3 cm then down `length`, a smooth quarter-ellipse.
    ang = t * np.pi / 2
    centre = root + np.column_stack([np.zeros_like(t), length * (1 - np.cos(ang)), 0.035 * np.sin(ang) + 0.004])
    radius = 0.016 * (1 - 0.8 * t) + 0.002
    radius[-1] = 0.0005  # pointed tip closes the tube
    tangent = np.gradient(centre, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    side = np.array([1.0, 0.0, 0.0])
    b = np.cross(tangent, side)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    a_ = np.linspace(0.0, 2 * np.pi, res.tail_sides + 1)
    ring = np.cos(a_)[None, :, None] * side[None, None, :] + np.sin(a_)[None, :, None] * b[:, None, :]
    return (centre[:, None, :] + radius[:, None, None] * ring).reshape(-1, 3)
