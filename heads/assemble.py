"""Assemble a renderable head (mesh parts, textures, landmarks) and pose it.

:func:`build_head` turns a :class:`~stereohead.heads.identity.HeadIdentity` into a
:class:`HeadAsset`: MakeHuman shape targets deform the cropped template bust,
eyeballs, hair and glasses are fitted to it, and procedural textures are painted.
Every identity at a given ``detail`` has the same parts, in the same order, with
the same vertex/face counts and texture shapes, so a renderer can load one scene
and update vertex positions and textures in place. Parts an identity lacks are
collapsed onto the neck pivot (inside the neck, zero-area triangles).

:func:`pose_head` rotates the head about the neck pivot (the head-frame origin),
blending the rotation along the neck so the shoulders stay put.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial.transform import Rotation

from stereohead.heads import makehuman as mh
from stereohead.heads import textures
from stereohead.heads.body import Posture, pose_body
from stereohead.heads.eyes import eye_albedo, fit_sphere, sphere_topology
from stereohead.heads.glasses import GlassesResolution, glasses_topology, glasses_vertices
from stereohead.heads.hair import HairResolution, hair_topology, hair_vertices, scalp_frame, style_params
from stereohead.heads.identity import HeadIdentity
from stereohead.heads.template import HeadTemplate, base_to_head, head_template

#: Names and order of the parts of every asset.
PART_NAMES = ("skin", "shirt", "eyes", "hair", "glasses", "body")
#: Parts skinned by the skeleton (their vertices are template rows); the others move with the head only.
SKINNED_PARTS = ("skin", "shirt", "body")

#: Landmarks every asset provides (head frame; "left" = the person's left, +x).
LANDMARK_NAMES = (
    "nose_tip", "left_eye_outer", "left_eye_inner", "right_eye_inner", "right_eye_outer", "head_centre", "chin",
    "left_eye_centre", "right_eye_centre", "left_ear", "right_ear", "crown", "mouth_left", "mouth_right",
    "nose_bridge", "neck_pivot",
)


@dataclass(frozen=True)
class DetailSpec:
    """Resolutions of one detail level."""

    skin_tex: int
    shirt_tex: int
    eye_tex: tuple
    hair_tex: tuple
    glasses_tex: tuple
    eye_lat: int
    eye_lon: int
    hair: HairResolution
    glasses: GlassesResolution


DETAILS = {
    "full": DetailSpec(512, 256, (256, 256), (512, 512), (16, 16), 24, 32,
                       HairResolution(64, 28, 10, 12), GlassesResolution(36, 10, 16, 6)),
    "test": DetailSpec(128, 64, (64, 64), (64, 64), (8, 8), 10, 12,
                       HairResolution(32, 12, 6, 6), GlassesResolution(16, 4, 6, 4)),
}

#: Principled-BSDF (roughness, specular, flatness) per part. Skin: IOR ~1.4 (F0 ~ 0.028,
#: specular = F0 / 0.08 = 0.35), rough enough for broad, soft highlights rather than the
#: glints of a polished surface, and half way to the principled BSDF's Hanrahan-Krueger subsurface
#: lobe: Mitsuba 3 has no subsurface plugin, and light spreading under real skin softens the
#: shading terminator that a plain diffuse lobe draws hard. Eyes: wet and glossy; fabric: matte.
MATERIALS = {
    "skin": (0.6, 0.35, 0.5),
    "shirt": (0.85, 0.2, 0.0),
    "body": (0.8, 0.25, 0.0),
    "eyes": (0.05, 0.5, 0.0),
    "hair": (0.5, 0.35, 0.0),
    "glasses": (0.25, 0.5, 0.0),
}


@dataclass
class MeshPart:
    """One renderable mesh with its texture and pose weights (see module docstring).

    Attributes
    ----------
    name : str
    vertices : (N, 3) float32
        Head frame, metres, neutral (zero) pose.
    faces : (M, 3) int32
        Counter-clockwise seen from outside (outward normals).
    uv : (N, 2) float32
        Texture coordinates, v = 0 at the bottom row of ``albedo`` (image row = (1 - v) * H).
    albedo : (H, W, 3) float32
        Linear RGB in [0, 1].
    roughness, specular : float
        Principled-BSDF parameters.
    head_weight : (N,) float32
        1 = moves rigidly with the head, 0 = stays with the torso.
    head_faces : (M,) bool
        Triangle belongs to the head for the ground-truth head mask.
    flatness : float
        Principled-BSDF blend from the diffuse lobe (0) to its subsurface approximation (1).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    albedo: np.ndarray
    roughness: float
    specular: float
    head_weight: np.ndarray
    head_faces: np.ndarray
    flatness: float = 0.0

    def mitsuba_texcoords(self) -> np.ndarray:
        """UVs to assign directly to a Mitsuba mesh's ``vertex_texcoords`` with ``mi.Bitmap(albedo)``.

        :attr:`uv` follows the OBJ convention (v = 0 at the bottom row of
        ``albedo``). Mitsuba 3.9.1 reads texcoords set through ``mi.traverse`` /
        ``mi.Mesh`` with v = 0 at the *top* row of a bitmap made from a numpy array
        (its OBJ loader flips v on import instead), so v is flipped here. Checked
        by a render in ``tests/test_heads.py``.
        """
        return np.column_stack([self.uv[:, 0], 1.0 - self.uv[:, 1]]).astype(np.float32)

    def vertex_normals(self, vertices: np.ndarray | None = None) -> np.ndarray:
        """Area-weighted unit vertex normals, smooth across UV seams.

        UV seams duplicate vertices (same position, different uv); normals
        computed per duplicate would show the seams as shading creases, so the
        duplicates (identical neutral positions) share one normal here.

        Parameters
        ----------
        vertices : (N, 3) array, optional
            Posed positions of this part (default: the neutral ones).

        Returns
        -------
        (N, 3) float32
            Unit normals; (0, 0, 0) where a vertex has no area (collapsed parts).
        """
        v = np.asarray(self.vertices if vertices is None else vertices, dtype=np.float64)
        weld = getattr(self, "_weld", None)
        if weld is None:  # computed once per part: which rows are seam copies of each other
            _, weld = np.unique(self.vertices, axis=0, return_inverse=True)
            weld = weld.ravel()
            object.__setattr__(self, "_weld", weld)
        f = self.faces
        n_face = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])  # length = 2 x area
        corners = weld[f].ravel()  # bincount sums in a fixed order, like add.at, but several times faster
        size = int(weld.max()) + 1
        acc = np.stack([np.bincount(corners, np.repeat(n_face[:, c], 3), minlength=size) for c in range(3)], axis=1)
        n = acc[weld]
        length = np.linalg.norm(n, axis=1, keepdims=True)
        return np.divide(n, length, out=np.zeros_like(n), where=length > 1e-20).astype(np.float32)


