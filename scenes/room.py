"""Rooms as plain data: a box-shaped room with a window, a door and furniture.

Coordinates are the world frame of :mod:`stereohead.scenes.frames` (metres, z up,
room x in [0, W], y in [0, D], z in [0, H]; the camera stands near the *front*
wall y = 0 and looks into the room).

Layout (the same in every scenario, only the numbers change)
------------------------------------------------------------
* the *person zone* (``Room.person_zone``) is the free floor area where the head
  pivot may be; nothing but the rug (flat) and the person's own chair is in it;
* the *back zone* ``y >= person_zone[3] + 0.5`` holds the shelf (with books), the
  cabinet and the table along the back wall, three clutter boxes on them and a
  picture on the back wall; so nothing can stand between camera and head;
* the window is on the front wall (beside the camera) or on a side wall between
  camera and person (``y <= ROOM_SPECS[s].window_y_max``), i.e. always *in front*
  of the face, so daylight through it reaches the face;
* the door is on a side wall without the window;
* the chair sits under the person when they are seated (see :func:`room_meshes`),
  else it is parked at the table.

Fixed topology
--------------
:func:`room_meshes` returns the pieces of :data:`MESH_NAMES`, in that order, with
vertex and face counts that depend on nothing (not the scenario, the sample or
the placement): a renderer loads one scene and moves vertices in place. Face
winding is counter-clockwise seen from outside the solid, so Mitsuba's geometric
normals point into the room for floor, ceiling and walls and outwards for every
box (Mitsuba's ``diffuse``/``principled`` are one-sided).

Texture coordinates: ``uv`` in texture tiles; ``(0, 0)`` is the texture array's
first row and column, ``v`` grows *downwards* on vertical faces (so textures stand
upright); the textures of :mod:`stereohead.scenes.textures` tile, so use the
``repeat`` wrap mode (Mitsuba's default).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from stereohead.scenes.frames import rot_z

#: Every mesh :func:`room_meshes` returns, in order.
MESH_NAMES = (
    "floor", "ceiling", "wall_front", "wall_back", "wall_left", "wall_right",
    "window_frame", "window_glass", "door", "picture", "rug",
    "table", "shelf", "books", "cabinet", "chair", "clutter_0", "clutter_1", "clutter_2",
)

#: Material (a key of :func:`stereohead.scenes.textures.room_textures`) of each mesh; fixed.
MESH_MATERIALS = {
    "floor": "wood_floor", "ceiling": "plaster", "wall_front": "paint", "wall_back": "paint",
    "wall_left": "paint", "wall_right": "paint", "window_frame": "frame", "window_glass": "glass",
    "door": "door", "picture": "picture", "rug": "carpet", "table": "wood", "shelf": "dark_wood",
    "books": "books", "cabinet": "wood", "chair": "fabric",
    "clutter_0": "cardboard", "clutter_1": "cardboard", "clutter_2": "cardboard",
}

#: Texture tile size in metres (u, v) per material; None = the face spans the texture once.
MATERIAL_TILE_M: Mapping[str, tuple[float, float] | None] = {
    "plaster": (1.0, 1.0), "paint": (1.0, 1.0), "wood_floor": (1.2, 0.6), "carpet": (0.5, 0.5),
    "fabric": (0.25, 0.25), "wood": (0.8, 0.8), "dark_wood": (0.8, 0.8), "books": (0.6, 0.7),
    "cardboard": None, "picture": None, "door": None, "frame": (0.5, 0.5), "glass": None,
}

WALLS = ("front", "back", "left", "right")
#: Inward wall normals.
WALL_NORMALS = {"front": np.array([0.0, 1.0, 0.0]), "back": np.array([0.0, -1.0, 0.0]),
                "left": np.array([1.0, 0.0, 0.0]), "right": np.array([-1.0, 0.0, 0.0])}
#: Yaw (deg) that turns a box's local +y onto the inward wall normal.
WALL_YAW = {"front": 0.0, "back": 180.0, "left": -90.0, "right": 90.0}

WINDOW_FRAME_WIDTH = 0.06   # m, frame bar width around the opening
WINDOW_FRAME_DEPTH = 0.03   # m, how far the frame stands out of the wall
WINDOW_GLASS_INSET = 0.01   # m, glass plane in front of the wall plane
#: Distance of the back-zone furniture from the far end of the person zone, m.
BACK_ZONE_GAP = 0.5
SEAT_HEIGHT = 0.45          # m
#: The chair's seat centre lies this far behind the head pivot (against the torso
#: facing direction); the backrest's front face is ~0.2 m behind the pivot.
SEAT_BEHIND_PIVOT = 0.02


@dataclass(frozen=True)
class RoomSpec:
    """Per-scenario bounds of a room (metres)."""

    width: tuple[float, float]
    depth: tuple[float, float]
    height: tuple[float, float]
    #: y range of the head pivot the scenario's placements use.
    person_y: tuple[float, float]
    #: side-wall windows end before this y, so they are in front of the face.
    window_y_max: float


ROOM_SPECS: Mapping[str, RoomSpec] = {
    # First paper, "Portrait View": an office; the person sits ~2 m from the camera.
    "portrait": RoomSpec((3.6, 6.0), (4.6, 6.5), (2.5, 3.1), (1.6, 3.2), 1.9),
    # "Robot Scenario": a larger room in which the person walks 2.5-4.5 m from the robot.
    "robot": RoomSpec((5.0, 8.0), (7.2, 9.5), (2.6, 3.2), (2.0, 5.9), 2.2),
    # Second paper: the 6 x 6 x 3 m studio.
    "studio": RoomSpec((6.0, 6.0), (6.0, 6.0), (3.0, 3.0), (1.3, 4.3), 1.4),
    # A camera on a monitor, kiosk or dashboard 0.4-1.2 m from a seated person (the office backdrop;
    # the shelf and cabin backdrops change it, see DESK_BACKDROPS).
    "desk": RoomSpec((3.0, 5.0), (3.2, 4.5), (2.5, 3.0), (0.5, 1.8), 1.2),
}

#: Where the camera's optical centre stands from the front wall (y, m) in each scenario: with a
#: distance band, the person zone starts and ends where a person at that band can be.
CAMERA_Y: Mapping[str, tuple[float, float]] = {
    "portrait": (0.3, 0.8), "robot": (0.4, 1.2), "studio": (0.06, 0.06), "desk": (0.25, 0.5)}

#: What stands behind a person at a desk camera: an office room, a wide book shelf close behind,
#: or a car-cabin-sized dark enclosure (side windows, the back boxes standing in for rear seats).
DESK_BACKDROPS = ("office", "shelf", "cabin")


@dataclass(frozen=True, eq=False)
class Box:
    """An oriented box standing on something: a furniture piece or a wall item.

    Parameters
    ----------
    position : (3,) ndarray
        Centre of the box's *bottom* face, world metres.
    size : (3,) ndarray
        Extent along the box's local x, local y and z (metres).
    yaw_deg : float
        Rotation about world z taking local x/y to world; for wall items local +y
        is the inward wall normal.
    """

    position: np.ndarray
    size: np.ndarray
    yaw_deg: float = 0.0

    def axes(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The box's local x, y and z axes in world coordinates (z is world +z)."""
        R = rot_z(self.yaw_deg)
        return R[:, 0], R[:, 1], R[:, 2]

    def corners(self) -> np.ndarray:
        """The 8 corners, (8, 3)."""
        ex, ey, ez = self.axes()
        s = np.array([[i, j, k] for i in (-0.5, 0.5) for j in (-0.5, 0.5) for k in (0.0, 1.0)])
        return self.position + (s * self.size) @ np.stack([ex, ey, ez])

    @property
    def top(self) -> float:
        """Height of the box's top face, world metres."""
        return float(self.position[2] + self.size[2])


