"""The annotated MakeHuman figure that every identity is built from: a bust and the body below it.

A :class:`HeadTemplate` is computed once per process. It fixes everything that
must not change between identities: which base-mesh vertices and faces are kept,
the triangulation and UV seams, the split into the bust (skin and shirt, with its
own densely mapped face) and the rest of the body, the neck blend weights, the
skeleton's skinning weights, the head mask and the vertex sets that define
landmarks. Identities only move the vertices (shape targets) and repaint the
textures.

UVs: MakeHuman's own, but the face is magnified about twofold in UV space
(:func:`magnify_uv`) and the charts of the crop are repacked into the unit square
(:func:`pack_charts`), because the whole-body atlas leaves a cropped bust only a
corner of the texture. MakeHuman's texture maps therefore do not fit these UVs.

Coordinates: the template's ``neutral`` positions are the *default* MakeHuman
adult (all macro sliders at their middle, young adult, equal race mix) in the head
frame of :mod:`stereohead.pose` (metres; x = the person's left, y down, z away
from the camera, the face looks along -z), with the origin at that figure's
neck pivot. The region thresholds below are in that frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from stereohead.heads import makehuman as mh
from stereohead.heads.skeleton import SkeletonTemplate, joint_vertices, skeleton_template

#: Crop of the base mesh, base frame (decimetres, y up): keep body quads that lie
#: entirely above this height (about 10 cm below the base of the neck, upper chest)...
CROP_MIN_Y_DM = 4.9
#: ...and within this distance of the midline (cuts the arms off at the shoulders).
CROP_MAX_ABS_X_DM = 2.1

#: Neck blend: lines in the (z, y) plane of the template head frame, metres.
#: Above the *head line* (under the chin -> nape) vertices move rigidly with the
#: head; below the *base line* (jugular notch -> 7th vertebra) they stay with the
#: torso; in between the weight blends smoothly along the neck.
HEAD_LINE = ((-0.055, 0.062), (0.080, 0.030))  # ((z, y) under the chin, (z, y) at the nape)
BASE_LINE = ((-0.060, 0.150), (0.095, 0.100))  # ((z, y) jugular notch, (z, y) back of the neck base)
#: Lateral fade of the neck blend: shoulders (trapezius) beyond this |x| stay put.
NECK_HALF_WIDTH = (0.055, 0.085)
#: The shirt starts this far below the base line at the front and back (a crew
#: neck) and rises by COLLAR_RISE over the shoulders (|x| beyond NECK_HALF_WIDTH).
COLLAR_DROP = 0.012
COLLAR_RISE = 0.045

#: Skin UV layout: MakeHuman's UVs give the face only ~0.55 texel/mm at 512 px.
#: A radial magnification about the face centre (in UV space) enlarges the face
#: by FACE_UV_GAIN within FACE_UV_RADIUS, compressing the rest of the disc of
#: radius FACE_UV_OUTER; the map is monotone in radius, hence injective (no
#: overlaps), and the layout is then rescaled into the unit square.
FACE_UV_CENTRE = (0.865, 0.483)
FACE_UV_RADIUS = 0.10
FACE_UV_OUTER = 0.5
FACE_UV_GAIN = 2.2

#: Default macro sliders of the template figure (see :func:`makehuman.macro_target_weights`).
TEMPLATE_MACROS = dict(gender=0.5, age=0.0, muscle=0.5, weight=0.5, race=(1.0, 1.0, 1.0))


def base_to_head(points_dm: np.ndarray, pivot_dm: np.ndarray) -> np.ndarray:
    """Base frame (dm, y up, facing +z) to head frame (m, y down, facing -z), origin at ``pivot_dm``.

    The map is a rotation by 180 degrees about x plus scaling, so triangle
    winding (outward normals) is preserved.
    """
    return ((np.asarray(points_dm) - pivot_dm) * np.array([0.1, -0.1, -0.1])).astype(np.float64)


def line_y(line: tuple, z: np.ndarray) -> np.ndarray:
    """Height y of the straight line ``((z0, y0), (z1, y1))`` at depths ``z`` (linear, extrapolated past the ends)."""
    (z0, y0), (z1, y1) = line
    return y0 + (np.asarray(z) - z0) * (y1 - y0) / (z1 - z0)


def smoothstep(edge0: float, edge1: float, x: np.ndarray) -> np.ndarray:
    """Hermite step from 0 at ``edge0`` to 1 at ``edge1`` (either order)."""
    t = np.clip((np.asarray(x, dtype=np.float64) - edge0) / (edge1 - edge0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def neck_blend_weight(p: np.ndarray) -> np.ndarray:
    """Head weight of template-frame points: 1 = rigid with the head, 0 = torso.

    Parameters
    ----------
    p : (N, 3) array
        Points in the template head frame (metres).
    """
    y_head = line_y(HEAD_LINE, p[:, 2])
    y_base = line_y(BASE_LINE, p[:, 2])
    t = np.clip((y_base - p[:, 1]) / (y_base - y_head), 0.0, 1.0)
    w = smoothstep(0.0, 1.0, t)
    # Below the head line only the neck itself may follow the head; the shoulders
    # (same heights, further out) must not, or they would swing with a pan.
    lateral = 1.0 - smoothstep(NECK_HALF_WIDTH[0], NECK_HALF_WIDTH[1], np.abs(p[:, 0]))
    return np.where(t >= 1.0, 1.0, w * lateral)


@dataclass(frozen=True)
class SurfacePart:
    """A triangulated piece of the cropped base mesh with its own vertex numbering.

    Attributes
    ----------
    src : (N,) int64
        Row of each vertex in :attr:`HeadTemplate.sub_index` (UV seams duplicate rows).
    faces : (M, 3) int32
    uv : (N, 2) float32
        MakeHuman's UVs, v = 0 at the bottom of the image.
    head_weight : (N,) float32
    head_faces : (M,) bool
    """

    src: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    head_weight: np.ndarray
    head_faces: np.ndarray


@dataclass(frozen=True)
class HeadTemplate:
    """Topology and annotations shared by all identities (see module docstring).

    Attributes
    ----------
    sub_index : (S,) int64
        Base-mesh vertices this template uses (skin crop, eye helpers, joint cubes).
    base_sub : (S, 3) float64
        Their undeformed base-frame positions (decimetres).
    neutral : (S, 3) float64
        The template figure in its head frame (metres).
    skin, shirt : SurfacePart
        The bust: skin above the collar, the shirt below it.
    body : SurfacePart
        The rest of the figure (torso below the bust, arms, hands, legs, feet), clothed by its texture.
    skeleton : SkeletonTemplate
        Bones and skinning weights over these rows.
    eye_sets : tuple of two (k,) int64
        Rows of the left and right eyeball helpers (person's left first).
    pivot_set : (8,) int64
        Rows of the ``joint-head`` cube; its centroid is the neck pivot.
    landmark_sets : dict of str to (k,) int64
        Landmark = centroid of these rows (``nose_tip`` picks the most forward instead).
    region_weights : dict of str to (S,) float32
        Soft per-vertex masks in 0..1: 'lips', 'nose', 'ear_l', 'ear_r', 'cheek_l',
        'cheek_r' (from the displacement of the MakeHuman target that moves the feature).
    """

    sub_index: np.ndarray
    base_sub: np.ndarray
    neutral: np.ndarray
    skin: SurfacePart
    shirt: SurfacePart
    body: SurfacePart
    skeleton: SkeletonTemplate
    eye_sets: tuple
    pivot_set: np.ndarray
    landmark_sets: dict = field(default_factory=dict)
    region_weights: dict = field(default_factory=dict)

    def rows_of(self, base_indices: np.ndarray) -> np.ndarray:
        """Rows of ``sub_index`` holding the given base-mesh vertex indices (-1 where absent)."""
        lookup = np.full(int(self.sub_index.max()) + 2, -1, dtype=np.int64)
        lookup[self.sub_index] = np.arange(len(self.sub_index))
        base_indices = np.asarray(base_indices)
        ok = base_indices <= self.sub_index.max()
        out = np.full(base_indices.shape, -1, dtype=np.int64)
        out[ok] = lookup[base_indices[ok]]
        return out


def _apply_targets(base: np.ndarray, weights: dict) -> np.ndarray:
    out = base.copy()
    for name, w in weights.items():
        idx, delta = mh.read_target(name)
        out[idx] += w * delta
    return out


def _split_part(
    tri_v: np.ndarray, tri_t: np.ndarray, face_mask: np.ndarray, rows: np.ndarray, uv_table: np.ndarray,
    neutral: np.ndarray, head_face_mask: np.ndarray,
) -> SurfacePart:
    # One output vertex per distinct (position, uv) corner pair: renderers need
    # per-vertex UVs, so UV seams become duplicated vertices at the same place.
    tv, tt = tri_v[face_mask], tri_t[face_mask]
    key = tv.astype(np.int64) * (len(uv_table) + 1) + tt
    uniq, inverse = np.unique(key.ravel(), return_inverse=True)
    src_base = uniq // (len(uv_table) + 1)
    uv_idx = uniq % (len(uv_table) + 1)
    src = rows[src_base]
    weight = neck_blend_weight(neutral[src]).astype(np.float32)
    return SurfacePart(
        src=src,
        faces=inverse.reshape(-1, 3).astype(np.int32),
        uv=uv_table[uv_idx].astype(np.float32),
        head_weight=weight,
        head_faces=head_face_mask[face_mask],
    )


def magnify_uv(uv: np.ndarray, centre=FACE_UV_CENTRE, radius=FACE_UV_RADIUS, outer=FACE_UV_OUTER,
               gain=FACE_UV_GAIN) -> np.ndarray:
    """Radially magnify UVs about ``centre`` (see :data:`FACE_UV_GAIN`); injective.

    Distances d from the centre map to ``gain * d`` up to ``radius``, then
    linearly to ``outer`` at ``outer``, and unchanged beyond.
    """
    if gain * radius >= outer:
        raise ValueError("FACE_UV_GAIN * FACE_UV_RADIUS must stay below FACE_UV_OUTER")
    c = np.asarray(centre, dtype=np.float64)
    off = np.asarray(uv, dtype=np.float64) - c
    d = np.linalg.norm(off, axis=1)
    slope = (outer - gain * radius) / (outer - radius)
    nd = np.where(d <= radius, gain * d, np.where(d <= outer, gain * radius + (d - radius) * slope, d))
    scale = np.divide(nd, d, out=np.ones_like(d), where=d > 1e-12)
    return c + off * scale[:, None]


def pack_charts(uv: np.ndarray, faces: np.ndarray, pad: float = 0.012) -> np.ndarray:
    """Translate UV charts (connected pieces) into a compact square layout.

    MakeHuman's charts for a cropped bust are scattered over the whole-body
    atlas; shelf-packing their bounding boxes (largest first, best of a few shelf
    widths) recovers most of the wasted texture. Charts are only translated, so
    texel density and orientation are kept.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(uv)
    rows = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    cols = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    _, label = connected_components(coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)), directed=False)
    charts = [np.flatnonzero(label == k) for k in np.unique(label[faces.ravel()])]
    lo = np.array([uv[c].min(axis=0) for c in charts]) - pad / 2
    size = np.array([uv[c].max(axis=0) for c in charts]) + pad / 2 - lo
    order = np.argsort(-size[:, 1], kind="stable")
    best = None
    for width in np.linspace(size[:, 0].max(), size[:, 0].sum(), 12):
        x = y = shelf_h = 0.0
        pos = np.zeros_like(lo)
        for k in order:
            if x + size[k, 0] > width + 1e-9:
                x, y, shelf_h = 0.0, y + shelf_h, 0.0
            pos[k] = (x, y)
            x += size[k, 0]
            shelf_h = max(shelf_h, size[k, 1])
        side = max(width, y + shelf_h, float((pos + size)[:, 0].max()))
        if best is None or side < best[0] - 1e-12:
            best = (side, pos.copy())
    out = np.asarray(uv, dtype=np.float64).copy()
    for k, c in enumerate(charts):
        out[c] += best[1][k] - lo[k]
    return out


