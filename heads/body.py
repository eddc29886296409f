"""The body's posture: seated, standing or walking, arms and hands, and hands near the face.

A :class:`Posture` is plain numbers (joint angles in degrees, a gesture name),
drawn by :func:`sample_posture` and applied by :func:`pose_body` to a built
person after :func:`~stereohead.heads.assemble.pose_head` has turned the head.
Angles are in the torso's frame (the head frame at rest of :mod:`stereohead.pose`:
x = the person's left, y = down, z = backwards); the spine, neck and shoulders
stay as modelled, so the torso is the frame the head's pose is applied in.

A *gesture* brings one hand to the face: the arm is solved by two-bone inverse
kinematics so that the knuckles reach a point next to a posed landmark (under
the chin, at the ear, on the cheek, at the hair), wherever the head is turned.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from stereohead.heads.skeleton import bone_transforms, skin, swing

#: Postures :func:`sample_posture` draws.
KINDS = ("standing", "walking", "seated")
#: Hand-to-face gestures; values: (landmark, offset from it in the head's own frame, m, with x
#: towards the hand's side, elbow pole direction in the torso frame with x towards that side).
GESTURES = {
    "chin": ("chin", (0.0, 0.045, -0.035), (0.3, 1.0, -0.6)),
    "phone": ("ear", (0.05, 0.02, -0.01), (1.0, 1.0, 0.0)),
    "cheek": ("mouth", (0.055, -0.005, 0.0), (0.5, 1.0, -0.3)),
    "hair": ("ear", (0.035, -0.07, 0.01), (1.0, 0.4, 0.2)),
}
#: The neck's yaw range that :func:`body_turn` respects (head relative to torso), degrees.
NECK_YAW_LIMIT_DEG = 60.0

_FORWARD = np.array([0.0, 0.0, -1.0])
_SIDES = {"l": 1.0, "r": -1.0}


@dataclass(frozen=True)
class Posture:
    """Joint angles of one body pose, degrees (see module docstring for the frame).

    Attributes
    ----------
    kind : {'standing', 'walking', 'seated'}
    arm_abduction, arm_flexion, elbow_flexion : (left, right) tuples
        Upper arm away from the side, upper arm forward, forearm forward from the upper arm.
    hip_flexion, hip_abduction, knee_flexion : (left, right) tuples
        Thigh forward, thigh outward, shin backward from the thigh.
    gesture : str or None
        A key of :data:`GESTURES` (one hand at the face), or None.
    gesture_side : {'l', 'r'}
        The hand that makes the gesture.
    """

    kind: str = "standing"
    arm_abduction: tuple = (8.0, 8.0)
    arm_flexion: tuple = (0.0, 0.0)
    elbow_flexion: tuple = (10.0, 10.0)
    hip_flexion: tuple = (0.0, 0.0)
    hip_abduction: tuple = (3.0, 3.0)
    knee_flexion: tuple = (0.0, 0.0)
    gesture: str | None = None
    gesture_side: str = "r"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"posture kind {self.kind!r} is not one of {KINDS}")
        if self.gesture is not None and self.gesture not in GESTURES:
            raise ValueError(f"gesture {self.gesture!r} is not one of {sorted(GESTURES)}")
        if self.gesture_side not in _SIDES:
            raise ValueError(f"gesture_side must be 'l' or 'r', not {self.gesture_side!r}")

    def record(self) -> dict:
        """JSON-able form (for the sample's metadata)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def sample_posture(seated: bool, rng: np.random.Generator, hands_near_face: float = 0.0,
                   walking: float = 0.3) -> Posture:
    """Draw a posture.

    Parameters
    ----------
    seated : bool
        A seated posture (thighs forward, forearms on the lap or a desk), else standing or walking.
    rng : numpy.random.Generator
    hands_near_face : float
        Probability that one hand is at the face (a gesture of :data:`GESTURES`).
    walking : float
        Probability that a standing person is mid-stride.
    """
    if not 0.0 <= hands_near_face <= 1.0:
        raise ValueError(f"hands_near_face must be in [0, 1], got {hands_near_face}")
    u = rng.uniform
    if seated:
        kind = "seated"
        hip = tuple(float(u(75, 95)) for _ in "lr")
        knee = tuple(float(u(70, 100)) for _ in "lr")
        abd = tuple(float(u(4, 14)) for _ in "lr")
        flex = tuple(float(u(10, 40)) for _ in "lr")
        elbow = tuple(float(u(45, 95)) for _ in "lr")
        hip_abd = tuple(float(u(3, 12)) for _ in "lr")
    else:
        stride = float(u(10, 25)) if u() < walking else 0.0
        kind = "walking" if stride > 0 else "standing"
        lead = 1.0 if u() < 0.5 else -1.0
        hip = (lead * stride, -lead * stride)
        knee = tuple(float(u(0, 6)) + (12.0 if h < 0 else 0.0) for h in hip)
        abd = tuple(float(u(4, 14)) for _ in "lr")
        flex = (-0.7 * hip[0] + float(u(-5, 5)), -0.7 * hip[1] + float(u(-5, 5)))
        elbow = tuple(float(u(5, 30)) for _ in "lr")
        hip_abd = tuple(float(u(1, 5)) for _ in "lr")
    gesture, side = None, "r" if u() < 0.6 else "l"
    if u() < hands_near_face:
        gesture = sorted(GESTURES)[int(rng.integers(len(GESTURES)))]
    return Posture(kind, abd, flex, elbow, hip, hip_abd, knee, gesture, side)