@dataclass(frozen=True, eq=False)
class Window:
    """The window opening in a wall.

    ``center`` lies on the wall plane; ``normal`` points into the room; the
    opening is ``width`` (horizontal) x ``height`` metres.
    """

    wall: str
    center: np.ndarray
    width: float
    height: float

    @property
    def normal(self) -> np.ndarray:
        """Unit normal of the window's wall, pointing into the room (a fresh copy)."""
        return WALL_NORMALS[self.wall].copy()

    def to_world(self, inset: float = 0.0, scale: float = 1.0) -> np.ndarray:
        """Mitsuba ``rectangle`` transform filling the opening, moved ``inset`` m into the room.

        The rectangle's local [-1, 1]^2 spans the opening (times ``scale``) and its
        local +z (the emitting side of an area light) is the inward normal.
        """
        n = self.normal
        up = np.array([0.0, 0.0, 1.0])
        hu = np.cross(up, n) * (0.5 * self.width * scale)   # hu x hv = n
        hv = up * (0.5 * self.height * scale)
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = hu, hv, n, self.center + inset * n
        return T


@dataclass(frozen=True, eq=False)
class Room:
    """One sampled room; see the module docstring for the layout.

    Parameters
    ----------
    scenario : str
    width, depth, height : float
        W (x), D (y), H (ceiling height), metres.
    window : Window
    pieces : dict[str, Box]
        ``door, picture, rug, table, shelf, cabinet, chair, clutter_0..2``; the
        chair is its parked position (:func:`room_meshes` moves it under a seated
        person). ``books`` are derived from the shelf.
    tints : dict[str, (3,) ndarray]
        Linear-RGB multiplier of each mesh's texture (every name in :data:`MESH_NAMES`).
    person_zone : (4,) tuple
        ``(x_min, x_max, y_min, y_max)`` of the free area for the head pivot.
    backdrop : str
        ``"room"`` for the portrait, robot and studio rooms; one of :data:`DESK_BACKDROPS` for ``desk``.
    """

    scenario: str
    width: float
    depth: float
    height: float
    window: Window
    pieces: Mapping[str, Box]
    tints: Mapping[str, np.ndarray]
    person_zone: tuple[float, float, float, float]
    backdrop: str = "room"

    @property
    def size(self) -> np.ndarray:
        """The room's extent ``(width, depth, height)`` along x, y and z, metres."""
        return np.array([self.width, self.depth, self.height])

    @property
    def ceiling_height(self) -> float:
        """Height of the ceiling above the floor, metres (the room's ``height``)."""
        return self.height

    @property
    def back_zone_y(self) -> float:
        """Furniture stands at y >= this."""
        return self.person_zone[3] + BACK_ZONE_GAP

    def contains(self, point: np.ndarray, margin: float = 0.0) -> bool:
        """Whether ``point`` lies inside the room, at least ``margin`` m from every surface."""
        p = np.asarray(point, dtype=np.float64)
        return bool(np.all(p >= margin) and np.all(p <= self.size - margin))

    def in_person_zone(self, point: np.ndarray) -> bool:
        """Whether the x, y of ``point`` lie in :attr:`person_zone` (edges included; z is not checked)."""
        x0, x1, y0, y1 = self.person_zone
        return bool(x0 <= point[0] <= x1 and y0 <= point[1] <= y1)