def _fit_unit_square(uv: np.ndarray, margin: float = 0.004) -> np.ndarray:
    # Uniform scale (no aspect change) and shift of the layout into [margin, 1 - margin]^2.
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    s = (1.0 - 2 * margin) / float(np.max(hi - lo))
    return ((uv - lo) * s + margin).astype(np.float32)


def _with_uv(part: SurfacePart, uv: np.ndarray) -> SurfacePart:
    return SurfacePart(src=part.src, faces=part.faces, uv=uv, head_weight=part.head_weight, head_faces=part.head_faces)


def _target_region(name: str, rows_fn, size: int, lo: float = 0.15, hi: float = 0.5) -> np.ndarray:
    # A target's displacement magnitude, normalised, marks where the feature is;
    # MakeHuman authored each target to move exactly its feature (with falloff).
    idx, delta = mh.read_target(name)
    mag = np.linalg.norm(delta, axis=1)
    out = np.zeros(size, dtype=np.float32)
    rows = rows_fn(idx)
    ok = rows >= 0
    out[rows[ok]] = smoothstep(lo, hi, mag[ok] / mag.max())
    return out


@lru_cache(maxsize=1)
def head_template() -> HeadTemplate:
    """Build (once per process) the cropped, annotated template; see :class:`HeadTemplate`."""
    bm = mh.load_base_mesh()
    V = bm.vertices
    quads_xyz = V[bm.quads]
    crop = (
        bm.group_quads("body")
        & (quads_xyz[:, :, 1].min(axis=1) > CROP_MIN_Y_DM)
        & (np.abs(quads_xyz[:, :, 0]).max(axis=1) < CROP_MAX_ABS_X_DM)
    )
    quads, quad_uv = bm.quads[crop], bm.quad_uv[crop]
    g = bm.vertex_groups
    eye_l, eye_r = g["helper-l-eye"], g["helper-r-eye"]
    body_quads = bm.group_quads("body") & ~crop
    sub_index = np.unique(np.concatenate([quads.ravel(), bm.quads[body_quads].ravel(), eye_l, eye_r,
                                          g["joint-head"], g["joint-neck"], joint_vertices()]))
    lookup = np.full(len(V), -1, dtype=np.int64)
    lookup[sub_index] = np.arange(len(sub_index))

    def rows(base_idx: np.ndarray) -> np.ndarray:
        return lookup[np.asarray(base_idx)]

    # The template figure: default macros, in its own head frame.
    posed = _apply_targets(V, mh.macro_target_weights(**TEMPLATE_MACROS))
    pivot = posed[g["joint-head"]].mean(axis=0)
    neutral = base_to_head(posed[sub_index], pivot)

    # Fixed triangulation (same diagonal for every identity keeps topology constant).
    tri_v = rows(np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]]))
    tri_t = np.concatenate([quad_uv[:, [0, 1, 2]], quad_uv[:, [0, 2, 3]]])
    centroid = neutral[tri_v].mean(axis=1)
    tri_w = neck_blend_weight(centroid)
    on_head = (centroid[:, 1] < line_y(HEAD_LINE, centroid[:, 2])) | (tri_w >= 0.999)
    collar = line_y(BASE_LINE, centroid[:, 2]) + COLLAR_DROP - COLLAR_RISE * smoothstep(
        NECK_HALF_WIDTH[0], NECK_HALF_WIDTH[1] + 0.01, np.abs(centroid[:, 0]))
    # Shirt faces go to their own part (own texture and BSDF), whole quads at a
    # time so the collar edge follows the quads. Only quads entirely outside the
    # neck blend may be shirt: the shirt never follows the head, and the vertices
    # shared by skin and shirt then agree (weight 0).
    nq = len(quads)
    below_collar = centroid[:, 1] > collar
    quad_still = neck_blend_weight(neutral[rows(quads).ravel()]).reshape(nq, 4).max(axis=1) == 0.0
    shirt_q = (below_collar[:nq] | below_collar[nq:]) & quad_still
    shirt = np.concatenate([shirt_q, shirt_q])
    tri_v_base = sub_index[tri_v]
    skin_part = _split_part(tri_v_base, tri_t, ~shirt, lookup, bm.uv, neutral, on_head & ~shirt)
    skin_part = _with_uv(skin_part, _fit_unit_square(pack_charts(magnify_uv(skin_part.uv), skin_part.faces)))
    shirt_part = _split_part(tri_v_base, tri_t, shirt, lookup, bm.uv, neutral, np.zeros(len(shirt), bool))
    shirt_part = _with_uv(shirt_part, _fit_unit_square(pack_charts(shirt_part.uv, shirt_part.faces)))

    # The rest of the figure: all of it moves with the torso's bones, none with the head.
    bq, bq_uv = bm.quads[body_quads], bm.quad_uv[body_quads]
    body_v = np.concatenate([bq[:, [0, 1, 2]], bq[:, [0, 2, 3]]])
    body_t = np.concatenate([bq_uv[:, [0, 1, 2]], bq_uv[:, [0, 2, 3]]])
    body_part = _split_part(body_v, body_t, np.ones(len(body_v), bool), lookup, bm.uv, neutral,
                            np.zeros(len(body_v), bool))
    body_part = SurfacePart(src=body_part.src, faces=body_part.faces,
                            uv=_fit_unit_square(pack_charts(body_part.uv, body_part.faces)),
                            head_weight=np.zeros(len(body_part.src), np.float32), head_faces=body_part.head_faces)

    S = len(sub_index)
    skeleton = skeleton_template(rows, S, trunk_only=neck_blend_weight(neutral) > 0.0)
    regions = {
        "lips_upper": _target_region("mouth/mouth-upperlip-volume-incr", rows, S),
        "lips_lower": _target_region("mouth/mouth-lowerlip-volume-incr", rows, S),
        "ear_l": _target_region("ears/l-ear-scale-incr", rows, S, 0.2, 0.4),
        "ear_r": _target_region("ears/r-ear-scale-incr", rows, S, 0.2, 0.4),
        "nose": _target_region("nose/nose-scale-vert-incr", rows, S),
        "cheek_l": _target_region("cheek/l-cheek-volume-incr", rows, S),
        "cheek_r": _target_region("cheek/r-cheek-volume-incr", rows, S),
    }
    regions["lips"] = np.maximum(regions.pop("lips_upper"), regions.pop("lips_lower"))
    regions.update(_bone_regions(skeleton))

    landmarks = _landmark_sets(neutral, rows, g, regions, skin_part)
    for name, lm_rows in landmarks.items():
        # Landmarks rotate rigidly in pose_head: their vertices must be rigid too.
        if neck_blend_weight(neutral[lm_rows]).min() < 1.0:
            raise RuntimeError(f"landmark {name!r} uses vertices of the neck blend; adjust HEAD_LINE")
    return HeadTemplate(
        sub_index=sub_index,
        base_sub=V[sub_index].copy(),
        neutral=neutral,
        skin=skin_part,
        shirt=shirt_part,
        body=body_part,
        skeleton=skeleton,
        eye_sets=(rows(eye_l), rows(eye_r)),
        pivot_set=rows(g["joint-head"]),
        landmark_sets=landmarks,
        region_weights=regions,
    )


