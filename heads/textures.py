"""Procedural linear-RGB albedo textures: skin, shirt, hair and frame.

Stereo matching needs texture: a flat-coloured head gives no disparity. Skin
and shirt are therefore baked from 3D noise evaluated at the template surface
point behind each texel (:mod:`stereohead.heads.uvbake`), so mottling, pores
and freckles have physical sizes in millimetres wherever MakeHuman's UV layout
stretches. The scales follow what a camera sees at a few metres: blotches and
mottling at 2-12 mm, finer 1-2 mm grain and pores for close-ups. The amplitudes are
kept low: real faces seen by a camera are smooth, their texture mostly broad
regional and redness variation, and a strong fine mottle rendered them speckled
(``benchmarks/skin_look.py`` compares the two). Regions (lips, ears, nose,
cheeks) come from the template's region masks, eyebrows, scalp hair and beard
from the template's landmarks and hairline; all are painted on the template
surface, so they follow each identity's shape through the shared UVs.

All textures are (H, W, 3) float32 linear RGB in [0, 1], row 0 at the top
(v = 1 in :attr:`MeshPart.uv`; see :meth:`MeshPart.mitsuba_texcoords`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from stereohead.heads import noise
from stereohead.heads.hair import ScalpFrame, hairline_y, scalp_frame, to_spherical
from stereohead.heads.identity import HeadIdentity, skin_base_color
from stereohead.heads.template import HEAD_LINE, SurfacePart, head_template, line_y, smoothstep
from stereohead.heads.uvbake import TexelMap, build_texel_map


@dataclass(frozen=True)
class SurfaceBake:
    """What texture synthesis needs per covered texel of a template surface part.

    Attributes
    ----------
    tmap : TexelMap
    pos : (K, 3) float64
        Template head-frame position behind each texel (metres).
    masks : dict of str to (K,) float32
        Interpolated region masks (0..1) and the neck blend weight ('head').
    frame : ScalpFrame
        Template hairline references.
    theta, phi : (K,) float64
        Spherical angles of ``pos`` about the template scalp centre.
    landmarks : dict of str to (3,) float64
        Template landmarks.
    """

    tmap: TexelMap
    pos: np.ndarray
    masks: dict
    frame: ScalpFrame
    theta: np.ndarray
    phi: np.ndarray
    landmarks: dict


def template_landmarks() -> dict:
    """Landmarks of the template figure (centroids of the template's landmark sets)."""
    t = head_template()
    return {k: t.neutral[v].mean(axis=0) for k, v in t.landmark_sets.items()}


@lru_cache(maxsize=8)
def surface_bake(part: str, size: int) -> SurfaceBake:
    """Texel lookup of the template's ``'skin'``, ``'shirt'`` or ``'body'`` part at ``size`` x ``size``."""
    t = head_template()
    sp: SurfacePart = getattr(t, part)
    tmap = build_texel_map(sp.uv, sp.faces, (size, size))
    pos = tmap.interpolate(sp.faces, t.neutral[sp.src])
    masks = {k: tmap.interpolate(sp.faces, v[sp.src]).astype(np.float32) for k, v in t.region_weights.items()}
    masks["head"] = tmap.interpolate(sp.faces, sp.head_weight).astype(np.float32)
    marks = template_landmarks()
    frame = scalp_frame(marks)
    theta, phi, _ = to_spherical(pos, frame.centre)
    return SurfaceBake(tmap=tmap, pos=pos, masks=masks, frame=frame, theta=theta, phi=phi, landmarks=marks)


def _rgb(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64).reshape(1, 3)


def _mix(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)[:, None]
    return a * (1.0 - t) + b * t


def scalp_hair_mask(bake: SurfaceBake, recession: float) -> np.ndarray:
    """0..1 per texel: where hair grows on the scalp (soft at the hairline)."""
    y_line = hairline_y(bake.phi, bake.frame, recession)
    m = smoothstep(y_line + 0.003, y_line - 0.006, bake.pos[:, 1])
    not_ears = 1.0 - np.maximum(bake.masks["ear_l"], bake.masks["ear_r"])
    return m * smoothstep(0.97, 1.0, bake.masks["head"]) * not_ears


def beard_mask(bake: SurfaceBake) -> np.ndarray:
    """0..1 per texel: beard area (cheeks below the cheekbones, upper lip, chin, under the jaw)."""
    p, m = bake.pos, bake.landmarks
    ax = np.abs(p[:, 0])
    nose_y, ear_y = m["nose_tip"][1], 0.5 * (m["left_ear"][1] + m["right_ear"][1])
    ear_z = 0.5 * (m["left_ear"][2] + m["right_ear"][2])
    top = np.interp(ax, [0.0, 0.015, 0.03, 0.05, 0.07], [nose_y + 0.012, nose_y + 0.012, nose_y + 0.004,
                                                          nose_y - 0.01, ear_y])
    upper = smoothstep(top - 0.002, top + 0.006, p[:, 1])
    lower = smoothstep(line_y(HEAD_LINE, p[:, 2]) + 0.03, line_y(HEAD_LINE, p[:, 2]) + 0.01, p[:, 1])
    front = smoothstep(ear_z + 0.005, ear_z - 0.01, p[:, 2])
    keep = (1.0 - smoothstep(0.2, 0.5, bake.masks["lips"])) * (1.0 - smoothstep(0.3, 0.7, bake.masks["nose"]))
    return upper * lower * front * keep


def skin_albedo(bake: SurfaceBake, ident: HeadIdentity) -> np.ndarray:
    """Skin texture of one identity (face, scalp, ears, neck) as (H, W, 3) linear RGB."""
    p, m = bake.pos, bake.masks
    seed = ident.texture_seed
    base = _rgb(skin_base_color(ident.skin_tone, ident.skin_redness))
    # Luminance: regional (5, 2.5 cm), mottling (10, 5, 2.5 mm), grain (1.5, 0.75 mm). The
    # mottling is what stereo matching finds on a face a few metres away: weaker, and the
    # disparity detector starts to lose rendered portraits (tests/frontend/test_detect.py).
    log_l = (0.06 * noise.fbm3(p, 0.05, 2, seed + 1)
             + 0.08 * noise.fbm3(p, 0.010, 3, seed + 2, gain=0.8)
             + 0.02 * noise.fbm3(p, 0.0015, 2, seed + 3))
    rgb = base * np.exp(log_l)[:, None]
    # Blood (haemoglobin) blotches and flushed areas absorb green and blue: broad and
    # smooth, the cheeks and nose pinker than the rest, as on real faces, warmest there.
    redness = (0.06 * np.clip(noise.fbm3(p, 0.015, 2, seed + 4), 0.0, None)
               + 0.18 * np.maximum(m["cheek_l"], m["cheek_r"]) + 0.12 * m["nose"]
               + 0.06 * np.maximum(m["ear_l"], m["ear_r"]))
    rgb = rgb * np.exp(-redness[:, None] * np.array([[-0.1, 0.8, 0.6]]))
    # Freckles: sparse melanin spots of 1.5-4 mm, mostly on the upper face.
    if ident.freckles > 0:
        upper_face = smoothstep(0.06, 0.0, np.abs(p[:, 1] - bake.landmarks["nose_tip"][1] + 0.01)) * (
            smoothstep(0.0, -0.04, p[:, 2]))
        spots = smoothstep(0.28, 0.5, noise.value_noise3(p, 0.003, seed + 5))
        f = ident.freckles * spots * (0.3 + 0.7 * upper_face)
        rgb = rgb * (1.0 - f[:, None] * np.array([[0.30, 0.42, 0.55]]))
    # Pores: small dark pits (visible only in close-ups, free elsewhere).
    pores = smoothstep(0.3, 0.55, noise.value_noise3(p, 0.0009, seed + 6))
    rgb = rgb * (1.0 - 0.04 * pores)[:, None]
    # Lips: redder and a little darker, with vertical lip lines.
    lines = noise.aniso_noise3(p, (0.0007, 0.006, 0.006), seed + 7)
    lips = smoothstep(0.25, 0.6, m["lips"])
    lip_rgb = rgb * np.array([[0.80, 0.50, 0.55]]) * (1.0 + 0.12 * lines)[:, None]
    rgb = _mix(rgb, lip_rgb, lips)

    hair_rgb = _rgb(ident.hair_color)
    rgb = _paint_scalp(bake, ident, rgb, hair_rgb, seed)
    rgb = _paint_brows(bake, ident, rgb, hair_rgb, seed)
    if ident.facial_hair != "none":
        rgb = _paint_beard(bake, ident, rgb, hair_rgb, seed)
    return bake.tmap.to_image(np.clip(rgb, 0.0, 1.0).astype(np.float32))


def _paint_scalp(bake: SurfaceBake, ident: HeadIdentity, rgb: np.ndarray, hair_rgb: np.ndarray, seed: int):
    style = ident.hair_style
    scalp = scalp_hair_mask(bake, ident.hairline_recession)
    dots = smoothstep(-0.15, 0.35, noise.value_noise3(bake.pos, 0.0007, seed + 11))
    if style == "bald":
        # Male-pattern baldness: a horseshoe of short hair over the ears and the back.
        band = smoothstep(np.radians(78.0), np.radians(92.0), bake.theta)
        cover = scalp * band * (0.35 + 0.4 * dots)
    elif style == "buzz":
        cover = scalp * (0.45 + 0.45 * dots)
    else:
        # Under a hair shell: hair-coloured roots so thin spots and the hairline look right.
        cover = scalp * (0.75 + 0.25 * dots)
    return _mix(rgb, hair_rgb * (0.8 + 0.4 * dots)[:, None], cover)


def brow_mask(bake: SurfaceBake, thickness: float = 1.0, arch: float = 0.004) -> np.ndarray:
    """0..1 per texel: eyebrows, an arched band above each eye tapering towards the temple.

    Parameters
    ----------
    bake : SurfaceBake
    thickness : float
        Multiplier on the nominal height (about 10 mm at the inner end, 4 mm at the tail).
    arch : float
        Rise of the arch above the ends (metres).
    """
    p, m = bake.pos, bake.landmarks
    out = np.zeros(len(p))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        inner, outer, centre = m[f"{side}_eye_inner"], m[f"{side}_eye_outer"], m[f"{side}_eye_centre"]
        x0, x1 = sign * inner[0] - 0.004, sign * outer[0] + 0.009  # along the brow, lateral > 0
        t = (sign * p[:, 0] - x0) / (x1 - x0)  # 0 at the inner end, 1 at the tail
        y_mid = centre[1] - 0.019 - arch * np.sin(np.pi * np.clip(t, 0, 1) ** 0.8) + 0.004 * np.clip(t, 0, 1) ** 2
        half_h = 0.5 * thickness * (0.010 - 0.006 * np.clip(t, 0, 1))
        along = smoothstep(-0.08, 0.05, t) * smoothstep(1.05, 0.9, t)
        across = smoothstep(half_h + 0.0015, half_h - 0.0015, np.abs(p[:, 1] - y_mid))
        front = smoothstep(centre[2] + 0.012, centre[2], p[:, 2])
        out = np.maximum(out, along * across * front)
    return out


def _paint_brows(bake: SurfaceBake, ident: HeadIdentity, rgb: np.ndarray, hair_rgb: np.ndarray, seed: int):
    p = bake.pos
    # Brows are darker than light head hair (and do not go grey with the head hair).
    brow_rgb = 0.4 * hair_rgb + 0.6 * _rgb((0.025, 0.017, 0.011))
    # Brow hairs lie mostly sideways: long features along x, thin across.
    hairs = smoothstep(-0.3, 0.4, noise.aniso_noise3(p, (0.004, 0.0005, 0.0008), seed + 12))
    mask = brow_mask(bake, thickness=0.7 + 0.6 * ident.brow_density) * (0.5 + 0.5 * ident.brow_density)
    return _mix(rgb, brow_rgb * (0.7 + 0.6 * hairs)[:, None], mask * (0.55 + 0.45 * hairs))


def _paint_beard(bake: SurfaceBake, ident: HeadIdentity, rgb: np.ndarray, hair_rgb: np.ndarray, seed: int):
    mask = beard_mask(bake)
    dots = smoothstep(0.0, 0.5, noise.value_noise3(bake.pos, 0.0006, seed + 13))
    patchy = smoothstep(-0.8, 0.6, noise.fbm3(bake.pos, 0.01, 2, seed + 14))
    strength = 0.45 if ident.facial_hair == "stubble" else 0.9
    beard_rgb = hair_rgb * (0.7 + 0.5 * dots)[:, None]
    return _mix(rgb, beard_rgb, mask * patchy * strength * (0.5 + 0.5 * dots))


def shirt_albedo(bake: SurfaceBake, ident: HeadIdentity) -> np.ndarray:
    """Fabric texture (weave, folds, optional stripes or checks) as (H, W, 3) linear RGB."""
    return bake.tmap.to_image(np.clip(_shirt_rgb(bake.pos, ident), 0.0, 1.0).astype(np.float32))


def _shirt_rgb(p: np.ndarray, ident: HeadIdentity) -> np.ndarray:
    # A function of the template position, so the shirt runs on across the bust's edge into the body.
    seed = ident.texture_seed + 100
    rng = np.random.default_rng([seed, 3])
    col = _rgb(ident.shirt_color)
    weave = 0.06 * noise.fbm3(p, 0.0015, 2, seed + 1)
    folds = 0.10 * noise.fbm3(p, 0.04, 2, seed + 2)
    rgb = col * np.exp(weave + folds)[:, None]
    if ident.shirt_pattern != "plain":
        period = rng.uniform(0.008, 0.03)
        alt = _rgb(np.clip(np.asarray(ident.shirt_color) * rng.uniform(0.3, 0.7) + rng.uniform(0, 0.25, 3), 0, 1))
        stripe = smoothstep(-0.2, 0.2, np.sin(2 * np.pi * p[:, 1] / period))
        if ident.shirt_pattern == "checks":
            stripe = 0.5 * (stripe + smoothstep(-0.2, 0.2, np.sin(2 * np.pi * p[:, 0] / period)))
        rgb = _mix(rgb, alt * np.exp(weave)[:, None], stripe)
    return rgb


#: Trouser colours (linear RGB): denim, dark, grey, khaki, black.
TROUSER_COLOURS = ((0.05, 0.08, 0.16), (0.03, 0.03, 0.04), (0.18, 0.18, 0.18), (0.32, 0.26, 0.15), (0.015, 0.015, 0.02))
#: Shoe colours (linear RGB): black, brown, white, grey.
SHOE_COLOURS = ((0.02, 0.02, 0.02), (0.08, 0.04, 0.02), (0.6, 0.6, 0.58), (0.2, 0.2, 0.21))


def body_albedo(bake: SurfaceBake, ident: HeadIdentity) -> np.ndarray:
    """The body below the bust: the shirt (long or short sleeves), trousers, shoes and bare hands.

    Garments are painted by the skeleton's regions (``hands``, ``forearms``, ``legs``,
    ``feet``), so they follow each identity's proportions; the clothes are drawn from
    the identity's texture seed.
    """
    p, m = bake.pos, bake.masks
    seed = ident.texture_seed + 200
    rng = np.random.default_rng([ident.texture_seed, 61])
    short_sleeves = bool(rng.uniform() < 0.35)
    trousers = _rgb(TROUSER_COLOURS[int(rng.integers(len(TROUSER_COLOURS)))]) * rng.uniform(0.8, 1.25)
    shoes = _rgb(SHOE_COLOURS[int(rng.integers(len(SHOE_COLOURS)))])
    rgb = _shirt_rgb(p, ident)
    twill = 0.08 * noise.aniso_noise3(p, (0.004, 0.0008, 0.004), seed + 1) + 0.12 * noise.fbm3(p, 0.05, 2, seed + 2)
    rgb = _mix(rgb, trousers * np.exp(twill)[:, None], smoothstep(0.35, 0.65, m["legs"]))
    rgb = _mix(rgb, shoes * np.exp(0.1 * noise.fbm3(p, 0.02, 2, seed + 3))[:, None], smoothstep(0.3, 0.6, m["feet"]))
    skin = _rgb(skin_base_color(ident.skin_tone, ident.skin_redness)) * np.exp(
        0.08 * noise.fbm3(p, 0.01, 2, seed + 4))[:, None]
    bare = smoothstep(0.3, 0.6, m["hands"])
    if short_sleeves:
        bare = np.maximum(bare, smoothstep(0.2, 0.5, m["forearms"]))
    rgb = _mix(rgb, skin, bare)
    return bake.tmap.to_image(np.clip(rgb, 0.0, 1.0).astype(np.float32))


def hair_albedo(shape: tuple, ident: HeadIdentity) -> np.ndarray:
    """Strand texture for the hair shell: streaks along image columns (see :mod:`.hair`)."""
    h, w = shape
    rng = np.random.default_rng([ident.texture_seed, 21])
    # Fine strands (1 texel wide, long), strand clumps (a few texels), and slow
    # colour drift; v runs along the strands, so rows vary slowly.
    fine = noise.field2((h, w), (h / 24.0, 0.6), rng)
    clumps = noise.field2((h, w), (h / 12.0, 2.5), rng)
    drift = noise.field2((h, w), (h / 6.0, w / 24.0), rng)
    log_a = 0.45 * fine + 0.35 * clumps + 0.15 * drift
    col = _rgb(ident.hair_color).reshape(1, 1, 3)
    # Tips a little lighter (weathered), roots darker.
    v = 1.0 - (np.arange(h) + 0.5) / h
    along = (1.0 + 0.15 * smoothstep(0.8, 0.3, v))[:, None, None]
    out = col * np.exp(log_a)[..., None] * along
    return np.clip(out, 0.0, 1.0).astype(np.float32)


def glasses_albedo(shape: tuple, ident: HeadIdentity) -> np.ndarray:
    """Frame texture: the frame colour with faint mottling (tortoiseshell-like for brown frames)."""
    rng = np.random.default_rng([ident.texture_seed, 31])
    n = noise.field2(shape, (1.5, 1.5), rng)
    out = _rgb(ident.glasses_color).reshape(1, 1, 3) * np.exp(0.3 * n)[..., None]
    return np.clip(out, 0.0, 1.0).astype(np.float32)