@dataclass(frozen=True, eq=False)
class RoomMesh:
    """A triangle mesh of the room, ready for ``mitsuba.Mesh``.

    ``vertices`` (N, 3) float32 world metres, ``faces`` (M, 3) int32 (CCW seen
    from the front), ``uv`` (N, 2) float32 in texture tiles, ``material`` a key
    of :func:`~stereohead.scenes.textures.room_textures`, ``tint`` (3,) float32
    linear-RGB factor on the texture.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    material: str
    tint: np.ndarray


# ----------------------------------------------------------------------------- geometry

def _quad(center: np.ndarray, normal: np.ndarray, up: np.ndarray, half_u: float, half_v: float,
          tile: tuple[float, float] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One rectangle facing ``normal``: 4 vertices, 2 CCW triangles, uv (v = 0 at the top edge)."""
    u_dir = np.cross(up, normal)                 # u x up = normal: texture is not mirrored
    hu, hv = u_dir * half_u, up * half_v
    s = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    V = center + s[:, :1] * hu + s[:, 1:] * hv
    F = np.array([[0, 1, 2], [0, 2, 3]])
    if tile is None:
        uv = np.stack([(s[:, 0] + 1) / 2, (1 - s[:, 1]) / 2], -1)
    else:
        uv = np.stack([(s[:, 0] + 1) * half_u / tile[0], (1 - s[:, 1]) * half_v / tile[1]], -1)
    return V, F, uv