def body_turn(head_yaw_deg: float, wanted_turn_deg: float) -> float:
    """The torso's yaw relative to the camera, as close to ``wanted_turn_deg`` as the neck allows.

    ``head_yaw_deg`` is the head's yaw relative to facing the camera; the torso ends
    within :data:`NECK_YAW_LIMIT_DEG` of it.
    """
    lo, hi = head_yaw_deg - NECK_YAW_LIMIT_DEG, head_yaw_deg + NECK_YAW_LIMIT_DEG
    return float(np.clip(wanted_turn_deg, lo, hi))


def _direction(down_angle: float, forward: float, side: float) -> np.ndarray:
    # A limb direction: straight down, swung outward by `down_angle` and forward by `forward` (degrees).
    a, f = np.radians(down_angle), np.radians(forward)
    return np.array([side * np.sin(a), np.cos(a) * np.cos(f), -np.cos(a) * np.sin(f)])


def _bend(d: np.ndarray, towards: np.ndarray, angle: float) -> np.ndarray:
    # Turn direction d by `angle` degrees towards `towards` (within their plane).
    n = towards - (towards @ d) * d
    norm = np.linalg.norm(n)
    if norm < 1e-9:
        return d
    n /= norm
    a = np.radians(angle)
    return np.cos(a) * d + np.sin(a) * n


