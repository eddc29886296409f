"""Sampling rooms: the numbers of a :class:`~stereohead.scenes.room.Room` drawn for a scenario and a distance band.

The layout the numbers fill is described in :mod:`stereohead.scenes.room` (what is where,
which meshes, their fixed topology); here each scenario's bounds (``ROOM_SPECS``), the
desk scenario's backdrops (office, shelf, cabin) and a distance band turn a generator
into one room. The same generator state always gives the same room.
"""

from __future__ import annotations

import colorsys

import numpy as np

from stereohead.scenes.room import (
    BACK_ZONE_GAP,
    CAMERA_Y,
    DESK_BACKDROPS,
    ROOM_SPECS,
    SEAT_HEIGHT,
    WALL_NORMALS,
    WALL_YAW,
    Box,
    Room,
    Window,
    room_meshes,
)

__all__ = ["person_zone_y", "sample_room", "nominal_room", "mesh_counts"]


def _pastel(rng: np.random.Generator, sat: tuple[float, float], val: tuple[float, float]) -> np.ndarray:
    """A random colour tint of limited saturation (hue uniform)."""
    r, g, b = colorsys.hsv_to_rgb(rng.uniform(), rng.uniform(*sat), rng.uniform(*val))
    return np.array([r, g, b])


def _grey(rng: np.random.Generator, lo: float, hi: float, jitter: float = 0.05) -> np.ndarray:
    return rng.uniform(lo, hi) * (1.0 + rng.uniform(-jitter, jitter, 3))


def _sample_tints(rng: np.random.Generator) -> dict[str, np.ndarray]:
    wall = _pastel(rng, (0.0, 0.3), (0.75, 1.0))
    accent = _pastel(rng, (0.1, 0.5), (0.5, 0.95)) if rng.uniform() < 0.35 else wall
    t = {
        "floor": _grey(rng, 0.6, 1.05), "ceiling": _grey(rng, 0.95, 1.05, 0.02),
        "wall_front": wall, "wall_back": accent, "wall_left": wall, "wall_right": wall,
        "window_frame": _grey(rng, 0.85, 1.05, 0.02), "window_glass": np.ones(3),
        "door": _pastel(rng, (0.0, 0.3), (0.6, 1.0)), "picture": np.ones(3),
        "rug": _pastel(rng, (0.0, 0.6), (0.5, 1.05)), "table": _grey(rng, 0.6, 1.05),
        "shelf": _grey(rng, 0.7, 1.05), "books": _grey(rng, 0.8, 1.05),
        "cabinet": _pastel(rng, (0.0, 0.5), (0.4, 1.05)), "chair": _pastel(rng, (0.0, 0.8), (0.4, 1.05)),
    }
    for k in range(3):
        t[f"clutter_{k}"] = _pastel(rng, (0.0, 0.6), (0.5, 1.05))
    return {k: np.clip(v, 0.05, 1.05).astype(np.float32) for k, v in t.items()}


def _on_top(rng: np.random.Generator, support: Box, max_size: tuple[float, float, float]) -> Box:
    """A random box standing on ``support``'s top, fully inside its footprint."""
    ex, ey, _ = support.axes()
    w, d = support.size[:2]
    sx = rng.uniform(0.12, min(max_size[0], w - 0.04))
    sy = rng.uniform(0.12, min(max_size[1], d - 0.04))
    sz = rng.uniform(0.08, max_size[2])
    yaw = rng.uniform(-30.0, 30.0)
    # Rotated footprint half extents in the support's frame: keep the box on the top.
    c, s = abs(np.cos(np.radians(yaw))), abs(np.sin(np.radians(yaw)))
    hx, hy = 0.5 * (sx * c + sy * s), 0.5 * (sx * s + sy * c)
    if hx > w / 2 - 0.01 or hy > d / 2 - 0.01:
        yaw, hx, hy = 0.0, sx / 2, sy / 2
    ox = rng.uniform(-(w / 2 - hx - 0.01), w / 2 - hx - 0.01)
    oy = rng.uniform(-(d / 2 - hy - 0.01), d / 2 - hy - 0.01)
    p = support.position + ex * ox + ey * oy
    return Box(np.array([p[0], p[1], support.top]), np.array([sx, sy, sz]), support.yaw_deg + yaw)


def _wall_item(wall: str, s: float, bottom: float, size: tuple[float, float, float], W: float, D: float) -> Box:
    """A box hung on (or standing against) a wall: ``s`` = centre along the wall (x or y), local +y = inward."""
    n = WALL_NORMALS[wall]
    base = {"front": (s, 0.0), "back": (s, D), "left": (0.0, s), "right": (W, s)}[wall]
    p = np.array([base[0], base[1], bottom]) + n * (size[1] / 2)
    return Box(p, np.array(size, dtype=np.float64), WALL_YAW[wall])