@dataclass(frozen=True)
class Stature:
    """Heights that put a person's body on the floor or a seat (metres, head pivot above the support).

    Attributes
    ----------
    standing : float
        Head pivot above the soles, standing upright (:class:`~stereohead.heads.body.Posture` defaults).
    seated : float
        Head pivot above the seat, seated with thighs level.
    """

    standing: float
    seated: float


@dataclass
class HeadAsset:
    """A built person: parts (fixed order :data:`PART_NAMES`), landmarks, joints and provenance.

    ``joints`` holds the skeleton's bone heads and tails, (2, B, 3), in the head
    frame at rest; ``stature`` how tall the person stands and sits.
    """

    identity: HeadIdentity
    parts: list
    landmarks: dict
    detail: str
    joints: np.ndarray
    stature: Stature

    @property
    def skeleton(self):
        """The template's :class:`~stereohead.heads.skeleton.SkeletonTemplate` (shared by all identities)."""
        return head_template().skeleton

    @property
    def skin_rows(self) -> dict:
        """Template rows of the vertices of each skinned part."""
        return _skinned_parts()[0]

    @property
    def skin_weights(self) -> dict:
        """Skinning weights (N, B) of the vertices of each skinned part (rows of :attr:`skin_rows`)."""
        return _skinned_parts()[1]

    def part(self, name: str) -> MeshPart:
        """The part called ``name``."""
        for p in self.parts:
            if p.name == name:
                return p
        raise KeyError(name)


@lru_cache(maxsize=1)
def _skinned_parts() -> tuple[dict, dict]:
    # Shared by every identity: gathered once, not per posed sample.
    t = head_template()
    rows = {name: getattr(t, name).src for name in SKINNED_PARTS}
    return rows, {name: t.skeleton.weights[r] for name, r in rows.items()}


@dataclass
class PosedHead:
    """Posed vertex positions (per part, same order as :attr:`HeadAsset.parts`) and landmarks."""

    vertices: list
    landmarks: dict


@lru_cache(maxsize=None)
def _target_on_template(name: str) -> tuple[np.ndarray, np.ndarray]:
    # A target's offsets restricted to the template's vertices (others are cropped away).
    t = head_template()
    idx, delta = mh.read_target(name)
    rows = t.rows_of(idx)
    ok = rows >= 0
    return rows[ok], delta[ok].astype(np.float64)