_QUAD_CORNERS = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
_BOX_FACES = (np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(6)[:, None, None]).reshape(-1, 3)


def _box_geometry(box: Box, tile: tuple[float, float] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """6 outward-facing quads (24 vertices, 12 triangles), the same as six :func:`_quad` calls.

    Vectorised because rooms are rebuilt for every rendered frame.
    """
    ex, ey, ez = box.axes()
    a, b, c = 0.5 * np.asarray(box.size, dtype=np.float64)
    centre = box.position + ez * c
    normals = np.stack([ey, -ey, ex, -ex, ez, -ez])
    ups = np.stack([ez, ez, ez, ez, ey, -ey])
    half_u = np.array([a, a, b, b, a, a])
    half_v = np.array([c, c, c, c, b, b])
    dist = np.array([b, b, a, a, c, c])
    u_dir = np.cross(ups, normals)
    centers = centre + normals * dist[:, None]
    s = _QUAD_CORNERS
    V = (centers[:, None, :] + s[None, :, :1] * (u_dir * half_u[:, None])[:, None, :]
         + s[None, :, 1:] * (ups * half_v[:, None])[:, None, :]).reshape(-1, 3)
    base_u, base_v = (s[:, 0] + 1) / 2, (1 - s[:, 1]) / 2
    if tile is None:
        uv = np.tile(np.stack([base_u, base_v], -1), (6, 1))
    else:
        uv = np.stack([(2 * base_u)[None] * (half_u / tile[0])[:, None],
                       (2 * base_v)[None] * (half_v / tile[1])[:, None]], -1).reshape(-1, 2)
    return V, _BOX_FACES.copy(), uv


def _merge(parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    Vs, Fs, UVs, off = [], [], [], 0
    for V, F, uv in parts:
        Vs.append(V), Fs.append(F + off), UVs.append(uv)
        off += len(V)
    return np.concatenate(Vs), np.concatenate(Fs), np.concatenate(UVs)


def _table_geometry(box: Box, tile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Top slab + 4 legs (5 boxes)."""
    ex, ey, _ = box.axes()
    w, d, h = box.size
    top_t, leg = 0.03, 0.05
    parts = [_box_geometry(Box(box.position + [0, 0, h - top_t], np.array([w, d, top_t]), box.yaw_deg), tile)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            p = box.position + ex * sx * (w / 2 - leg / 2 - 0.03) + ey * sy * (d / 2 - leg / 2 - 0.03)
            parts.append(_box_geometry(Box(p, np.array([leg, leg, h - top_t]), box.yaw_deg), tile))
    return _merge(parts)


def _chair_geometry(box: Box, tile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seat, backrest and 4 legs (6 boxes); local +y is the direction the sitter faces."""
    ex, ey, _ = box.axes()
    w, d, h = box.size                      # h = backrest top height
    seat_t, leg, back_t = 0.05, 0.035, 0.04
    parts = [_box_geometry(Box(box.position + [0, 0, SEAT_HEIGHT - seat_t], np.array([w, d, seat_t]),
                               box.yaw_deg), tile),
             _box_geometry(Box(box.position - ey * (d / 2 - back_t / 2) + [0, 0, SEAT_HEIGHT],
                               np.array([w, back_t, h - SEAT_HEIGHT]), box.yaw_deg), tile)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            p = box.position + ex * sx * (w / 2 - leg / 2) + ey * sy * (d / 2 - leg / 2)
            parts.append(_box_geometry(Box(p, np.array([leg, leg, SEAT_HEIGHT - seat_t]), box.yaw_deg), tile))
    return _merge(parts)


def _window_frame_geometry(window: Window, tile) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Four bars around the opening, standing WINDOW_FRAME_DEPTH out of the wall."""
    n = window.normal
    t = np.cross(np.array([0.0, 0.0, 1.0]), n)
    fw, fd = WINDOW_FRAME_WIDTH, WINDOW_FRAME_DEPTH
    yaw = WALL_YAW[window.wall]
    c = window.center + n * (fd / 2)
    w, h = window.width, window.height
    bottom = c[2] - h / 2
    parts = []
    for side in (-1, 1):   # jambs
        p = c + t * side * (w / 2 + fw / 2)
        parts.append(_box_geometry(Box(np.array([p[0], p[1], bottom - fw]), np.array([fw, fd, h + 2 * fw]), yaw), tile))
    for z0 in (bottom - fw, bottom + h):   # sill and head
        parts.append(_box_geometry(Box(np.array([c[0], c[1], z0]), np.array([w, fd, fw]), yaw), tile))
    return _merge(parts)


def _mesh(name: str, geometry, tint: np.ndarray) -> RoomMesh:
    V, F, uv = geometry
    return RoomMesh(name, V.astype(np.float32), F.astype(np.int32), uv.astype(np.float32),
                    MESH_MATERIALS[name], np.asarray(tint, dtype=np.float32))


def seated_chair(head_pivot: np.ndarray, torso_forward: np.ndarray, template: Box) -> Box:
    """The chair under a seated person: facing ``torso_forward``, seat just behind the pivot."""
    f = np.asarray(torso_forward, dtype=np.float64)
    f = np.array([f[0], f[1], 0.0]) / np.hypot(f[0], f[1])
    p = np.asarray(head_pivot, dtype=np.float64) - SEAT_BEHIND_PIVOT * f
    yaw = float(np.degrees(np.arctan2(-f[0], f[1])))        # local +y onto f
    return Box(np.array([p[0], p[1], 0.0]), template.size, yaw)


def room_meshes(room: Room, placement=None) -> list[RoomMesh]:
    """Triangle meshes of the room, one per name in :data:`MESH_NAMES`, in that order.

    Parameters
    ----------
    room : Room
    placement : stereohead.scenes.scenario.Placement, optional
        If given and ``placement.seated``, the chair is moved under the person
        (see :func:`seated_chair`); otherwise it stays parked at the table.

    Returns
    -------
    list[RoomMesh]
        Constant length and per-mesh vertex/face counts (see :func:`~stereohead.scenes.room_sampling.mesh_counts`).
    """
    W, D, H = room.width, room.depth, room.height
    tile = lambda name: MATERIAL_TILE_M[MESH_MATERIALS[name]]  # noqa: E731
    ez, ey = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    shell = {
        "floor": (np.array([W / 2, D / 2, 0.0]), ez, ey, W / 2, D / 2),
        "ceiling": (np.array([W / 2, D / 2, H]), -ez, ey, W / 2, D / 2),
        "wall_front": (np.array([W / 2, 0.0, H / 2]), WALL_NORMALS["front"], ez, W / 2, H / 2),
        "wall_back": (np.array([W / 2, D, H / 2]), WALL_NORMALS["back"], ez, W / 2, H / 2),
        "wall_left": (np.array([0.0, D / 2, H / 2]), WALL_NORMALS["left"], ez, D / 2, H / 2),
        "wall_right": (np.array([W, D / 2, H / 2]), WALL_NORMALS["right"], ez, D / 2, H / 2),
    }
    meshes = [_mesh(k, _quad(*v, tile(k)), room.tints[k]) for k, v in shell.items()]
    win = room.window
    meshes.append(_mesh("window_frame", _window_frame_geometry(win, tile("window_frame")), room.tints["window_frame"]))
    meshes.append(_mesh("window_glass", _quad(win.center + win.normal * WINDOW_GLASS_INSET, win.normal, ez,
                                              win.width / 2, win.height / 2, tile("window_glass")),
                        room.tints["window_glass"]))
    pieces = dict(room.pieces)
    if placement is not None and placement.seated:
        pieces["chair"] = seated_chair(placement.head_pivot, placement.torso_forward(), room.pieces["chair"])
    shelf = pieces["shelf"]
    _, sy, _ = shelf.axes()
    books = Box(shelf.position + sy * (shelf.size[1] / 2 + 0.005) + [0, 0, 0.05],
                np.array([shelf.size[0] - 0.06, 0.01, shelf.size[2] - 0.10]), shelf.yaw_deg)
    builders = {"table": _table_geometry, "chair": _chair_geometry}
    for name in MESH_NAMES[8:]:
        box = books if name == "books" else pieces[name]
        geom = builders.get(name, _box_geometry)(box, tile(name))
        meshes.append(_mesh(name, geom, room.tints[name]))
    assert [m.name for m in meshes] == list(MESH_NAMES)
    return meshes
