"""Where the camera and the person are, per scenario.

Scenarios (world frame of :mod:`stereohead.scenes.frames`):

``portrait``
    First paper's "Portrait View": the person sits 1.7-2.3 m in front of the
    camera, which stands on a tripod/desk at 1.1-1.3 m and looks roughly at the
    head (head pivot 1.05-1.25 m, near the image centre).
``robot``
    First paper's "Robot Scenario": the person stands (pivot 1.45-1.75 m) and
    moves around the room 2.5-4.5 m from a robot whose camera is at 1.2-1.5 m;
    the head can be anywhere in the image (wholly inside it).
``studio``
    Second paper: 6 x 6 x 3 m studio, the camera hangs on the front wall at
    1.8 m, tilted down to look at the person, who stands or sits 1.5-4 m away.
``desk``
    A camera on a monitor, kiosk or car dashboard 0.4-1.2 m from a seated
    person: level with the eyes or up to 0.3 m below them, looking at the
    head, which fills much of the image; the shoulders leave it at close range.
    Behind the person an office, a book shelf or a car cabin
    (:data:`~stereohead.scenes.room.DESK_BACKDROPS`).

Every scenario takes a camera-to-head distance band instead of its own
(:data:`DISTANCE_RANGES`); the room then makes space for it.

The *head pivot* is the origin of the head frame of :mod:`stereohead.pose` (the
neck pivot, ~9 cm below eye level); the head itself is taken to fit in a sphere
of radius :data:`HEAD_RADIUS` around ``pivot + HEAD_CENTER_ABOVE_PIVOT * z``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stereohead.distance import check_distance
from stereohead.errors import UserError
from stereohead.pose import Pose
from stereohead.rig import StereoRig
from stereohead.scenes.frames import forward_from_yaw_tilt, rig_pose, rot_z, world_to_camera, yaw_tilt_from_forward
from stereohead.scenes.room import SEAT_HEIGHT, Room
from stereohead.scenes.room_sampling import nominal_room, sample_room

SCENARIOS = ("portrait", "robot", "studio", "desk")
#: Camera-to-head-pivot distance band per scenario (m), as the samplers draw it unless told another.
DISTANCE_RANGES = {"portrait": (1.7, 2.3), "robot": (2.5, 4.5), "studio": (1.5, 4.0), "desk": (0.4, 1.2)}
#: Rooms :func:`sample_setup` draws before it gives up on placing the person.
ROOM_TRIES = 5
# The bounds of a band a user may ask for (DISTANCE_LIMITS) and its check are stereohead.distance's,
# one rule with `stereohead estimate --distance`.

#: Eye level above the head pivot (the head's centre, roughly), m.
HEAD_CENTER_ABOVE_PIVOT = 0.09
#: Radius of a sphere around the head centre that holds the whole head (hair included), m.
HEAD_RADIUS = 0.15
#: Extra margin (pixels) between the head sphere's image and the image border.
IMAGE_MARGIN_PX = 2.0


@dataclass(frozen=True)
class RigOptions:
    """Overrides of the scenario's camera mounting (``None`` = the scenario's random choice).

    Parameters
    ----------
    camera_height : float, optional
        Height of the left camera's optical centre above the floor, m.
    tilt_deg : float, optional
        Downward tilt of the optical axis (> 0 looks down), degrees, in (-60, 60).
    """

    camera_height: float | None = None
    tilt_deg: float | None = None

    def __post_init__(self) -> None:
        if self.camera_height is not None and not (0.2 <= self.camera_height <= 2.8):
            raise UserError(f"RigOptions.camera_height={self.camera_height} m is outside [0.2, 2.8] m")
        if self.tilt_deg is not None and not (-60.0 < self.tilt_deg < 60.0):
            raise UserError(f"RigOptions.tilt_deg={self.tilt_deg} deg is outside (-60, 60) deg")


@dataclass(frozen=True, eq=False)
class Placement:
    """Camera and person of one sample.

    Parameters
    ----------
    scenario : str
    camera_to_world : (4, 4) ndarray
        Left (reference) camera pose, OpenCV axes (see :mod:`~stereohead.scenes.frames`).
    head_pivot : (3,) ndarray
        World position of the head frame origin (neck pivot).
    body_yaw_deg : float
        Torso facing direction about world z relative to facing the camera
        horizontally (0); positive turns the torso counter-clockwise seen from above.
    distance : float
        Camera optical centre to head pivot, m.
    seated : bool
    """

    scenario: str
    camera_to_world: np.ndarray
    head_pivot: np.ndarray
    body_yaw_deg: float
    distance: float
    seated: bool

    @property
    def camera_position(self) -> np.ndarray:
        """Optical centre of the camera, world (a copy)."""
        return self.camera_to_world[:3, 3].copy()

    @property
    def head_center(self) -> np.ndarray:
        """Centre of the head (eye level), world."""
        return self.head_pivot + np.array([0.0, 0.0, HEAD_CENTER_ABOVE_PIVOT])

    def torso_forward(self) -> np.ndarray:
        """Horizontal unit vector the torso faces: towards the camera, turned by ``body_yaw_deg``."""
        d = self.camera_position - self.head_pivot
        d = np.array([d[0], d[1], 0.0])
        n = np.linalg.norm(d)
        d = d / n if n > 1e-9 else np.array([0.0, -1.0, 0.0])
        return rot_z(self.body_yaw_deg) @ d

    def head_to_world(self, pose: Pose) -> np.ndarray:
        """4x4 transform from the head frame (at ``pose``, relative to the left camera) to the world."""
        T = np.eye(4)
        T[:3, :3] = self.camera_to_world[:3, :3] @ pose.matrix()
        T[:3, 3] = self.head_pivot
        return T


def head_in_image(rig: StereoRig, cam_to_world: np.ndarray, head_pivot: np.ndarray,
                  margin_px: float = IMAGE_MARGIN_PX) -> bool:
    """Whether the head's bounding sphere lies in front of the camera and inside the image with a margin.

    The sphere's image is bounded by the projections of its points offset by the
    radius along the camera x and y axes, widened by the perspective bulge
    (a sphere projects to a slightly larger ellipse off-axis); a 10 % radius
    allowance covers that at these distances.
    """
    c = world_to_camera(cam_to_world, np.asarray(head_pivot) + [0.0, 0.0, HEAD_CENTER_ABOVE_PIVOT])[0]
    r = 1.1 * HEAD_RADIUS
    if c[2] <= r + 0.05:
        return False
    pts = c + np.array([[r, 0, 0], [-r, 0, 0], [0, r, 0], [0, -r, 0]]) * (c[2] / (c[2] - r))
    uv = rig.project(pts)
    lo = -0.5 + margin_px
    return bool(np.all(uv[:, 0] >= lo) and np.all(uv[:, 0] <= rig.width - 0.5 - margin_px)
                and np.all(uv[:, 1] >= lo) and np.all(uv[:, 1] <= rig.height - 0.5 - margin_px))


def _at(cam: np.ndarray, distance: float, pivot_z: float, heading_deg: float) -> np.ndarray:
    """Pivot ``distance`` m (3-D) from ``cam`` at height ``pivot_z``, horizontally along ``heading_deg``."""
    dz = pivot_z - cam[2]
    horiz = np.sqrt(max(distance ** 2 - dz ** 2, 1e-6))
    d = forward_from_yaw_tilt(heading_deg, 0.0)
    return np.array([cam[0] + horiz * d[0], cam[1] + horiz * d[1], pivot_z])


def _aim(cam: np.ndarray, pivot: np.ndarray, yaw_jitter: float, tilt_jitter: float, opts: RigOptions,
         rng: np.random.Generator, min_tilt: float = -90.0) -> np.ndarray:
    """Camera pose looking at the head centre, off by the jitter (tilt at least ``min_tilt``).

    The rig options' tilt override, when set, replaces the tilt.
    """
    yaw, tilt = yaw_tilt_from_forward(pivot + [0.0, 0.0, HEAD_CENTER_ABOVE_PIVOT] - cam)
    yaw += rng.uniform(-yaw_jitter, yaw_jitter)
    tilt = max(min_tilt, tilt + rng.uniform(-tilt_jitter, tilt_jitter))
    tilt = opts.tilt_deg if opts.tilt_deg is not None else tilt
    return rig_pose(cam, yaw, tilt)


def _pivot_height(drawn: float, seated: bool, stature: tuple[float, float] | None) -> float:
    """The head pivot's height: the person's own (standing, or on the seat) when known, else the drawn one."""
    if stature is None:
        return drawn
    return SEAT_HEIGHT + stature[1] if seated else stature[0]


def distance_band(scenarios, distance=None) -> tuple[float, float]:
    """The camera-to-head band (m) that renders of ``scenarios`` with the ``distance`` setting cover.

    ``distance`` (a band, or None for each scenario's own) is a render setting; a dataset's
    manifest holds both (``settings["scenario"]``, ``settings.get("distance")``).
    """
    if distance is not None:
        return check_distance(distance)
    scenarios = [scenarios] if isinstance(scenarios, str) else list(scenarios)
    unknown = [s for s in scenarios if s not in DISTANCE_RANGES]
    if not scenarios or unknown:
        raise UserError(f"unknown scenario(s) {unknown or scenarios}; known: {', '.join(SCENARIOS)}")
    return min(DISTANCE_RANGES[s][0] for s in scenarios), max(DISTANCE_RANGES[s][1] for s in scenarios)


def _portrait(room: Room, opts: RigOptions, rig: StereoRig, rng: np.random.Generator, stature, band):
    h = opts.camera_height if opts.camera_height is not None else rng.uniform(1.1, 1.3)
    cam = np.array([room.width / 2 + rng.uniform(-0.4, 0.4), rng.uniform(0.3, 0.8), h])
    pivot = _at(cam, rng.uniform(*band), _pivot_height(rng.uniform(1.05, 1.25), True, stature),
                rng.uniform(-6.0, 6.0))
    return _aim(cam, pivot, 3.0, 2.0, opts, rng), pivot, float(np.clip(rng.normal(0, 8), -20, 20)), True


def _robot(room: Room, opts: RigOptions, rig: StereoRig, rng: np.random.Generator, stature, band):
    h = opts.camera_height if opts.camera_height is not None else rng.uniform(1.2, 1.5)
    cam = np.array([room.width / 2 + rng.uniform(-1.0, 1.0), rng.uniform(0.4, 1.2), h])
    yaw = rng.uniform(-15.0, 15.0)
    tilt = opts.tilt_deg if opts.tilt_deg is not None else rng.uniform(-8.0, 3.0)
    T = rig_pose(cam, yaw, tilt)
    half_fov = np.degrees(np.arctan2(rig.width / 2, rig.fx))
    pivot = _at(cam, rng.uniform(*band), _pivot_height(rng.uniform(1.45, 1.75), False, stature),
                yaw + rng.uniform(-half_fov, half_fov))
    return T, pivot, float(rng.uniform(-30.0, 30.0)), False


def _studio(room: Room, opts: RigOptions, rig: StereoRig, rng: np.random.Generator, stature, band):
    h = opts.camera_height if opts.camera_height is not None else 1.8
    cam = np.array([room.width / 2 + rng.uniform(-0.3, 0.3), 0.06, h])
    seated = bool(rng.uniform() < 0.4)
    pivot_z = _pivot_height(rng.uniform(1.05, 1.25) if seated else rng.uniform(1.45, 1.75), seated, stature)
    pivot = _at(cam, rng.uniform(*band), pivot_z, rng.uniform(-12.0, 12.0))
    # A wall camera above head height is always tilted down (>= 2 deg), even for tall people far away.
    return _aim(cam, pivot, 6.0, 3.0, opts, rng, min_tilt=2.0), pivot, float(rng.uniform(-20.0, 20.0)), seated


def _desk(room: Room, opts: RigOptions, rig: StereoRig, rng: np.random.Generator, stature, band):
    # The head's height first: a monitor's or dashboard's camera is mounted relative to the eyes
    # (level with them, or below and looking up), not at a height of the room.
    pivot_z = _pivot_height(rng.uniform(1.05, 1.2), True, stature)
    eyes = pivot_z + HEAD_CENTER_ABOVE_PIVOT
    h = opts.camera_height if opts.camera_height is not None else eyes + rng.uniform(-0.3, 0.05)
    cam = np.array([room.width / 2 + rng.uniform(-0.1, 0.1), rng.uniform(0.25, 0.5), h])
    pivot = _at(cam, rng.uniform(*band), pivot_z, rng.uniform(-8.0, 8.0))
    return _aim(cam, pivot, 4.0, 3.0, opts, rng), pivot, float(np.clip(rng.normal(0, 5), -12, 12)), True


_SAMPLERS = {"portrait": _portrait, "robot": _robot, "studio": _studio, "desk": _desk}


def sample_placement(scenario: str, rig_options: RigOptions | dict | None, rng: np.random.Generator, *,
                     room: Room | None = None, rig: StereoRig | None = None, max_tries: int = 1000,
                     stature: tuple[float, float] | None = None,
                     distance: tuple[float, float] | None = None) -> Placement:
    """Sample camera pose and person position for ``scenario``.

    Rejection sampling: a draw is kept when the camera is inside the room, the
    head pivot is in the room's person zone and the whole head (its bounding
    sphere) is in front of the camera and inside the image.

    Parameters
    ----------
    scenario : {'portrait', 'robot', 'studio', 'desk'}
    rig_options : RigOptions or dict or None
        Camera height / tilt overrides.
    rng : numpy.random.Generator
    room : Room, optional
        The room to place into (from :func:`~stereohead.scenes.room_sampling.sample_room`
        for the same scenario); default :func:`~stereohead.scenes.room_sampling.nominal_room`.
    rig : StereoRig, optional
        Intrinsics that decide what is "in the image"; default ``StereoRig.from_fov()``.
    max_tries : int
    stature : (standing, seated), optional
        The person's head pivot above the floor when standing and above the seat when
        seated (m): a whole body then stands on the floor or sits on the chair. None
        draws the pivot's height from the scenario's range (a bust, which floats).
    distance : (lo, hi), optional
        Camera-to-head-pivot band, m (default the scenario's :data:`DISTANCE_RANGES`).
        The room should be sampled for the same band.

    Raises
    ------
    ValueError
        For an unknown scenario, or when the overrides make a valid placement
        impossible (e.g. a tilt that never shows the person).
    """
    if scenario not in _SAMPLERS:
        raise UserError(f"unknown scenario {scenario!r}; expected one of {SCENARIOS}")
    opts = RigOptions(**rig_options) if isinstance(rig_options, dict) else (rig_options or RigOptions())
    band = DISTANCE_RANGES[scenario] if distance is None else check_distance(distance)
    room = room if room is not None else nominal_room(scenario, None if distance is None else band)
    if room.scenario != scenario:
        raise ValueError(f"room was sampled for scenario {room.scenario!r}, not {scenario!r}")
    rig = rig if rig is not None else StereoRig.from_fov()
    for _ in range(max_tries):
        T, pivot, body_yaw, seated = _SAMPLERS[scenario](room, opts, rig, rng, stature, band)
        cam = T[:3, 3]
        if (room.contains(cam, 0.05) and room.in_person_zone(pivot)
                and room.contains(pivot + [0.0, 0.0, HEAD_CENTER_ABOVE_PIVOT + HEAD_RADIUS], 0.05)
                and head_in_image(rig, T, pivot)):
            return Placement(scenario, T, pivot, body_yaw, float(np.linalg.norm(pivot - cam)), seated)
    raise UserError(f"scenario {scenario!r}: no valid placement in {max_tries} tries with {opts}, distance "
                     f"{band[0]}:{band[1]} m (the head never lands inside the image and the room: at close "
                     "range a narrow lens cannot hold the whole head, or the room is too small for the person)")


def sample_setup(scenario: str, rng: np.random.Generator, rig_options: RigOptions | dict | None = None,
                 rig: StereoRig | None = None, stature: tuple[float, float] | None = None,
                 distance: tuple[float, float] | None = None) -> tuple[Room, Placement]:
    """A room and a placement in it, drawn from one generator (room first); see :func:`sample_placement`."""
    band = None if distance is None else check_distance(distance)
    for attempt in range(ROOM_TRIES):
        room = sample_room(scenario, rng, band)
        try:
            return room, sample_placement(scenario, rig_options, rng, room=room, rig=rig, stature=stature,
                                          distance=band)
        except ValueError:
            # a room too small for this person (a tall one in a low cabin): the next room, still
            # from the same generator, so the draw stays a function of the seed
            if attempt == ROOM_TRIES - 1:
                raise