def identity_positions(identity: HeadIdentity, template: HeadTemplate | None = None) -> np.ndarray:
    """Template vertices deformed by the identity's targets, in the identity's head frame (metres).

    The bust is then scaled uniformly about the neck pivot so that the chin-to-crown
    distance equals ``identity.head_height`` (MakeHuman heads come out too small
    and too spread in size once random targets are applied).

    Returns
    -------
    (S, 3) float64
        One row per :attr:`HeadTemplate.sub_index`; the origin is the identity's neck pivot.
    """
    t = template or head_template()
    pos = t.base_sub.copy()
    for name, w in identity.shape.items():
        rows, delta = _target_on_template(name)
        pos[rows] += w * delta
    pivot = pos[t.pivot_set].mean(axis=0)
    head = base_to_head(pos, pivot)
    height = head[t.landmark_sets["chin"], 1].mean() - head[t.landmark_sets["crown"], 1].mean()
    return head * (float(identity.head_height) / height)


def _landmarks(t: HeadTemplate, pos: np.ndarray) -> dict:
    out = {}
    for name, rows in t.landmark_sets.items():
        if name == "nose_tip":
            # Pronasale: the most forward (-z) vertex near the template's nose tip.
            out[name] = pos[rows[np.argmin(pos[rows, 2])]].copy()
        else:
            out[name] = pos[rows].mean(axis=0)
    out["head_centre"] = 0.5 * (out["left_ear"] + out["right_ear"])
    out["neck_pivot"] = np.zeros(3)
    return {k: out[k] for k in LANDMARK_NAMES}


def build_head(identity: HeadIdentity, detail: str = "full") -> HeadAsset:
    """Build the renderable head of an identity.

    Parameters
    ----------
    identity : HeadIdentity
    detail : {'full', 'test'}
        'full' for rendering; 'test' uses smaller textures and coarser generated
        parts (hair, eyes, glasses) for fast tests. The skin mesh is the same.

    Returns
    -------
    HeadAsset
        Parts in the order of :data:`PART_NAMES`, neutral pose, head frame.
    """
    if detail not in DETAILS:
        raise ValueError(f"detail must be one of {sorted(DETAILS)}, not {detail!r}")
    spec = DETAILS[detail]
    t = head_template()
    pos = identity_positions(identity, t)
    marks = _landmarks(t, pos)
    hidden = marks["neck_pivot"]  # inside the neck: where absent parts collapse

    parts = [_surface_part(t, "skin", pos, identity, spec), _surface_part(t, "shirt", pos, identity, spec)]

    # Eyeballs: spheres fitted to MakeHuman's (deformed) eye helpers.
    faces1, uv1, dirs = sphere_topology(spec.eye_lat, spec.eye_lon)
    eye_verts, radii = [], []
    for rows in t.eye_sets:
        c, r = fit_sphere(pos[rows])
        eye_verts.append(c + r * dirs)
        radii.append(r)
    n1 = len(dirs)
    rng_eye = np.random.default_rng([identity.texture_seed, 41])
    parts.append(_generated_part(
        "eyes", np.concatenate(eye_verts), np.concatenate([faces1, faces1 + n1]), np.concatenate([uv1, uv1]),
        eye_albedo(spec.eye_tex, np.asarray(identity.eye_color), rng_eye)))

    skin = parts[0]
    head_pts = skin.vertices[skin.head_weight > 0.99].astype(np.float64)
    torso_pts = np.concatenate([skin.vertices[skin.head_weight < 0.05], parts[1].vertices]).astype(np.float64)
    torso_pts = torso_pts[torso_pts[:, 1] < marks["chin"][1] + 0.25]

    # Hair shell.
    hp = style_params(identity.hair_style, identity.hair_length, identity.hair_volume, identity.hair_fringe)
    rng_hair = np.random.default_rng([identity.texture_seed, 51])
    hair_v = hair_vertices(spec.hair, hp, scalp_frame(marks), identity.hairline_recession, head_pts, torso_pts,
                           rng_hair, hidden)
    hair_f, hair_uv = hair_topology(spec.hair)
    parts.append(_generated_part("hair", hair_v, hair_f, hair_uv, textures.hair_albedo(spec.hair_tex, identity)))

    # Glasses (collapsed when the identity wears none).
    gl_f, gl_uv = glasses_topology(spec.glasses)
    if identity.glasses:
        gl_v = glasses_vertices(spec.glasses, marks, float(np.mean(radii)), head_pts, identity.glasses_frame)
    else:
        gl_v = np.tile(hidden.astype(np.float32), (len(gl_uv), 1))
    parts.append(_generated_part("glasses", gl_v, gl_f, gl_uv, textures.glasses_albedo(spec.glasses_tex, identity)))
    parts.append(_surface_part(t, "body", pos, identity, spec))

    joints = np.stack(t.skeleton.joints(pos))
    asset = HeadAsset(identity=identity, parts=parts, landmarks=marks, detail=detail, joints=joints,
                      stature=Stature(0.0, 0.0))
    asset.stature = _stature(asset)
    return asset


