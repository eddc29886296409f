"""One render worker: loaded Mitsuba scenes, updated in place, turning sample specs into samples.

A worker keeps one :class:`~stereohead.render.scene.StereoScene` per light and
room layout it has met (a lighting preset's sources and a scenario's room
pieces fix the scene's shapes), loaded on first use and then only updated.
Built heads are cached in memory and on disk (:mod:`stereohead.heads.cache`), room
textures in memory, so a sample costs one ``mi.render``
plus a ray cast for ground truth and the sensor model.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, replace

import numpy as np

from stereohead.data.renders import CLASS_BACKGROUND, CLASS_BODY, CLASS_HEAD
from stereohead.heads.assemble import LANDMARK_NAMES, PART_NAMES, pose_head
from stereohead.heads.body import NECK_YAW_LIMIT_DEG, body_turn, pose_body, sample_posture, settle_feet
from stereohead.heads.cache import cached_head
from stereohead.pose import matrix_to_pose
from stereohead.render.camera_effects import CameraEffects, capture_real, expose, sample_effects, vignette
from stereohead.render.config import RenderConfig
from stereohead.render.recipe import SampleSpec, rng_for
from stereohead.render.scene import Emitter, StereoScene, Surface
from stereohead.render.sensor import Exposure, SensorModel, auto_expose, capture_pair, radiance_to_luminance_units
from stereohead.render.window import METER_SPP, metering_rig, projected_box
from stereohead.rig import StereoRig
from stereohead.scenes.frames import rot_z, second_camera_to_world
from stereohead.scenes.lighting import WAVELENGTHS_NM, build_lights, face_point, load_presets, spectrum_samples
from stereohead.scenes.room import room_meshes
from stereohead.scenes.scenario import RigOptions, sample_setup
from stereohead.scenes.textures import room_textures

_SETUP_STREAM, _LIGHT_STREAM, _POSTURE_STREAM = 201, 203, 207


def head_yaw(camera_position: np.ndarray, head_pivot: np.ndarray, R_world_head: np.ndarray) -> float:
    """Yaw of the face about the vertical, degrees, relative to facing the camera (counter-clockwise from above > 0)."""
    to_camera = np.asarray(camera_position, float) - np.asarray(head_pivot, float)
    face = R_world_head @ np.array([0.0, 0.0, -1.0])
    a = np.arctan2(face[1], face[0]) - np.arctan2(to_camera[1], to_camera[0])
    return float(np.degrees((a + np.pi) % (2 * np.pi) - np.pi))


def body_to_world(camera_position: np.ndarray, head_pivot: np.ndarray, body_yaw_deg: float) -> np.ndarray:
    """Rotation from the head frame at rest (torso upright, facing the camera horizontally) to the world.

    Head frame axes: x = the person's left, y = down, z = backwards (see :mod:`stereohead.pose`).
    World: z up. ``body_yaw_deg`` turns the torso away from the camera about the vertical.
    """
    to_camera = np.asarray(camera_position, float) - np.asarray(head_pivot, float)
    to_camera[2] = 0.0
    norm = np.linalg.norm(to_camera)
    forward = to_camera / norm if norm > 1e-9 else np.array([0.0, -1.0, 0.0])
    a = np.radians(body_yaw_deg)
    c, s = np.cos(a), np.sin(a)
    forward = np.array([c * forward[0] - s * forward[1], s * forward[0] + c * forward[1], 0.0])
    up = np.array([0.0, 0.0, 1.0])
    return np.stack([np.cross(up, forward), -up, -forward], axis=1)


#: Edge of the square emitter that stands in for a point lamp: small enough for hard shadows at 0.5 m.
LAMP_SIZE_M = 0.04


def emitters_for(lights, face: np.ndarray) -> list[Emitter]:
    """Mitsuba emitters for the scene's lights; point lamps become small squares facing ``face``.

    A Lambertian square of area A and radiance L has intensity L * A along its normal, so
    L = I / A keeps the lamp's intensity (and the calibrated lux) towards the face.
    """
    out = []
    for light in lights:
        wavelengths, values = spectrum_samples(light.spectrum)
        if light.kind == "area_rect":
            out.append(Emitter(np.asarray(light.to_world), light.spectrum, wavelengths, values, float(light.intensity)))
            continue
        if light.kind != "point":
            raise ValueError(f"light {light.name!r} has unknown kind {light.kind!r}")
        position = np.asarray(light.position, float)
        normal = face - position
        normal /= np.linalg.norm(normal)
        helper = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        u = np.cross(helper, normal)
        u /= np.linalg.norm(u)
        v = np.cross(normal, u)
        to_world = np.eye(4)
        to_world[:3, 0], to_world[:3, 1], to_world[:3, 2], to_world[:3, 3] = (
            u * LAMP_SIZE_M / 2, v * LAMP_SIZE_M / 2, normal, position)
        out.append(Emitter(to_world, light.spectrum, wavelengths, values, float(light.intensity) / LAMP_SIZE_M ** 2))
    return out


def denoise_radiance(radiance: np.ndarray, albedo: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """One view's linear radiance denoised by Intel Open Image Denoise (CPU), guided by albedo and normals.

    Chosen over a hand-written filter: OIDN is trained on path-traced images and keeps edges and
    texture that stereo matches on, using the albedo and normal images the renderer gives for free.
    """
    import pyoidn

    out = pyoidn.denoise(np.ascontiguousarray(radiance, np.float32), np.clip(albedo, 0, 1).astype(np.float32),
                         np.clip(normal, -1, 1).astype(np.float32), hdr=True)
    return np.maximum(np.asarray(out, np.float32), 0.0)


def head_points(layout: "SampleLayout", world_to_cam: np.ndarray) -> np.ndarray:
    """The vertices of a layout's head triangles in the left camera's frame (what the head mask can hold)."""
    points = []
    for surface, faces in zip(layout.surfaces[: layout.person_surfaces], layout.head_faces):
        if faces.any():
            used = np.unique(np.asarray(surface.faces)[faces])
            points.append(np.asarray(surface.vertices, np.float64)[used])
    p = np.concatenate(points) if points else np.zeros((0, 3))
    return p @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]


class _LRU(OrderedDict):
    def __init__(self, size: int):
        super().__init__()
        self.size = size

    def get_or_make(self, key, make):
        if key in self:
            self.move_to_end(key)
            return self[key]
        value = make()
        self[key] = value
        while len(self) > self.size:
            self.popitem(last=False)
        return value


@dataclass
class SampleLayout:
    """Everything placed in the world for one sample, before it is loaded into the scene.

    Attributes
    ----------
    surfaces : list of Surface
        Head parts, then room pieces, in world coordinates.
    texture_keys : dict
        Per surface name, the key its texture is cached under.
    head_faces : list of (F_k,) bool
        Per surface, the triangles that count as head for the mask.
    person_surfaces : int
        The first this many surfaces are the person (the rest is the room).
    emitters : list of Emitter
    left_to_world, right_to_world : (4, 4) float
        Camera poses.
    landmarks_world : (L, 3) float
        The head's landmarks (order of ``LANDMARK_NAMES``).
    placement : Placement
        The scenario's placement of camera and person.
    room : Room
        The room around them.
    posture : dict or None
        The body's posture (:meth:`Posture.record`), None for a bust.
    """

    surfaces: list
    texture_keys: dict
    head_faces: list
    person_surfaces: int
    emitters: list
    left_to_world: np.ndarray
    right_to_world: np.ndarray
    landmarks_world: np.ndarray
    placement: object
    room: object
    posture: dict | None = None


@dataclass
class Timing:
    """Seconds spent, for throughput reports."""

    render: float = 0.0  # inside mi.render
    total: float = 0.0  # the whole render_sample
    samples: int = 0


class Worker:
    """Renders samples of one configuration.

    Parameters
    ----------
    config : RenderConfig
    mi : module
        mitsuba with its variant set.

    Attributes
    ----------
    window_plan : WindowPlan or None
        How head windows are cut (``config.window``); None renders full frames.
    last_radiance : (left, right, Exposure)
        The last sample's linear radiance (after any denoising) and the exposure it was
        captured with, for noise measurements (``benchmarks/render_noise.py``).
    """

    def __init__(self, config: RenderConfig, mi):
        self.config, self.mi = config, mi
        self.rig: StereoRig = config.rig()
        self.presets = load_presets(config.lighting_file)
        for name in config.lighting:
            if name not in self.presets:
                raise ValueError(f"unknown lighting preset {name!r}; known: {', '.join(sorted(self.presets))}")
        self.sensor = SensorModel()
        self.camera_model = config.camera_model()  # None: the sensor model alone
        self.rig_options = RigOptions(camera_height=config.camera_height, tilt_deg=config.camera_tilt)
        self._scenes: dict = {}
        self._heads = _LRU(256)
        self._textures = room_textures(config.seed)
        self.window_plan = config.window_plan()
        self.metering_rig = metering_rig(self.rig)
        self.timing = Timing()

    def prepare(self, identities: range | None = None) -> None:
        """Build (and cache) the heads of ``identities`` (default: the configured range) ahead of rendering."""
        lo, hi = self.config.identities
        for identity in identities if identities is not None else range(lo, hi):
            for part in self._head(identity).parts:
                part.vertex_normals()  # caches the part's seam welding

    # -- building blocks ------------------------------------------------------------------------
    def _head(self, identity: int):
        return self._heads.get_or_make(identity, lambda: cached_head(identity, self.config.head_detail))

    def layout(self, spec: SampleSpec, orbit_deg: float | None = None) -> SampleLayout:
        """Geometry of a sample in world coordinates (:class:`SampleLayout`).

        ``orbit_deg`` moves the rig (only the rig: person, room and lights stay) about the
        vertical through the head's centre, counter-clockwise seen from above: the same
        scene seen by a second rig of a camera set whose rotation relative to the first is known.
        None: the configuration's ``orbit``.
        """
        orbit_deg = float(self.config.orbit or 0.0) if orbit_deg is None else float(orbit_deg)
        asset = self._head(spec.identity)
        whole = self.config.body == "whole"
        stature = (asset.stature.standing, asset.stature.seated) if whole else None
        room, placement = sample_setup(spec.scenario, rng_for(spec.scene_seed, 0, _SETUP_STREAM), self.rig_options,
                                       self.rig, stature=stature, distance=self.config.distance)
        rng_light = rng_for(spec.scene_seed, 0, _LIGHT_STREAM)
        left_to_world = placement.camera_to_world
        right_to_world = second_camera_to_world(left_to_world, self.rig)
        camera_position = left_to_world[:3, 3]
        R_world_head = left_to_world[:3, :3] @ spec.pose.matrix()
        posture = None
        if whole:
            # The torso turns as the scenario wants, within what the neck allows: seated people face
            # their chair's direction, standing ones any way relative to the camera.
            rng_body = rng_for(spec.scene_seed, 0, _POSTURE_STREAM)
            posture = sample_posture(placement.seated, rng_body, self.config.hands_near_face)
            yaw = head_yaw(camera_position, placement.head_pivot, R_world_head)
            wanted = (placement.body_yaw_deg if placement.seated
                      else yaw + rng_body.uniform(-NECK_YAW_LIMIT_DEG, NECK_YAW_LIMIT_DEG))
            placement = replace(placement, body_yaw_deg=body_turn(yaw, wanted))
        R_world_body = body_to_world(camera_position, placement.head_pivot, placement.body_yaw_deg)
        R_body_head = R_world_body.T @ R_world_head
        posed = pose_head(asset, R_body_head)
        if whole:
            if placement.seated:
                posture = settle_feet(asset, posture, float(placement.head_pivot[2]))
            vertices = pose_body(asset, posed, posture, R_body_head)
            if not placement.seated:  # a stride lifts the pivot a little: the lower sole goes to the floor
                sole = float(vertices[PART_NAMES.index("body")][:, 1].max())
                placement = replace(placement, head_pivot=placement.head_pivot + [0.0, 0.0, sole - stature[0]])
        else:  # the bust of earlier versions: the rest of the body folded away inside the neck
            vertices = list(posed.vertices)
            body = PART_NAMES.index("body")
            vertices[body] = np.zeros_like(vertices[body])
        pivot = np.asarray(placement.head_pivot, np.float64)
        surfaces, texture_keys, head_faces = [], {}, []
        for part, verts in zip(asset.parts, vertices):
            world = (verts.astype(np.float64) @ R_world_body.T + pivot).astype(np.float32)
            normals = (part.vertex_normals(verts) @ R_world_body.T).astype(np.float32)
            surfaces.append(Surface(part.name, world, part.faces, part.mitsuba_texcoords(), part.albedo,
                                    part.roughness, part.specular, part.flatness, normals=normals,
                                    twosided=True))
            texture_keys[part.name] = ("head", spec.identity, part.name)
            head_faces.append(np.asarray(part.head_faces, bool))
        person_surfaces = len(surfaces)
        for piece in room_meshes(room, placement):
            surfaces.append(Surface(piece.name, piece.vertices, piece.faces, piece.uv, self._textures[piece.material],
                                    roughness=0.8, specular=0.2, tint=tuple(float(t) for t in piece.tint)))
            texture_keys[piece.name] = ("room", piece.material)
            head_faces.append(np.zeros(len(piece.faces), bool))
        landmarks_world = np.array([pivot + R_world_body @ np.asarray(posed.landmarks[n], float)
                                    for n in LANDMARK_NAMES])
        head_world = landmarks_world[LANDMARK_NAMES.index("head_centre")]
        lights = build_lights(self.presets[spec.lighting], spec.lux, room, head_world, camera_position, rng_light)
        emitters = emitters_for(lights, face_point(head_world, camera_position)[0])
        if orbit_deg:
            about = np.eye(4)
            about[:3, :3] = rot_z(orbit_deg)
            about[:3, 3] = head_world - rot_z(orbit_deg) @ head_world
            left_to_world = about @ left_to_world
            right_to_world = second_camera_to_world(left_to_world, self.rig)
        record = None
        if posture is not None:  # the neck's turn: the head's yaw relative to the torso
            record = {**posture.record(), "neck_yaw_deg": round(yaw - placement.body_yaw_deg, 6)}
        return SampleLayout(surfaces, texture_keys, head_faces, person_surfaces, emitters, left_to_world,
                            right_to_world, landmarks_world, placement, room, record)

    def _scene_for(self, surfaces: list[Surface], lights: list[Emitter]) -> StereoScene:
        """The loaded scene for this mesh layout and light count (loaded on first use)."""
        key = (tuple((s.name, len(s.vertices), len(s.faces), s.albedo.shape) for s in surfaces),
               len(lights))
        if key not in self._scenes:
            self._scenes[key] = StereoScene(self.mi, self.rig, surfaces, len(lights), WAVELENGTHS_NM,
                                            self.config.max_depth, self.config.emitter_samples,
                                            aux=self.config.denoise is not None)
        return self._scenes[key]

    def camera_effects(self, spec: SampleSpec) -> CameraEffects | None:
        """The camera drawn for ``spec`` from the configured camera model (None for camera "ideal")."""
        if self.camera_model is None:
            return None
        return sample_effects(self.camera_model, np.random.default_rng(spec.camera_seed),
                              np.random.default_rng(spec.shake_seed))

    def _meter_window(self, meter_left: np.ndarray, effects: CameraEffects | None, head_box) -> Exposure:
        """The exposure of a window render, metered on the small full frame as the camera meters it."""
        if effects is None:
            return auto_expose(radiance_to_luminance_units(meter_left), self.sensor)
        h, w = meter_left.shape[:2]
        scale = w / self.rig.width
        return expose(vignette(meter_left, effects.vignetting, (w, h)), self.sensor, effects,
                      tuple(v * scale for v in head_box))

    # -- one sample -----------------------------------------------------------------------------
    def render_sample(self, spec: SampleSpec, orbit_deg: float | None = None) -> dict:
        """Render one sample; returns the dataset writer's sample dict.

        ``orbit_deg``: seen from a rig moved about the head (see :meth:`layout`); the pose
        label is then the head's pose relative to that rig's left camera.
        """
        orbit_deg = float(self.config.orbit or 0.0) if orbit_deg is None else float(orbit_deg)
        t0 = time.perf_counter()
        layout = self.layout(spec, orbit_deg)
        head_faces, left_to_world, placement = layout.head_faces, layout.left_to_world, layout.placement
        world_to_cam = np.linalg.inv(left_to_world)
        scene = self._scene_for(layout.surfaces, layout.emitters)
        scene.update_surfaces(layout.surfaces, layout.texture_keys)
        scene.update_lights(layout.emitters)
        scene.update_cameras(left_to_world, layout.right_to_world)
        window, exposure = None, None
        effects = self.camera_effects(spec)
        head_cam = None if effects is None and self.window_plan is None else head_points(layout, world_to_cam)
        head_box = None if head_cam is None else projected_box(self.rig, head_cam)
        if self.window_plan is not None:
            # Meter the whole frame, as the camera does, then render the head's window only.
            scene.set_view(self.metering_rig)
            scene.commit()
            meter_left, _ = scene.render(spec.render_seed, METER_SPP)
            exposure = self._meter_window(meter_left, effects, head_box)
            in_front = head_cam[head_cam[:, 2] > 1e-3, 2]
            window = self.window_plan.window(self.rig, head_box, float(in_front.min()) if len(in_front) else None)
            scene.set_view(self.rig.cropped(window))
        else:
            scene.set_view(self.rig)
        scene.commit()
        view = scene.view
        t1 = time.perf_counter()
        left_lin, right_lin = scene.render(spec.render_seed, self.config.spp)
        if self.config.denoise == "oidn":
            left_lin, right_lin = (denoise_radiance(image, *aux) for image, aux in zip((left_lin, right_lin),
                                                                                      scene.last_aux))
        t2 = time.perf_counter()
        depth, surface, triangle = scene.cast_ground_truth()
        mask = np.zeros(depth.shape, bool)
        for k, faces in enumerate(head_faces):
            if faces.any():
                here = surface == k
                mask[here] = faces[triangle[here]]
        classes = np.where(mask, CLASS_HEAD, np.where((surface >= 0) & (surface < layout.person_surfaces),
                                                      CLASS_BODY, CLASS_BACKGROUND)).astype(np.uint8)
        noise = np.random.default_rng(spec.noise_seed) if self.config.sensor_noise else None
        if effects is None:
            left, right, exposure = capture_pair(left_lin, right_lin, self.sensor, noise, exposure)
        else:
            origin = (0, 0) if window is None else window[:2]
            box = np.asarray(head_box) - np.tile(origin, 2)
            left, right, exposure = capture_real(left_lin, right_lin, effects, self.sensor, noise,
                                                 (self.rig.width, self.rig.height), origin, box, exposure)
        self.last_radiance = (left_lin, right_lin, exposure)  # for noise measurements (benchmarks/render_noise.py)
        pose = spec.pose
        if orbit_deg:  # the head's rotation relative to the moved rig's left camera
            R_world_head = placement.camera_to_world[:3, :3] @ spec.pose.matrix()
            pose = matrix_to_pose(left_to_world[:3, :3].T @ R_world_head)
        lm_cam = layout.landmarks_world @ world_to_cam[:3, :3].T + world_to_cam[:3, 3]
        sample = {
            "left": left, "right": right, "depth": depth, "mask": mask, "classes": classes,
            "pose": pose.as_array().astype(np.float32),
            "landmarks_3d": lm_cam.astype(np.float32),
            "landmarks_2d": view.project(lm_cam).astype(np.float32),
            "identity": spec.identity, "lighting": spec.lighting, "lux": spec.lux, "scenario": spec.scenario,
            "sequence": spec.sequence, "frame": spec.frame,
            "meta": {
                "exposure_s": exposure.exposure_s, "gain": exposure.gain, "metered_luminance": exposure.mean_luminance,
                "distance": float(placement.distance), "head_pivot": [float(x) for x in placement.head_pivot],
                "body_yaw_deg": float(placement.body_yaw_deg), "camera_to_world": left_to_world.round(6).tolist(),
                "body": self.config.body, "posture": layout.posture, "backdrop": layout.room.backdrop,
                **({"orbit_deg": float(orbit_deg)} if orbit_deg else {}),
                **({"camera": effects.to_dict()} if effects is not None else {}),
            },
        }
        if window is not None:
            sample["window"] = np.asarray(window, np.int32)
        t3 = time.perf_counter()
        self.timing.render += t2 - t1
        self.timing.total += t3 - t0
        self.timing.samples += 1
        return sample
