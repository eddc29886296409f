"""The Mitsuba view of a stereo scene: load once, update in place, render both views in one pass.

A :class:`StereoScene` holds one loaded Mitsuba scene with a fixed set of
triangle meshes and lights. Per frame only vertex positions, textures, light
positions and intensities and the camera poses change, through
``mi.traverse`` parameters: no ``load_dict`` per frame (it leaks memory, and
recompiles kernels). A ``batch`` sensor holding the two cameras renders the
stereo pair in one ``mi.render`` call: the film is the two views side by side.

Ground truth comes from casting one ray per pixel centre of the left camera in
OpenCV's pixel convention, so depth and mask line up exactly with the box-filtered
renders.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..rig import StereoRig

#: Mitsuba's camera looks along +z with +x to the left and +y up; OpenCV's has x right, y down.
_OPENCV_TO_MITSUBA_CAMERA = np.diag([-1.0, -1.0, 1.0, 1.0])


@dataclass
class Surface:
    """One triangle mesh of the scene, in world coordinates (metres).

    ``albedo`` is a linear-RGB texture (H, W, 3) addressed by ``uv`` (v = 0 at the
    bottom row of the array, Mitsuba's convention).
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    albedo: np.ndarray
    roughness: float = 0.6
    specular: float = 0.3
    smooth: bool = False  # shade with interpolated vertex normals (organic shapes) or flat (boxes, walls)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals, (N, 3) float32.

    Computed here rather than by Mitsuba because Mitsuba's parallel scatter-add
    sums in a varying order: the same positions gave normals differing in the
    last bit, and renders that were not bit-identical.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    idx = f.ravel()
    n = np.stack([np.bincount(idx, np.repeat(face_n[:, k], 3), minlength=len(v)) for k in range(3)], axis=1)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.where(length > 0, n / np.maximum(length, 1e-30), np.array([0.0, 0.0, 1.0]))
    return n.astype(np.float32)


@dataclass(frozen=True)
class LightSlot:
    """The shape of one light (its kind and spectrum); its placement and intensity change per frame."""

    name: str
    kind: str  # 'point' | 'area_rect'
    spectrum: tuple  # ((wavelength_nm, relative value), ...)


@dataclass
class _TextureState:
    key: object = None


def _spectrum_dict(spectrum: tuple) -> dict:
    return {"type": "spectrum", "value": [(float(w), float(v)) for w, v in spectrum]}


class StereoScene:
    """A Mitsuba scene for one rig, one mesh layout and one light layout.

    Parameters
    ----------
    mi : module
        The mitsuba module, with a variant set (see :func:`~stereohead.render.mitsuba_env.load_mitsuba`).
    rig : StereoRig
        Intrinsics and baseline; the film holds both views side by side.
    surfaces : list of Surface
        Initial meshes. Their names, vertex and face counts and texture shapes are fixed from here on.
    lights : list of LightSlot
        The lights; place them with :meth:`update_lights`.
    max_depth : int
        Path length of the path tracer (3 = direct light plus one bounce).
    """

    def __init__(self, mi, rig: StereoRig, surfaces: list[Surface], lights: list[LightSlot], max_depth: int = 4):
        if abs(rig.fx - rig.fy) > 1e-6 * rig.fx:
            raise ValueError(f"Mitsuba's perspective camera needs square pixels; rig has fx={rig.fx}, fy={rig.fy}")
        import drjit as dr

        self.mi, self.dr, self.rig = mi, dr, rig
        self.surface_names = [s.name for s in surfaces]
        self._smooth = {s.name: (s.smooth, np.asarray(s.faces)) for s in surfaces}
        self.light_slots = list(lights)
        self._spectral = "spectral" in mi.variant()
        scene_dict: dict = {"type": "scene", "integrator": {"type": "path", "max_depth": max_depth}}
        right0 = np.eye(4)
        right0[:3, 3] = rig.second_camera_offset
        scene_dict["stereo"] = self._sensor_dict(np.eye(4), right0)
        self._meshes = {}
        for s in surfaces:
            mesh = self._make_mesh(s)
            self._meshes[s.name] = mesh
            scene_dict[s.name] = mesh
        for slot in self.light_slots:
            scene_dict[slot.name] = self._light_dict(slot)
        self.scene = mi.load_dict(scene_dict)
        self.params = mi.traverse(self.scene)
        self._light_base = {}
        for slot in self.light_slots:
            key = f"{slot.name}.intensity.value" if slot.kind == "point" else f"{slot.name}.emitter.radiance.value"
            if key not in self.params:
                raise RuntimeError(f"light parameter {key} not found; scene parameters: {list(self.params.keys())}")
            self._light_base[slot.name] = (key, type(self.params[key])(self.params[key]))
        self._texture_state = {s.name: _TextureState() for s in surfaces}
        self._shape_index = self._shape_ids()

    # -- construction ---------------------------------------------------------------------------
    def _sensor_dict(self, left_to_world: np.ndarray, right_to_world: np.ndarray) -> dict:
        mi, rig = self.mi, self.rig
        fov = math.degrees(2.0 * math.atan(rig.width / (2.0 * rig.fx)))

        def cam(to_world):
            return {
                "type": "perspective", "fov": fov, "fov_axis": "x",
                "principal_point_offset_x": self._pp_offset_x(), "principal_point_offset_y": self._pp_offset_y(),
                "near_clip": 0.05, "far_clip": 100.0,
                "to_world": mi.ScalarTransform4f(to_world @ _OPENCV_TO_MITSUBA_CAMERA),
            }

        return {
            "type": "batch", "left": cam(left_to_world), "right": cam(right_to_world),
            "film": {"type": "hdrfilm", "width": 2 * rig.width, "height": rig.height,
                     "rfilter": {"type": "box"}, "pixel_format": "rgb", "component_format": "float32"},
            "sampler": {"type": "multijitter", "sample_count": 16},
        }

    def _pp_offset_x(self) -> float:
        # OpenCV pixel centres sit at integers, Mitsuba's at +0.5; Mitsuba's offset is a fraction of the
        # film size, positive moving the principal point left/up (checked in tests/test_scene.py).
        return (self.rig.width / 2.0 - self.rig.cx - 0.5) / self.rig.width

    def _pp_offset_y(self) -> float:
        return (self.rig.height / 2.0 - self.rig.cy - 0.5) / self.rig.height

    def _texture_dict(self, albedo: np.ndarray) -> dict:
        return {"type": "bitmap", "bitmap": self.mi.Bitmap(np.ascontiguousarray(albedo, dtype=np.float32)),
                "raw": False, "filter_type": "bilinear", "wrap_mode": "repeat"}

    def _make_mesh(self, s: Surface):
        mi = self.mi
        props = mi.Properties()
        props["bsdf"] = mi.load_dict({
            "type": "principled", "base_color": self._texture_dict(s.albedo),
            "roughness": float(s.roughness), "specular": float(s.specular),
        })
        mesh = mi.Mesh(s.name, len(s.vertices), len(s.faces), props=props,
                       has_vertex_normals=s.smooth, has_vertex_texcoords=True)
        p = mi.traverse(mesh)
        p["vertex_positions"] = mi.Float(np.ascontiguousarray(s.vertices, dtype=np.float32).ravel())
        if s.smooth:
            p["vertex_normals"] = mi.Float(vertex_normals(s.vertices, s.faces).ravel())
        p["faces"] = mi.UInt32(np.ascontiguousarray(s.faces, dtype=np.uint32).ravel())
        p["vertex_texcoords"] = mi.Float(np.ascontiguousarray(s.uv, dtype=np.float32).ravel())
        p.update()
        return mesh

    def _light_dict(self, slot: LightSlot) -> dict:
        spectrum = _spectrum_dict(slot.spectrum)
        if slot.kind == "point":
            return {"type": "point", "position": [0.0, 0.0, -50.0], "intensity": spectrum}
        if slot.kind == "area_rect":
            return {"type": "rectangle", "to_world": self.mi.ScalarTransform4f().translate([0, 0, -50]),
                    "emitter": {"type": "area", "radiance": spectrum},
                    "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.8, 0.8, 0.8]}}}
        raise ValueError(f"unknown light kind {slot.kind!r} for light {slot.name!r} (expected 'point' or 'area_rect')")

    def _shape_ids(self) -> dict[int, int]:
        """Map Mitsuba's per-shape registry id to the index of our surface (lights' rectangles map to -1)."""
        dr, mi = self.dr, self.mi
        ids = {}
        for shape in self.scene.shapes():
            sid = int(np.array(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape)))[0])
            ids[sid] = self.surface_names.index(shape.id()) if shape.id() in self.surface_names else -1
        return ids

    # -- per-frame updates ------------------------------------------------------------------------
    def update_surfaces(self, vertices: dict[str, np.ndarray], albedo: dict[str, tuple[object, np.ndarray]] | None = None) -> None:
        """Move meshes and swap textures.

        ``albedo`` maps a surface name to ``(key, texture)``; the upload is skipped when ``key``
        equals the key of the texture already on that surface.
        """
        mi, p = self.mi, self.params
        for name, v in vertices.items():
            p[f"{name}.vertex_positions"] = mi.Float(np.ascontiguousarray(v, dtype=np.float32).ravel())
            smooth, faces = self._smooth[name]
            if smooth:
                p[f"{name}.vertex_normals"] = mi.Float(vertex_normals(v, faces).ravel())
        for name, (key, tex) in (albedo or {}).items():
            state = self._texture_state[name]
            if key is not None and key == state.key:
                continue
            p[f"{name}.bsdf.base_color.data"] = self._texture_tensor(tex)
            state.key = key

    def _texture_tensor(self, tex: np.ndarray):
        mi = self.mi
        tex = np.ascontiguousarray(tex, dtype=np.float32)
        if not self._spectral:
            return mi.TensorXf(tex)
        # Spectral variants store spectral-upsampling coefficients, not RGB: let a bitmap texture compute them.
        return mi.traverse(mi.load_dict(self._texture_dict(tex)))["data"]

    def update_lights(self, placements: dict[str, tuple[np.ndarray, float]]) -> None:
        """Place lights: name -> (position (3,) for points or to_world (4, 4) for rectangles, intensity scale)."""
        mi, p = self.mi, self.params
        for slot in self.light_slots:
            where, scale = placements[slot.name]
            if slot.kind == "point":
                p[f"{slot.name}.position"] = mi.Point3f(*np.asarray(where, dtype=np.float64).tolist())
            else:
                p[f"{slot.name}.to_world"] = mi.Transform4f(np.asarray(where, dtype=np.float64))
            key, base = self._light_base[slot.name]
            p[key] = base * float(scale)

    def update_cameras(self, left_to_world: np.ndarray, right_to_world: np.ndarray) -> None:
        mi, p = self.mi, self.params
        p["stereo.left.to_world"] = mi.Transform4f(np.asarray(left_to_world) @ _OPENCV_TO_MITSUBA_CAMERA)
        p["stereo.right.to_world"] = mi.Transform4f(np.asarray(right_to_world) @ _OPENCV_TO_MITSUBA_CAMERA)
        self._left_to_world = np.asarray(left_to_world, dtype=np.float64)

    def commit(self) -> None:
        """Apply all pending updates (one ``params.update()`` per frame)."""
        self.params.update()

    # -- outputs ----------------------------------------------------------------------------------
    def render(self, seed: int, spp: int) -> tuple[np.ndarray, np.ndarray]:
        """Render the pair; returns left and right (H, W, 3) float32 linear RGB radiance."""
        image = np.array(self.mi.render(self.scene, seed=int(seed), spp=int(spp)), dtype=np.float32)
        w = self.rig.width
        return image[:, :w], image[:, w:]

    def cast_ground_truth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One ray per left-camera pixel centre.

        Returns
        -------
        depth : (H, W) float32
            z in the left camera frame, metres; NaN where the ray leaves the scene.
        surface : (H, W) int16
            Index into the scene's surfaces of the surface hit, -1 for lights or nothing.
        triangle : (H, W) int32
            Triangle index within that surface.
        """
        mi, dr, rig = self.mi, self.dr, self.rig
        u, v = np.meshgrid(np.arange(rig.width, dtype=np.float64), np.arange(rig.height, dtype=np.float64))
        d_cam = np.stack([(u - rig.cx) / rig.fx, (v - rig.cy) / rig.fy, np.ones_like(u)], -1).reshape(-1, 3)
        d_cam /= np.linalg.norm(d_cam, axis=1, keepdims=True)
        R, origin = self._left_to_world[:3, :3], self._left_to_world[:3, 3]
        d_world = (d_cam @ R.T).astype(np.float32)
        o = np.broadcast_to(origin.astype(np.float32), d_world.shape)
        ray = mi.Ray3f(mi.Point3f(np.ascontiguousarray(o.T)), mi.Vector3f(np.ascontiguousarray(d_world.T)))
        si = self.scene.ray_intersect(ray)
        t = np.array(si.t, dtype=np.float64)
        sid = np.array(dr.reinterpret_array(mi.UInt32, si.shape), dtype=np.int64)
        prim = np.array(si.prim_index, dtype=np.int32)
        hit = np.isfinite(t)
        depth = np.where(hit, t * d_cam[:, 2], np.nan).astype(np.float32)
        lut_keys = np.array(sorted(self._shape_index), dtype=np.int64)
        lut_vals = np.array([self._shape_index[k] for k in lut_keys], dtype=np.int16)
        pos = np.clip(np.searchsorted(lut_keys, sid), 0, len(lut_keys) - 1)
        surface = np.where(hit & (lut_keys[pos] == sid), lut_vals[pos], -1).astype(np.int16)
        shape = (rig.height, rig.width)
        return depth.reshape(shape), surface.reshape(shape), prim.reshape(shape)