def _stature(asset: HeadAsset) -> Stature:
    # Lowest sole point standing; lowest point of the buttocks and thighs seated (y is down).
    still = PosedHead(vertices=[p.vertices for p in asset.parts], landmarks=asset.landmarks)
    body = PART_NAMES.index("body")
    standing = pose_body(asset, still, Posture(), np.eye(3))[body]
    seated = pose_body(asset, still, Posture("seated", hip_flexion=(90.0, 90.0), knee_flexion=(90.0, 90.0),
                                             elbow_flexion=(60.0, 60.0)), np.eye(3))[body]
    sk = asset.skeleton
    thigh = [sk.index(n) for n in ("pelvis", "thigh_l", "thigh_r")]
    seat_rows = asset.skin_weights["body"][:, thigh].sum(axis=1) > 0.9
    return Stature(standing=float(standing[:, 1].max()), seated=float(seated[seat_rows, 1].max()))


def _surface_part(t: HeadTemplate, name: str, pos: np.ndarray, identity: HeadIdentity, spec: DetailSpec) -> MeshPart:
    sp = getattr(t, name)
    size = spec.shirt_tex if name == "shirt" else spec.skin_tex
    bake = textures.surface_bake(name, size)
    paint = {"skin": textures.skin_albedo, "shirt": textures.shirt_albedo, "body": textures.body_albedo}[name]
    albedo = paint(bake, identity)
    rough, spec_, flat = MATERIALS[name]
    return MeshPart(
        name=name,
        vertices=pos[sp.src].astype(np.float32),
        faces=sp.faces.copy(),
        uv=sp.uv.copy(),
        albedo=albedo,
        roughness=rough,
        specular=spec_,
        head_weight=sp.head_weight.copy(),
        head_faces=sp.head_faces.copy(),
        flatness=flat,
    )


def _generated_part(name: str, verts: np.ndarray, faces: np.ndarray, uv: np.ndarray, albedo: np.ndarray) -> MeshPart:
    # Eyes, hair and glasses move rigidly with the head and all count as head.
    rough, spec_, flat = MATERIALS[name]
    return MeshPart(
        name=name,
        vertices=np.array(verts, dtype=np.float32),  # copies: topology arrays are cached
        faces=np.array(faces, dtype=np.int32),
        uv=np.array(uv, dtype=np.float32),
        albedo=albedo,
        roughness=rough,
        specular=spec_,
        head_weight=np.ones(len(verts), dtype=np.float32),
        head_faces=np.ones(len(faces), dtype=bool),
        flatness=flat,
    )


def pose_head(asset: HeadAsset, R: np.ndarray) -> PosedHead:
    """Rotate the head relative to the torso about the neck pivot.

    Parameters
    ----------
    asset : HeadAsset
    R : (3, 3) array
        Rotation of the head relative to the torso (e.g. from
        :func:`stereohead.pose.pose_to_matrix`). A vertex with head weight ``w`` is
        rotated about the origin by the rotation with the same axis and ``w``
        times the angle, so ``w = 1`` moves rigidly with the head and ``w = 0``
        stays put. Landmarks rotate rigidly.

    Returns
    -------
    PosedHead
        Vertex arrays in head-frame coordinates (same frame as the neutral asset).
    """
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"R must be 3x3, got shape {R.shape}")
    rotvec = Rotation.from_matrix(R).as_rotvec()
    angle = float(np.linalg.norm(rotvec))
    axis = rotvec / angle if angle > 1e-12 else np.array([0.0, 0.0, 1.0])
    Rf = R.astype(np.float32)
    out = []
    for part in asset.parts:
        v = part.vertices
        w = part.head_weight
        if angle <= 1e-12:
            out.append(v.copy())
            continue
        rigid = v @ Rf.T
        partial = (w > 0.0) & (w < 1.0)
        res = np.where((w >= 1.0)[:, None], rigid, v)
        if partial.any():
            res[partial] = _rodrigues(v[partial].astype(np.float64), axis, angle * w[partial].astype(np.float64))
        out.append(res.astype(np.float32, copy=False))
    marks = {k: R @ p for k, p in asset.landmarks.items()}
    return PosedHead(vertices=out, landmarks=marks)


def _rodrigues(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    # Per-vertex angle about one fixed axis: v cos a + (k x v) sin a + k (k.v)(1 - cos a).
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    kxv = np.cross(axis[None, :], v)
    kdv = (v @ axis)[:, None]
    return v * c + kxv * s + axis[None, :] * kdv * (1.0 - c)
