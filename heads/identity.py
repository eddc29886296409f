"""Random head identities: everything that makes one synthetic person, drawn from an id.

An identity is a plain, JSON-able record (``dataclasses.asdict`` gives a dict of
numbers, strings, tuples and a dict) so datasets can store it next to each frame.
:func:`sample_identity` draws it deterministically from the integer id alone.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from stereohead.heads import makehuman as mh

#: Salt of the identity random stream (change it and every identity changes).
IDENTITY_SEED_SALT = 0x5E7E0EAD

#: Hair styles, fixed order (the hair mesh has one topology for all of them).
HAIR_STYLES = ("bald", "buzz", "short", "medium", "long", "ponytail")
#: Style probabilities for a mostly-male and a mostly-female figure.
_STYLE_P_MALE = (0.12, 0.20, 0.40, 0.15, 0.08, 0.05)
_STYLE_P_FEMALE = (0.00, 0.03, 0.15, 0.27, 0.35, 0.20)

#: Natural hair colours, linear RGB, roughly from black to blond, then red, grey.
HAIR_PALETTE = {
    "black": (0.012, 0.010, 0.009),
    "dark_brown": (0.035, 0.020, 0.012),
    "brown": (0.090, 0.052, 0.028),
    "light_brown": (0.190, 0.120, 0.065),
    "blond": (0.420, 0.300, 0.160),
    "auburn": (0.200, 0.060, 0.025),
    "grey": (0.300, 0.290, 0.280),
}
#: Iris colours, linear RGB.
EYE_PALETTE = {
    "dark_brown": (0.030, 0.014, 0.006),
    "brown": (0.080, 0.040, 0.015),
    "hazel": (0.110, 0.085, 0.030),
    "green": (0.070, 0.110, 0.045),
    "blue": (0.080, 0.140, 0.230),
    "grey": (0.130, 0.150, 0.160),
}
#: Linear-RGB skin albedo at the ends of the tone continuum (measured-skin range). Skin of every
#: tone is a warm orange-red (CIELAB hue about 50 degrees, its green and blue well below its red,
#: like the ColorChecker's skin patches); a green and blue closer to the red rendered faces gray
#: beside real ones.
SKIN_DARK = (0.105, 0.048, 0.031)
SKIN_LIGHT = (0.70, 0.38, 0.28)

#: Suffix pairs of MakeHuman's two-sided modifiers (negative, positive).
_OPPOSITE = {
    "decr": "incr", "down": "up", "in": "out", "backward": "forward",
    "concave": "convex", "compress": "uncompress", "pointed": "triangle", "square": "round",
}


@dataclass(frozen=True)
class HeadIdentity:
    """One synthetic person. All fields are plain JSON-able values.

    Attributes
    ----------
    identity_id : int
    shape : dict of str to float
        MakeHuman target (``region/name``, relative to ``targets/``) to weight,
        macro targets included; only non-zero weights are listed.
    skin_tone : float
        0 = darkest .. 1 = lightest (continuum between :data:`SKIN_DARK` and :data:`SKIN_LIGHT`).
    hair_style : str
        One of :data:`HAIR_STYLES`.
    hair_color, eye_color : tuple of 3 float
        Linear RGB.
    glasses : bool
    gender, age, muscle, body_weight : float
        MakeHuman macro sliders (0..1; ``age`` 0 = 25 years, 1 = 90 years).
    race : tuple of 3 float
        MakeHuman african/asian/caucasian shape mix (shape only; the skin tone is independent).
    skin_redness : float
        -1 (olive) .. 1 (ruddy) hue shift of the skin.
    freckles : float
        0..1 freckle density.
    brow_density : float
        0..1, how dark and full the eyebrows are.
    facial_hair : str
        'none', 'stubble' or 'beard' (painted into the skin texture).
    hair_length : float
        Multiplier on the style's nominal length.
    hair_fringe : bool
        Whether medium/long hair has a fringe over the forehead.
    hair_volume : float
        Multiplier on the style's nominal thickness.
    hairline_recession : float
        0..1, how far the temples recede.
    glasses_frame : tuple of 3 float
        (width scale, height scale, tube radius in metres).
    glasses_color : tuple of 3 float
        Linear RGB of the (dark) frame.
    shirt_color : tuple of 3 float
        Linear RGB.
    shirt_pattern : str
        'plain', 'stripes' or 'checks'.
    texture_seed : int
        Seed of the procedural textures.
    head_height : float
        Chin (menton) to crown distance in metres; :func:`~stereohead.heads.assemble.build_head`
        scales the whole bust uniformly about the neck pivot to match it, so the
        shape targets set proportions and this sets size (adult anthropometry).
    """

    identity_id: int
    shape: dict = field(default_factory=dict)
    skin_tone: float = 0.5
    hair_style: str = "short"
    hair_color: tuple = HAIR_PALETTE["brown"]
    eye_color: tuple = EYE_PALETTE["brown"]
    glasses: bool = False
    gender: float = 0.5
    age: float = 0.0
    muscle: float = 0.5
    body_weight: float = 0.5
    race: tuple = (1 / 3, 1 / 3, 1 / 3)
    skin_redness: float = 0.0
    freckles: float = 0.0
    brow_density: float = 0.6
    facial_hair: str = "none"
    hair_length: float = 1.0
    hair_fringe: bool = False
    hair_volume: float = 1.0
    hairline_recession: float = 0.0
    glasses_frame: tuple = (1.0, 1.0, 0.0022)
    glasses_color: tuple = (0.02, 0.02, 0.02)
    shirt_color: tuple = (0.2, 0.2, 0.2)
    shirt_pattern: str = "plain"
    texture_seed: int = 0
    head_height: float = 0.225


@lru_cache(maxsize=1)
def shape_modifiers() -> tuple:
    """MakeHuman face/head modifiers as ``(key, negative_target, positive_target, sigma)``.

    Two-sided sliders pair a ``...-decr`` with its ``...-incr`` target (and
    down/up, in/out, ...); one-sided targets have ``negative_target=None``. Left
    and right versions of a modifier stay separate entries; :func:`sample_identity`
    ties them so faces come out near-symmetric. Sorted, so sampling is stable.
    """
    names = [n for region in mh.SHAPE_REGIONS for n in mh.list_targets(region)]
    inverse = {v: k for k, v in _OPPOSITE.items()}
    pairs: dict = {}
    for n in names:
        region, stem = n.split("/", 1)
        base, _, suffix = stem.rpartition("-")
        if suffix in _OPPOSITE:
            pairs.setdefault(f"{region}/{base}:{suffix}", {})["neg"] = n
        elif suffix in inverse:
            pairs.setdefault(f"{region}/{base}:{inverse[suffix]}", {})["pos"] = n
        else:
            pairs[f"{n}:single"] = {"pos": n}
    out = []
    for key in sorted(pairs):
        p = pairs[key]
        if "pos" not in p:  # a lone negative: treat as one-sided
            p = {"pos": p["neg"]}
        out.append((key, p.get("neg"), p["pos"], _modifier_sigma(key)))
    return tuple(out)


def _modifier_sigma(key: str) -> float:
    # Translations and "measure" sliders move whole features: keep them gentle.
    # The rest spans MakeHuman's slider range at about +-0.6 (2 sigma).
    region, rest = key.split("/", 1)
    if "-trans:in" in key and not rest.startswith(("l-", "r-")):
        # Sideways shifts of midline features (nose, mouth, whole head) make faces lopsided.
        return 0.03
    if "-trans" in key or "measure-" in key:
        return 0.15
    if ":single" in key:
        return 0.25
    if "head-age" in key or "neck-double" in key or "head-fat" in key or "head-scale" in key:
        return 0.2
    return 0.3


def _side_free_key(key: str) -> str:
    region, rest = key.split("/", 1)
    return f"{region}/{rest[2:]}" if rest.startswith(("l-", "r-")) else key


def _sample_shape(rng: np.random.Generator) -> dict:
    weights: dict = {}
    shared: dict = {}
    for key, neg, pos, sigma in shape_modifiers():
        base = _side_free_key(key)
        if base not in shared:
            shared[base] = rng.normal(0.0, sigma)
        # Faces are near-symmetric: left and right share a value plus a little asymmetry.
        value = shared[base] + (rng.normal(0.0, 0.04) if base != key else 0.0)
        if neg is None:
            value = abs(value) if rng.uniform() < 0.5 else 0.0  # one-sided: often absent
        value = float(np.clip(value, -0.8, 0.8))
        if value > 1e-4:
            weights[pos] = value
        elif value < -1e-4 and neg is not None:
            weights[neg] = -value
    return weights


def _mix_palette(palette: dict, probs: np.ndarray, rng: np.random.Generator) -> tuple:
    # Draw a palette entry, then blend a little towards a neighbour for a continuum.
    keys = list(palette)
    i = int(rng.choice(len(keys), p=probs / probs.sum()))
    j = int(np.clip(i + rng.choice([-1, 1]), 0, len(keys) - 1))
    t = rng.uniform(0.0, 0.35)
    a, b = np.asarray(palette[keys[i]]), np.asarray(palette[keys[j]])
    return tuple(float(x) for x in (1 - t) * a + t * b)


def skin_base_color(tone: float, redness: float = 0.0) -> np.ndarray:
    """Mean linear-RGB skin albedo for a tone in 0..1 and a redness in -1..1.

    Interpolates between :data:`SKIN_DARK` and :data:`SKIN_LIGHT` in square-root
    space (closer to perceptual spacing than linear RGB, so mid tones are not all
    light), then tilts the hue: redness > 0 raises red against green/blue.
    """
    t = float(np.clip(tone, 0.0, 1.0))
    rgb = ((1 - t) * np.sqrt(SKIN_DARK) + t * np.sqrt(SKIN_LIGHT)) ** 2
    tilt = np.array([1.0 + 0.08 * redness, 1.0 - 0.03 * redness, 1.0 - 0.06 * redness])
    return np.clip(rgb * tilt, 0.0, 1.0)


def sample_identity(identity_id: int) -> HeadIdentity:
    """Draw the identity with this id (deterministic: same id, same person).

    Parameters
    ----------
    identity_id : int
        Non-negative.
    """
    if int(identity_id) < 0:
        raise ValueError(f"identity_id must be >= 0, got {identity_id}")
    rng = np.random.default_rng([int(identity_id), IDENTITY_SEED_SALT])
    male = rng.uniform() < 0.5
    gender = float(rng.uniform(0.65, 1.0) if male else rng.uniform(0.0, 0.35))
    age = float(rng.uniform(0.0, 1.0) ** 1.6 * 0.6)  # mostly 25-50 years, some older
    muscle = float(rng.uniform(0.3, 0.7))
    body_weight = float(rng.uniform(0.25, 0.8))
    race = tuple(float(x) for x in rng.dirichlet([0.6, 0.6, 0.6]))
    shape = _sample_shape(rng)
    shape.update(mh.macro_target_weights(gender, age, muscle, body_weight, race))

    skin_tone = float(rng.uniform(0.0, 1.0))
    skin_redness = float(np.clip(rng.normal(0.0, 0.45), -1, 1))
    freckles = float(rng.uniform(0, 1) ** 2 * (0.3 + 0.7 * skin_tone) if rng.uniform() < 0.35 else 0.0)

    style_p = np.asarray(_STYLE_P_MALE if male else _STYLE_P_FEMALE, dtype=np.float64)
    if age < 0.15:  # young adults rarely bald
        style_p[0] *= 0.2
    hair_style = HAIR_STYLES[int(rng.choice(len(HAIR_STYLES), p=style_p / style_p.sum()))]
    # Darker skin goes with darker hair and eyes (more melanin); not a hard rule.
    dark = 1.0 - skin_tone
    hair_p = np.array([1.0 + 4 * dark, 1.5 + 2 * dark, 1.5, 1.0 * skin_tone, 0.8 * skin_tone**2, 0.3 * skin_tone, 0.0])
    hair_color = np.asarray(_mix_palette(HAIR_PALETTE, hair_p, rng))
    grey = float(np.clip((age - 0.2) * 2.0, 0, 1) * rng.uniform(0.3, 1.0))
    hair_color = tuple(float(x) for x in (1 - grey) * hair_color + grey * np.asarray(HAIR_PALETTE["grey"]))
    eye_p = np.array([1 + 3 * dark, 2.0, 0.8, 0.6 * skin_tone, 1.0 * skin_tone**1.5, 0.4 * skin_tone])
    eye_color = _mix_palette(EYE_PALETTE, eye_p, rng)

    glasses = bool(rng.uniform() < 0.3)
    glasses_frame = (float(rng.uniform(0.9, 1.15)), float(rng.uniform(0.75, 1.15)), float(rng.uniform(0.0016, 0.0032)))
    frame_base = [(0.015, 0.015, 0.015), (0.05, 0.025, 0.012), (0.04, 0.04, 0.045), (0.02, 0.015, 0.03)]
    glasses_color = frame_base[int(rng.integers(len(frame_base)))]

    hue = rng.uniform(0, 1)
    sat = rng.uniform(0.0, 0.8)
    val = rng.uniform(0.03, 0.6)
    shirt_color = tuple(float(x) for x in _hsv_to_rgb(hue, sat, val))
    shirt_pattern = ("plain", "stripes", "checks")[int(rng.choice(3, p=[0.5, 0.3, 0.2]))]

    facial_hair = "none"
    if male:
        facial_hair = ("none", "stubble", "beard")[int(rng.choice(3, p=[0.55, 0.3, 0.15]))]

    return HeadIdentity(
        identity_id=int(identity_id),
        shape={k: float(v) for k, v in sorted(shape.items())},
        skin_tone=skin_tone,
        hair_style=hair_style,
        hair_color=hair_color,
        eye_color=tuple(float(x) for x in eye_color),
        glasses=glasses,
        gender=gender,
        age=age,
        muscle=muscle,
        body_weight=body_weight,
        race=race,
        skin_redness=skin_redness,
        freckles=freckles,
        brow_density=float(rng.uniform(0.3, 1.0) * (0.8 + 0.4 * gender) / 1.2),
        facial_hair=facial_hair,
        hair_length=float(rng.uniform(0.8, 1.25)),
        hair_fringe=bool(rng.uniform() < 0.45),
        hair_volume=float(rng.uniform(0.7, 1.3)),
        hairline_recession=float(rng.uniform(0, 1) * gender * min(1.0, 0.3 + 2 * age)),
        glasses_frame=glasses_frame,
        glasses_color=glasses_color,
        shirt_color=shirt_color,
        shirt_pattern=shirt_pattern,
        texture_seed=int(rng.integers(0, 2**31 - 1)),
        # Menton-vertex head height, adults: about 21.8 +- 0.8 cm (women) and
        # 23.2 +- 0.9 cm (men), after ANSUR-style surveys.
        head_height=float(np.clip(rng.normal(0.218 + 0.014 * gender, 0.0085), 0.20, 0.255)),
    )


def _hsv_to_rgb(h: float, s: float, v: float) -> np.ndarray:
    # Linear RGB from HSV; used only to spread shirt colours over the gamut.
    k = (np.array([5.0, 3.0, 1.0]) + h * 6.0) % 6.0
    return v - v * s * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)