def person_zone_y(scenario: str, distance: tuple[float, float] | None = None) -> tuple[float, float]:
    """The y range of the head pivot for a camera-to-head distance band (default: the scenario's own).

    The camera stands at :data:`CAMERA_Y` from the front wall; a head ``lo..hi`` m from it lies
    between ``0.7 lo`` (a camera high above, or the head off to the side) and ``hi`` beyond it.
    """
    if distance is None:
        return ROOM_SPECS[scenario].person_y
    lo, hi = (float(d) for d in distance)
    cam_lo, cam_hi = CAMERA_Y[scenario]
    return (round(cam_lo + 0.7 * lo, 6), round(cam_hi + hi + 0.1, 6))


def _cabin_tints(rng: np.random.Generator, tints: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """A car interior's dark plastics and fabrics, a light headliner, dark seats and mats."""
    panel = _grey(rng, 0.08, 0.3)
    t = dict(tints, floor=_grey(rng, 0.05, 0.15), ceiling=_grey(rng, 0.35, 0.7), wall_front=panel,
             wall_back=_grey(rng, 0.08, 0.3), wall_left=panel, wall_right=panel, door=panel,
             window_frame=_grey(rng, 0.05, 0.2), rug=_grey(rng, 0.05, 0.2))
    seat = _pastel(rng, (0.0, 0.3), (0.1, 0.4))
    for name in ("table", "shelf", "cabinet", "chair"):
        t[name] = seat
    return {k: np.clip(v, 0.04, 1.05).astype(np.float32) for k, v in t.items()}


def sample_room(scenario: str, rng: np.random.Generator, distance: tuple[float, float] | None = None) -> Room:
    """Sample a room for ``scenario`` (a key of :data:`ROOM_SPECS`).

    Parameters
    ----------
    scenario : {'portrait', 'robot', 'studio', 'desk'}
    rng : numpy.random.Generator
    distance : (lo, hi), optional
        Camera-to-head band (m) the room must hold (:func:`person_zone_y`); default the
        scenario's own, which draws the same rooms as before the option existed.

    Returns
    -------
    Room
    """
    if scenario not in ROOM_SPECS:
        raise ValueError(f"unknown scenario {scenario!r}; expected one of {tuple(ROOM_SPECS)}")
    spec = ROOM_SPECS[scenario]
    person_y = person_zone_y(scenario, distance)
    backdrop = "room" if scenario != "desk" else DESK_BACKDROPS[int(rng.integers(0, len(DESK_BACKDROPS)))]
    y_back = person_y[1] + BACK_ZONE_GAP
    if backdrop == "cabin":
        W, H = float(rng.uniform(1.4, 1.8)), float(rng.uniform(1.65, 1.8))
        D = y_back + float(rng.uniform(0.6, 0.9))
    else:
        W, D, H = (float(rng.uniform(*r)) for r in (spec.width, spec.depth, spec.height))
        if backdrop == "shelf":  # the back wall just behind the furniture
            D = y_back + float(rng.uniform(0.5, 0.7))
        # a far distance band moves the person zone back: the room grows to hold the back furniture
        D = max(D, y_back + 0.9)
    window_y_max = spec.window_y_max if distance is None else max(1.0, min(spec.window_y_max, person_y[0] + 0.3))
    zone = (0.5, W - 0.5, person_y[0], person_y[1])
    back_depth = D - y_back

    # Window: front wall beside the camera, or a side wall in front of the face (a cabin's side windows).
    wall = ("front", "left", "right")[rng.integers(0, 3)]
    if backdrop == "cabin" and wall == "front":
        wall = "left"
    sill = rng.uniform(0.8, 1.0)
    wh = rng.uniform(min(1.1, H - sill - 0.3), min(1.6, H - sill - 0.25))
    if wall == "front":
        ww = rng.uniform(1.0, 2.0)
        s = rng.uniform(0.3 + ww / 2, W - 0.3 - ww / 2)
        centre = np.array([s, 0.0, sill + wh / 2])
    else:
        ww = rng.uniform(min(1.0, window_y_max - 0.35), min(1.8, window_y_max - 0.35))
        s = rng.uniform(0.25 + ww / 2, window_y_max - ww / 2)
        centre = np.array([0.0 if wall == "left" else W, s, sill + wh / 2])
    window = Window(wall, centre, float(ww), float(wh))

    # Back wall: shelf, cabinet and table side by side in random order (a shelf backdrop: a wide
    # shelf in the middle, behind the person).
    widths = {"shelf": rng.uniform(0.8, 1.2), "cabinet": rng.uniform(0.6, 1.0), "table": rng.uniform(1.1, 1.6)}
    if backdrop == "shelf":
        widths["shelf"] *= 2.0
    span = W - 0.2
    total = sum(widths.values()) + 0.3
    if total > span:                                  # narrow room: shrink proportionally
        widths = {k: v * (span - 0.3) / (total - 0.3) for k, v in widths.items()}
    gaps = rng.dirichlet(np.ones(4)) * (span - sum(widths.values()))
    order = [("shelf", "cabinet", "table")[k] for k in rng.permutation(3)]
    if backdrop == "shelf":
        order.remove("shelf")
        order.insert(1, "shelf")
    pieces: dict[str, Box] = {}
    x = 0.1
    for k, name in enumerate(order):
        x += gaps[k]
        w = widths[name]
        if name == "shelf":
            size = (w, rng.uniform(0.3, 0.4), rng.uniform(min(1.5, H - 0.6), min(2.1, H - 0.5)))
        elif name == "cabinet":
            size = (w, rng.uniform(0.4, 0.5), min(rng.uniform(0.75, 1.1), H - 0.35))
        else:
            size = (w, rng.uniform(min(0.65, back_depth - 0.1), min(0.9, back_depth - 0.05)),
                    rng.uniform(0.72, 0.77))
        # The table may stand a little out from the wall (its parked chair stays out of the person zone).
        gap_to_wall = rng.uniform(0.0, 0.05 if name != "table" else min(0.2, max(0.0, back_depth - size[1] - 0.02)))
        box = _wall_item("back", x + w / 2, 0.0, size, W, D)
        pieces[name] = Box(box.position + np.array([0.0, -gap_to_wall, 0.0]), box.size, box.yaw_deg)
        x += w

    # Clutter: on the table, on the cabinet and on top of the shelf.
    pieces["clutter_0"] = _on_top(rng, pieces["table"], (0.45, 0.35, 0.35))
    pieces["clutter_1"] = _on_top(rng, pieces["cabinet"], (0.40, 0.35, min(0.40, H - pieces["cabinet"].top - 0.05)))
    pieces["clutter_2"] = _on_top(rng, pieces["shelf"], (0.45, 0.30, min(0.40, H - pieces["shelf"].top - 0.05)))

    # Picture over the cabinet or the table, on the back wall.
    under = pieces["cabinet" if rng.uniform() < 0.5 else "table"]
    pw, ph = rng.uniform(0.4, 0.9), rng.uniform(0.3, 0.7)
    pw = min(pw, under.size[0])              # stays clear of the neighbouring pieces
    low = min(max(under.top + 0.25, 1.1), H - 0.15)
    bottom = rng.uniform(low, max(low, min(1.5, H - 0.2 - ph)))
    ph = max(0.02, min(ph, H - 0.1 - bottom))
    pieces["picture"] = _wall_item("back", float(under.position[0]), bottom, (pw, 0.02, ph), W, D)

    # Door on a side wall without the window.
    door_wall = ("left", "right")[rng.integers(0, 2)] if wall == "front" else ("right" if wall == "left" else "left")
    dw, dh = rng.uniform(0.8, 0.95), rng.uniform(min(2.0, H - 0.2), min(2.15, H - 0.15))
    ds = rng.uniform(0.3 + dw / 2, D - 0.3 - dw / 2)
    pieces["door"] = _wall_item(door_wall, ds, 0.0, (dw, 0.04, dh), W, D)

    # Rug under the person zone (flat, so it hides nothing).
    rw, rd = rng.uniform(min(1.6, W - 0.4), min(2.6, W - 0.4)), rng.uniform(1.2, 2.2)
    rx = rng.uniform(0.2 + rw / 2, W - 0.2 - rw / 2)
    ry = np.clip(rng.uniform(zone[2], zone[3]), 0.2 + rd / 2, D - 0.2 - rd / 2)
    pieces["rug"] = Box(np.array([rx, ry, 0.0]), np.array([rw, rd, 0.004]), rng.uniform(-5.0, 5.0))

    # Chair, parked in front of the table, facing it (local +y = sitter's facing, towards +y).
    table = pieces["table"]
    chair_size = np.array([0.44, 0.42, SEAT_HEIGHT + rng.uniform(0.40, 0.48)])
    cx = table.position[0] + rng.uniform(-0.2, 0.2) * table.size[0]
    cy = table.position[1] - table.size[1] / 2 - chair_size[1] / 2 - 0.02
    pieces["chair"] = Box(np.array([cx, cy, 0.0]), chair_size, rng.uniform(-10.0, 10.0))

    tints = _sample_tints(rng)
    if backdrop == "cabin":
        tints = _cabin_tints(rng, tints)
    return Room(scenario, W, D, H, window, pieces, tints, zone, backdrop)


def nominal_room(scenario: str, distance: tuple[float, float] | None = None) -> Room:
    """A fixed (seed-0) room of ``scenario`` (for the distance band), used when no room is given."""
    return sample_room(scenario, np.random.default_rng(0), distance)


def mesh_counts() -> dict[str, tuple[int, int]]:
    """``name -> (vertices, faces)`` of every room mesh; the same for every room and scenario."""
    return {m.name: (len(m.vertices), len(m.faces)) for m in room_meshes(nominal_room("portrait"))}