def _two_bone(shoulder: np.ndarray, elbow: np.ndarray, end: np.ndarray, target: np.ndarray,
              pole: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Directions of the upper arm and of elbow-to-end that put ``end`` at ``target`` (or as near as it reaches)."""
    a, b = np.linalg.norm(elbow - shoulder), np.linalg.norm(end - elbow)
    to = target - shoulder
    d = float(np.clip(np.linalg.norm(to), abs(a - b) + 1e-4, a + b - 1e-4))
    u = to / np.linalg.norm(to)
    v = pole - (pole @ u) * u
    v /= np.linalg.norm(v)
    cos_alpha = (a * a + d * d - b * b) / (2 * a * d)
    alpha = np.arccos(np.clip(cos_alpha, -1.0, 1.0))
    new_elbow = shoulder + a * (np.cos(alpha) * u + np.sin(alpha) * v)
    new_end = shoulder + d * u
    return (new_elbow - shoulder) / a, (new_end - new_elbow) / b


def bone_rotations(skeleton, heads: np.ndarray, tails: np.ndarray, posture: Posture,
                   landmarks: dict | None = None, head_rotation: np.ndarray | None = None) -> dict[int, np.ndarray]:
    """Global bone rotations of a posture (see :func:`~stereohead.heads.skeleton.bone_transforms`).

    ``landmarks`` (posed, torso frame) and ``head_rotation`` (the head relative to the
    torso) are needed for a gesture only.
    """
    ix = skeleton.index
    rot: dict[int, np.ndarray] = {}
    for s, k in _SIDES.items():
        j = 0 if s == "l" else 1
        # Legs: thigh from down towards forward, shin bent back from the thigh.
        th, ca = ix(f"thigh_{s}"), ix(f"calf_{s}")
        d_thigh = _direction(posture.hip_abduction[j], posture.hip_flexion[j], k)
        rot[th] = swing(tails[th] - heads[th], d_thigh)
        h = np.radians(posture.hip_flexion[j])
        d_shin = _bend(d_thigh, np.array([0.0, np.sin(h), np.cos(h)]), posture.knee_flexion[j])
        rot[ca] = swing(rot[th] @ (tails[ca] - heads[ca]), d_shin) @ rot[th]
        # Arms: upper arm from down, forearm forward of it; the hand follows the forearm.
        up, lo = ix(f"upperarm_{s}"), ix(f"lowerarm_{s}")
        if posture.gesture is not None and posture.gesture_side == s:
            continue
        d_upper = _direction(posture.arm_abduction[j], posture.arm_flexion[j], k)
        rot[up] = swing(tails[up] - heads[up], d_upper)
        d_fore = _bend(d_upper, _FORWARD, posture.elbow_flexion[j])
        rot[lo] = swing(rot[up] @ (tails[lo] - heads[lo]), d_fore) @ rot[up]
    if posture.gesture is not None:
        if landmarks is None or head_rotation is None:
            raise ValueError("a posture with a gesture needs the posed landmarks and the head rotation")
        s, k = posture.gesture_side, _SIDES[posture.gesture_side]
        up, lo = ix(f"upperarm_{s}"), ix(f"lowerarm_{s}")
        knuckles = heads[ix(f"middle_01_{s}")]
        target = gesture_target(posture, landmarks, head_rotation)
        name, _, pole = GESTURES[posture.gesture]
        d_upper, d_end = _two_bone(heads[up], heads[lo], knuckles, target, np.array([k * pole[0], pole[1], pole[2]]))
        rot[up] = swing(tails[up] - heads[up], d_upper)
        rot[lo] = swing(rot[up] @ (knuckles - heads[lo]), d_end) @ rot[up]
    return rot


def settle_feet(asset, posture: Posture, floor_y: float) -> Posture:
    """The posture with each shin swung forward just enough that the sole stays above the floor.

    ``floor_y`` is the floor's height in the torso frame (y down: the pivot's height above
    it). Seated, a long shin under a low seat would go through the floor; the knee then
    opens (the foot moves forward) until the sole touches it.
    """
    sk = asset.skeleton
    heads, tails = asset.joints
    rot = bone_rotations(sk, heads, tails, replace(posture, gesture=None))
    R, t = bone_transforms(sk, heads, rot)
    knees = list(posture.knee_flexion)
    for j, s in enumerate("lr"):
        th, ca, ft = sk.index(f"thigh_{s}"), sk.index(f"calf_{s}"), sk.index(f"foot_{s}")
        knee = R[th] @ heads[ca] + t[th]
        shin = float(np.linalg.norm(heads[ft] - heads[ca]))
        foot = asset.stature.standing - heads[ft][1]  # sole below the ankle, standing
        lowest_ankle = floor_y - foot
        theta_min = np.degrees(np.arccos(np.clip((lowest_ankle - knee[1]) / shin, -1.0, 1.0)))
        if posture.hip_flexion[j] - knees[j] < theta_min:
            knees[j] = float(posture.hip_flexion[j] - theta_min)
    return replace(posture, knee_flexion=tuple(knees))


def gesture_target(posture: Posture, landmarks: dict, head_rotation: np.ndarray) -> np.ndarray:
    """Where the gesturing hand's knuckles go (torso frame)."""
    name, offset, _ = GESTURES[posture.gesture]
    k = _SIDES[posture.gesture_side]
    side = "left" if k > 0 else "right"
    anchor = {"chin": "chin", "ear": f"{side}_ear", "mouth": f"mouth_{side}"}[name]
    off = np.array([k * offset[0], offset[1], offset[2]])
    return np.asarray(landmarks[anchor], np.float64) + np.asarray(head_rotation, np.float64) @ off


def pose_body(asset, posed, posture: Posture, head_rotation: np.ndarray) -> list[np.ndarray]:
    """Skin the person's surface parts into ``posture``.

    Parameters
    ----------
    asset : HeadAsset
    posed : PosedHead
        The head already turned by :func:`~stereohead.heads.assemble.pose_head`.
    posture : Posture
    head_rotation : (3, 3)
        The rotation given to :func:`pose_head` (the head relative to the torso).

    Returns
    -------
    list of (N_k, 3) float32
        Vertices per part (order of ``asset.parts``); parts without skinning rows
        (eyes, hair, glasses) are returned as posed.
    """
    sk = asset.skeleton
    rot = bone_rotations(sk, asset.joints[0], asset.joints[1], posture, posed.landmarks, head_rotation)
    R, t = bone_transforms(sk, asset.joints[0], rot)
    weights = asset.skin_weights
    return [skin(verts, weights[part.name], R, t).astype(np.float32) if part.name in weights else verts
            for part, verts in zip(asset.parts, posed.vertices)]