#: Regions of the figure painted by the body texture, as sums of the skinning weights of their bones.
BONE_REGIONS = {
    "hands": ("hand", "thumb", "index", "middle", "ring", "pinky"),
    "forearms": ("lowerarm",),
    "legs": ("pelvis", "thigh", "calf"),
    "feet": ("foot", "ball"),
}


def _bone_regions(skeleton: SkeletonTemplate) -> dict[str, np.ndarray]:
    out = {}
    for region, prefixes in BONE_REGIONS.items():
        cols = [b for b, n in enumerate(skeleton.bone_names) if n.split("_")[0] in prefixes]
        out[region] = skeleton.weights[:, cols].sum(axis=1).astype(np.float32)
    return out


def _landmark_sets(neutral: np.ndarray, rows, groups: dict, regions: dict, skin: SurfacePart) -> dict:
    """Vertex sets (rows) whose centroids are the landmarks, chosen on the template figure."""
    skin_rows = np.unique(skin.src)
    p = neutral[skin_rows]
    out: dict[str, np.ndarray] = {}
    for side, sign in (("left", 1.0), ("right", -1.0)):
        hel = rows(groups[f"helper-{side[0]}-eye"])
        c = neutral[hel].mean(axis=0)
        r = np.linalg.norm(neutral[hel] - c, axis=1).mean()
        # The eyelids fold into a pocket that lies inside the eyeball; its lateral
        # extremes are the eye corners (canthi).
        pocket = skin_rows[(np.linalg.norm(p - c, axis=1) < r) & (p[:, 2] < c[2])]
        sx = neutral[pocket, 0] * sign
        out[f"{side}_eye_outer"] = pocket[[np.argmax(sx)]]
        out[f"{side}_eye_inner"] = pocket[[np.argmin(sx)]]
        out[f"{side}_eye_centre"] = hel
        ear = np.flatnonzero(regions[f"ear_{side[0]}"] > 0.5)
        out[f"{side}_ear"] = ear
    front = skin_rows[(np.abs(p[:, 0]) < 0.01) & (p[:, 2] < -0.05)]
    tip = front[np.argmin(neutral[front, 2])]
    # nose_tip: candidates around the template's tip; build_head picks the most
    # forward one per identity (pronasale = most anterior nose point).
    near = skin_rows[np.linalg.norm(p - neutral[tip], axis=1) < 0.012]
    out["nose_tip"] = near
    mid = skin_rows[(np.abs(p[:, 0]) < 0.002) & (p[:, 2] < -0.03) & (p[:, 1] > 0.02) & (p[:, 1] < 0.09)]
    # Menton: lowest point of the chin on the midline, measured along the
    # downward-forward diagonal so the under-chin does not win.
    out["chin"] = mid[[np.argmax(neutral[mid, 1] - 0.5 * neutral[mid, 2])]]
    top = skin_rows[np.abs(p[:, 0]) < 0.004]
    out["crown"] = top[[np.argmin(neutral[top, 1])]]
    lips = np.flatnonzero(regions["lips"] > 0.5)
    lips = lips[np.isin(lips, skin_rows)]
    lx = neutral[lips, 0]
    out["mouth_left"] = lips[[np.argmax(lx)]]
    out["mouth_right"] = lips[[np.argmin(lx)]]
    # Sellion (deepest point of the nose bridge between the eyes, on the midline).
    eye_y = 0.5 * (neutral[out["left_eye_centre"], 1].mean() + neutral[out["right_eye_centre"], 1].mean())
    bridge = skin_rows[(np.abs(p[:, 0]) < 0.003) & (np.abs(p[:, 1] - eye_y) < 0.012) & (p[:, 2] < -0.05)]
    out["nose_bridge"] = bridge[[np.argmax(neutral[bridge, 2])]]
    return out
