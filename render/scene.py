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
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from stereohead.rig import StereoRig

#: Mitsuba's camera looks along +z with +x to the left and +y up; OpenCV's has x right, y down.
_OPENCV_TO_MITSUBA_CAMERA = np.diag([-1.0, -1.0, 1.0, 1.0])
#: Textures kept on the device for reuse (the room's materials; heads come and go).
DEVICE_TEXTURE_CACHE = 32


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
    flatness: float = 0.0  # principled BSDF: 0 diffuse, 1 its subsurface approximation (softer shading)
    # (N, 3) unit vertex normals for smooth shading, None = flat facets. Supplied by the caller rather
    # than recomputed by Mitsuba, whose parallel scatter-add sums in a varying order: the same
    # positions gave normals differing in the last bit, and renders that were not bit-identical.
    normals: np.ndarray | None = None
    twosided: bool = False  # open meshes (a bust cut at the chest, hair strands) show their back faces
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)  # multiplies the albedo texture


@dataclass(frozen=True)
class Emitter:
    """One rectangular area light for a frame.

    ``to_world`` maps Mitsuba's rectangle ([-1, 1]^2 at z = 0, emitting towards +z) to the
    world; the spectral radiance is ``scale * values`` at ``wavelengths`` (nm), values being
    the relative spectrum named ``spectrum`` (the name keys a cache of its RGB conversion).
    """

    to_world: np.ndarray
    spectrum: str
    wavelengths: np.ndarray
    values: np.ndarray
    scale: float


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
    n_lights : int
        Number of area lights; place them with :meth:`update_lights`. All lights are
        interchangeable rectangles: Mitsuba orders emitters differently from one load to the next,
        and the order decides which light a random number samples, so each frame's lights go to
        the emitters in Mitsuba's order and the image does not depend on it.
    wavelengths : array
        The wavelength grid (nm) of every emitter spectrum (spectral variants update values on it).
    max_depth : int
        Path length of the path tracer (3 = direct light plus one bounce).
    emitter_samples : int or None
        None: the path tracer. A count: Mitsuba's ``direct`` integrator with that many light
        samples (and one BSDF sample, MIS-weighted) per camera sample; the same image in
        expectation as ``max_depth=2``, with less light-sampling noise per unit of time.
    aux : bool
        Also render each view's albedo and shading normal (:meth:`render` then keeps them in
        :attr:`last_aux`), what a denoiser such as Intel Open Image Denoise takes beside the image.
    """

    def __init__(self, mi, rig: StereoRig, surfaces: list[Surface], n_lights: int, wavelengths: np.ndarray,
                 max_depth: int = 2, emitter_samples: int | None = None, aux: bool = False):
        if abs(rig.fx - rig.fy) > 1e-6 * rig.fx:
            raise ValueError(f"Mitsuba's perspective camera needs square pixels; rig has fx={rig.fx}, fy={rig.fy}")
        import drjit as dr

        self.mi, self.dr, self.rig = mi, dr, rig
        self.surface_names = [s.name for s in surfaces]
        self._smooth = {s.name: s.normals is not None for s in surfaces}
        self._device_textures: OrderedDict = OrderedDict()
        self.light_names = [f"light_{k}" for k in range(n_lights)]
        self._wavelengths = np.asarray(wavelengths, dtype=np.float64)
        self._spectrum_rgb: dict = {}
        self._spectral = "spectral" in mi.variant()
        if emitter_samples is None:
            integrator = {"type": "path", "max_depth": max_depth}
        elif max_depth == 2:
            integrator = {"type": "direct", "emitter_samples": int(emitter_samples), "bsdf_samples": 1}
        else:
            raise ValueError(f"emitter_samples renders direct light only and needs max_depth 2, got {max_depth}")
        self.aux = bool(aux)
        if self.aux:  # albedo and shading normal beside the radiance, for a denoiser
            integrator = {"type": "aov", "aovs": "albedo:albedo,nn:sh_normal", "img": integrator}
        scene_dict: dict = {"type": "scene", "integrator": integrator}
        right0 = np.eye(4)
        right0[:3, 3] = rig.second_camera_offset
        scene_dict["stereo"] = self._sensor_dict(np.eye(4), right0)
        self._meshes = {}
        for s in surfaces:
            mesh = self._make_mesh(s)
            self._meshes[s.name] = mesh
            scene_dict[s.name] = mesh
        for name in self.light_names:
            scene_dict[name] = self._light_dict()
        # Serial loading: parallel loading orders shapes and emitters by completion time, and the
        # emitter order decides which light each random number samples (same mean, other noise).
        self.scene = mi.load_dict(scene_dict, parallel=False)
        self.params = mi.traverse(self.scene)
        order = [e.get_shape().id() if e.get_shape() is not None else e.id() for e in self.scene.emitters()]
        if sorted(order) != sorted(self.light_names):
            raise RuntimeError(f"scene emitters {order} do not match the light slots {self.light_names}")
        self._emitter_order = order
        self._texture_on_surface: dict[str, object] = {}  # (texture key, tint) shown by each surface
        self._shape_index = self._shape_ids()
        self._frame_rays = None
        self.view = rig

    # -- construction ---------------------------------------------------------------------------
    def _sensor_dict(self, left_to_world: np.ndarray, right_to_world: np.ndarray) -> dict:
        mi, rig = self.mi, self.rig
        fov = self._fov(rig)
        pp_x, pp_y = self._pp_offsets(rig)

        def cam(to_world):
            return {
                "type": "perspective", "fov": fov, "fov_axis": "x",
                "principal_point_offset_x": pp_x, "principal_point_offset_y": pp_y,
                "near_clip": 0.05, "far_clip": 100.0,
                "to_world": mi.ScalarTransform4f(to_world @ _OPENCV_TO_MITSUBA_CAMERA),
            }

        return {
            "type": "batch", "left": cam(left_to_world), "right": cam(right_to_world),
            "film": {"type": "hdrfilm", "width": 2 * rig.width, "height": rig.height,
                     "rfilter": {"type": "box"}, "pixel_format": "rgb", "component_format": "float32"},
            "sampler": {"type": "multijitter", "sample_count": 16},
        }

    @staticmethod
    def _pp_offsets(view: StereoRig) -> tuple[float, float]:
        # OpenCV pixel centres sit at integers, Mitsuba's at +0.5; Mitsuba's offset is a fraction of the
        # film size, positive moving the principal point left/up (checked in tests/test_scene.py).
        return ((view.width / 2.0 - view.cx - 0.5) / view.width,
                (view.height / 2.0 - view.cy - 0.5) / view.height)

    @staticmethod
    def _fov(view: StereoRig) -> float:
        return math.degrees(2.0 * math.atan(view.width / (2.0 * view.fx)))

    def _texture_dict(self, albedo: np.ndarray) -> dict:
        return {"type": "bitmap", "bitmap": self.mi.Bitmap(np.ascontiguousarray(albedo, dtype=np.float32)),
                "raw": False, "filter_type": "bilinear", "wrap_mode": "repeat"}

    def _make_mesh(self, s: Surface):
        mi = self.mi
        props = mi.Properties()
        bsdf = {
            "type": "principled", "base_color": self._texture_dict(s.albedo * np.asarray(s.tint, np.float32)),
            "roughness": float(s.roughness), "specular": float(s.specular),
        }
        if s.flatness:
            bsdf["flatness"] = float(s.flatness)
        props["bsdf"] = mi.load_dict({"type": "twosided", "bsdf": bsdf} if s.twosided else bsdf)
        mesh = mi.Mesh(s.name, len(s.vertices), len(s.faces), props=props,
                       has_vertex_normals=s.normals is not None, has_vertex_texcoords=True)
        p = mi.traverse(mesh)
        p["vertex_positions"] = mi.Float(np.ascontiguousarray(s.vertices, dtype=np.float32).ravel())
        if s.normals is not None:
            p["vertex_normals"] = mi.Float(np.ascontiguousarray(s.normals, dtype=np.float32).ravel())
        p["faces"] = mi.UInt32(np.ascontiguousarray(s.faces, dtype=np.uint32).ravel())
        p["vertex_texcoords"] = mi.Float(np.ascontiguousarray(s.uv, dtype=np.float32).ravel())
        p.update()
        return mesh

    def _light_dict(self) -> dict:
        flat = [(float(w), 1.0) for w in self._wavelengths]
        return {"type": "rectangle", "to_world": self.mi.ScalarTransform4f().translate([0, 0, -50]),
                "emitter": {"type": "area", "radiance": {"type": "spectrum", "value": flat}},
                "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.8, 0.8, 0.8]}}}

    def _shape_ids(self) -> dict[int, int]:
        """Map Mitsuba's per-shape registry id to the index of our surface (lights' rectangles map to -1)."""
        dr, mi = self.dr, self.mi
        ids = {}
        for shape in self.scene.shapes():
            sid = int(np.array(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape)))[0])
            ids[sid] = self.surface_names.index(shape.id()) if shape.id() in self.surface_names else -1
        return ids

    # -- per-frame updates ------------------------------------------------------------------------
    def update_surfaces(self, surfaces: list[Surface], texture_keys: dict[str, object]) -> None:
        """Move meshes (positions, texture coordinates and, for smooth ones, normals) and swap their textures.

        ``texture_keys`` names each surface's albedo texture: the upload is skipped when a
        surface already shows that texture with that tint. In rgb variants the last few
        textures stay on the device and the tint is applied there.
        """
        mi, p = self.mi, self.params
        for s in surfaces:
            p[f"{s.name}.vertex_positions"] = mi.Float(np.ascontiguousarray(s.vertices, dtype=np.float32).ravel())
            p[f"{s.name}.vertex_texcoords"] = mi.Float(np.ascontiguousarray(s.uv, dtype=np.float32).ravel())
            if self._smooth[s.name]:
                if s.normals is None:
                    raise ValueError(f"surface {s.name!r} was loaded smooth and needs normals every frame")
                p[f"{s.name}.vertex_normals"] = mi.Float(np.ascontiguousarray(s.normals, dtype=np.float32).ravel())
            key = texture_keys.get(s.name)
            full_key = (key, tuple(float(t) for t in s.tint))
            if key is not None and full_key == self._texture_on_surface.get(s.name):
                continue
            p[self._texture_param(s.name)] = self._tinted_texture(key, s.albedo, s.tint)
            self._texture_on_surface[s.name] = full_key if key is not None else None

    def _texture_param(self, name: str) -> str:
        # a twosided wrapper exposes its inner BSDF as brdf_0
        nested = f"{name}.bsdf.brdf_0.base_color.data"
        return nested if nested in self.params else f"{name}.bsdf.base_color.data"

    def _tinted_texture(self, key, albedo: np.ndarray, tint) -> object:
        mi = self.mi
        if self._spectral:
            # Spectral variants store spectral-upsampling coefficients, which do not scale linearly
            # with RGB: tint in RGB and let a bitmap texture compute them.
            tinted = np.ascontiguousarray(albedo * np.asarray(tint, np.float32), dtype=np.float32)
            return mi.traverse(mi.load_dict(self._texture_dict(tinted)))["data"]
        if key is None:
            base = mi.TensorXf(np.ascontiguousarray(albedo, dtype=np.float32))
        else:
            base = self._device_textures.get(key)
            if base is None:
                base = mi.TensorXf(np.ascontiguousarray(albedo, dtype=np.float32))
                self._device_textures[key] = base
                while len(self._device_textures) > DEVICE_TEXTURE_CACHE:
                    self._device_textures.popitem(last=False)
            self._device_textures.move_to_end(key)
        if tuple(tint) == (1.0, 1.0, 1.0):
            return base
        return base * mi.TensorXf(np.asarray(tint, dtype=np.float32))

    def update_lights(self, emitters: list[Emitter]) -> None:
        """Place the frame's lights (as many as the scene was built with)."""
        if len(emitters) != len(self.light_names):
            raise ValueError(f"scene has {len(self.light_names)} light slots, got {len(emitters)} lights")
        mi, p = self.mi, self.params
        for slot, e in zip(self._emitter_order, emitters):
            p[f"{slot}.to_world"] = self._opaque_transform(e.to_world)
            if self._spectral:
                if len(e.values) != len(self._wavelengths) or not np.allclose(e.wavelengths, self._wavelengths):
                    raise ValueError(f"spectrum {e.spectrum!r} is not on the scene's wavelength grid")
                p[f"{slot}.emitter.radiance.values"] = mi.Float(np.asarray(e.values, np.float64) * e.scale)
            else:
                p[f"{slot}.emitter.radiance.value"] = self._rgb_of(e) * self.dr.opaque(mi.Float, float(e.scale))

    def _opaque_transform(self, matrix: np.ndarray):
        """A Transform4f whose entries are data, not literals.

        Dr.Jit bakes literals into kernels, so per-frame values as literals compiled a new kernel
        every frame (and the cache grew without end).
        """
        t = self.mi.Transform4f(np.asarray(matrix, dtype=np.float64))
        self.dr.make_opaque(t)
        return t

    def _rgb_of(self, e: Emitter):
        """Mitsuba's own RGB of a relative spectrum (what an rgb variant makes of it at load time)."""
        rgb = self._spectrum_rgb.get(e.spectrum)
        if rgb is None:
            pairs = [(float(w), float(v)) for w, v in zip(e.wavelengths, e.values)]
            texture = self.mi.load_dict({"type": "spectrum", "value": pairs})
            rgb = self.mi.Color3f(self.mi.traverse(texture)["value"])
            self._spectrum_rgb[e.spectrum] = rgb
        return rgb

    def update_cameras(self, left_to_world: np.ndarray, right_to_world: np.ndarray) -> None:
        """Place the two cameras: camera-to-world matrices (OpenCV camera axes), applied at :meth:`commit`."""
        p = self.params
        p["stereo.left.to_world"] = self._opaque_transform(np.asarray(left_to_world) @ _OPENCV_TO_MITSUBA_CAMERA)
        p["stereo.right.to_world"] = self._opaque_transform(np.asarray(right_to_world) @ _OPENCV_TO_MITSUBA_CAMERA)
        self._left_to_world = np.asarray(left_to_world, dtype=np.float64)

    def set_view(self, view: StereoRig) -> None:
        """Render and cast ``view`` of the cameras from now on: a window of the frame or a smaller frame.

        ``view`` has the rig's cameras (square pixels, same baseline) with another image size and
        principal point (:meth:`StereoRig.cropped <stereohead.rig.StereoRig.cropped>`): the film and
        both cameras' fields of view and principal points change in place, applied at :meth:`commit`.
        A film size met for the first time compiles its kernels once.
        """
        if abs(view.fx - view.fy) > 1e-6 * view.fx or view.baseline != self.rig.baseline \
                or view.orientation != self.rig.orientation:
            raise ValueError("a view must keep the rig's baseline, orientation and square pixels")
        if view == self.view:
            return
        mi, p = self.mi, self.params
        p["stereo.film.size"] = mi.ScalarVector2u(2 * view.width, view.height)
        pp_x, pp_y = self._pp_offsets(view)
        for camera in ("left", "right"):
            p[f"stereo.{camera}.film.size"] = mi.ScalarVector2u(view.width, view.height)
            p[f"stereo.{camera}.x_fov"] = self._fov(view)
            p[f"stereo.{camera}.principal_point_offset_x"] = pp_x
            p[f"stereo.{camera}.principal_point_offset_y"] = pp_y
        self.view = view

    def commit(self) -> None:
        """Apply all pending updates (one ``params.update()`` per frame)."""
        self.params.update()

    # -- outputs ----------------------------------------------------------------------------------
    def render(self, seed: int, spp: int) -> tuple[np.ndarray, np.ndarray]:
        """Render the pair of the current view; returns left and right (H, W, 3) float32 linear RGB radiance.

        Raises KeyboardInterrupt when the render was interrupted: Mitsuba catches Ctrl-C itself
        and returns the part it had rendered, which must never be stored as a sample.
        """
        image = np.array(self.mi.render(self.scene, seed=int(seed), spp=int(spp)), dtype=np.float32)
        if self.scene.integrator().should_stop():
            raise KeyboardInterrupt("the render was interrupted")
        w = self.view.width
        if self.aux:  # channels: RGB, albedo RGB, normal XYZ
            self.last_aux = ((image[:, :w, 3:6], image[:, :w, 6:9]), (image[:, w:, 3:6], image[:, w:, 6:9]))
            image = image[..., :3]
        return image[:, :w], image[:, w:]

    def _pixel_rays(self, rig: StereoRig):
        """Unit ray directions through ``rig``'s pixel centres (camera frame) and their forward components."""
        u, v = np.meshgrid(np.arange(rig.width, dtype=np.float64), np.arange(rig.height, dtype=np.float64))
        d = np.stack([(u - rig.cx) / rig.fx, (v - rig.cy) / rig.fy, np.ones_like(u)], -1).reshape(-1, 3)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return d[:, 2].copy(), self.mi.Vector3f(np.ascontiguousarray(d.T, dtype=np.float32))

    def cast_ground_truth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One ray per left-camera pixel centre of the current view.

        Returns
        -------
        depth : (H, W) float32
            z in the left camera frame, metres; NaN where the ray leaves the scene.
        surface : (H, W) int16
            Index into the scene's surfaces of the surface hit, -1 for lights or nothing.
        triangle : (H, W) int32
            Triangle index within that surface.
        """
        mi, dr, rig = self.mi, self.dr, self.view
        if rig != self.rig:  # a window moves every frame: its rays are made anew (a few per cent of a frame's)
            cos_forward, d_cam = self._pixel_rays(rig)
        else:
            if self._frame_rays is None:
                self._frame_rays = self._pixel_rays(rig)
            cos_forward, d_cam = self._frame_rays
        to_world = mi.Transform4f(self._left_to_world)
        origin = to_world @ mi.Point3f(0.0, 0.0, 0.0)
        si = self.scene.ray_intersect(mi.Ray3f(origin, to_world @ d_cam))
        shape_id = dr.reinterpret_array(mi.UInt32, si.shape)
        dr.eval(si.t, shape_id, si.prim_index)
        t = np.array(si.t, dtype=np.float64)
        sid = np.array(shape_id, dtype=np.int64)
        prim = np.array(si.prim_index, dtype=np.int32)
        hit = np.isfinite(t)
        depth = np.where(hit, t * cos_forward, np.nan).astype(np.float32)
        lut_keys = np.array(sorted(self._shape_index), dtype=np.int64)
        lut_vals = np.array([self._shape_index[k] for k in lut_keys], dtype=np.int16)
        pos = np.clip(np.searchsorted(lut_keys, sid), 0, len(lut_keys) - 1)
        surface = np.where(hit & (lut_keys[pos] == sid), lut_vals[pos], -1).astype(np.int16)
        shape = (rig.height, rig.width)
        return depth.reshape(shape), surface.reshape(shape), prim.reshape(shape)
