"""Scenes as plain data: world frame, rooms, lights, camera placement and head-pose samplers.

Nothing here imports Mitsuba; :mod:`stereohead.render` turns these specs into a
scene. Conventions:

* world frame (:mod:`.frames`): metres, z up, floor z = 0, room x in [0, W],
  y in [0, D]; camera poses are 4x4 camera-to-world matrices with OpenCV axes
  (x right, y down, z forward) of the LEFT camera;
* lights (:mod:`.lighting`): spectra normalised to unit luminous integral, so
  ``Light.intensity`` is candela (point) or cd/m^2 (area); presets in
  ``lighting.toml``;
* rooms (:mod:`.room`): fixed mesh list :data:`MESH_NAMES` with constant vertex
  and face counts; albedo textures from :func:`room_textures`;
* placements (:mod:`.scenario`) and head poses (:mod:`.poses`) are pure
  functions of their generator / ``(seed, index)``.
"""

from stereohead.distance import DISTANCE_LIMITS, check_distance  # the band a user may ask for (render and estimate)
from stereohead.scenes.frames import (
    WORLD_UP,
    forward_from_yaw_tilt,
    look_at,
    pose_from_axes,
    project_world,
    rig_pose,
    rot_z,
    second_camera_to_world,
    translation,
    world_to_camera,
    yaw_tilt_from_forward,
)
from stereohead.scenes.lighting import (
    DEFAULT_LUX,
    FACE_OFFSET_M,
    PRESETS_PATH,
    WAVELENGTHS_NM,
    Light,
    LightingPreset,
    SourceSpec,
    available_spectra,
    build_lights,
    direct_illuminance,
    face_point,
    load_presets,
    luminous_integral,
    parse_preset,
    spectrum_samples,
)
from stereohead.scenes.poses import DEFAULT_GRID_STEPS, FPS, SAMPLERS, PoseRanges, pose_for_index
from stereohead.scenes.room import (
    CAMERA_Y,
    DESK_BACKDROPS,
    MESH_MATERIALS,
    MESH_NAMES,
    ROOM_SPECS,
    Box,
    Room,
    RoomMesh,
    RoomSpec,
    Window,
    room_meshes,
    seated_chair,
)
from stereohead.scenes.room_sampling import mesh_counts, nominal_room, person_zone_y, sample_room
from stereohead.scenes.scenario import (
    DISTANCE_RANGES,
    HEAD_CENTER_ABOVE_PIVOT,
    HEAD_RADIUS,
    SCENARIOS,
    Placement,
    RigOptions,
    distance_band,
    head_in_image,
    sample_placement,
    sample_setup,
)
from stereohead.scenes.textures import MATERIALS, TEXTURE_SIZE, room_textures

__all__ = [
    # frames
    "WORLD_UP", "forward_from_yaw_tilt", "look_at", "pose_from_axes", "project_world", "rig_pose", "rot_z",
    "second_camera_to_world", "translation", "world_to_camera", "yaw_tilt_from_forward",
    # lighting
    "DEFAULT_LUX", "FACE_OFFSET_M", "PRESETS_PATH", "WAVELENGTHS_NM", "Light", "LightingPreset", "SourceSpec",
    "available_spectra", "build_lights", "direct_illuminance", "face_point", "load_presets",
    "luminous_integral", "parse_preset", "spectrum_samples",
    # poses
    "DEFAULT_GRID_STEPS", "FPS", "SAMPLERS", "PoseRanges", "pose_for_index",
    # rooms
    "CAMERA_Y", "DESK_BACKDROPS", "MESH_MATERIALS", "MESH_NAMES", "ROOM_SPECS", "Box", "Room", "RoomMesh",
    "RoomSpec", "Window", "mesh_counts", "nominal_room", "person_zone_y", "room_meshes", "sample_room",
    "seated_chair",
    # scenarios
    "DISTANCE_LIMITS", "DISTANCE_RANGES", "check_distance", "distance_band", "HEAD_CENTER_ABOVE_PIVOT",
    "HEAD_RADIUS", "SCENARIOS", "Placement", "RigOptions",
    "head_in_image", "sample_placement", "sample_setup",
    # textures
    "MATERIALS", "TEXTURE_SIZE", "room_textures",
]
