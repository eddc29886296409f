"""Scenes as plain data: world frame, rooms, lights, camera placement and head-pose samplers.

Nothing here imports Mitsuba; :mod:`stereohead.render` turns these specs into a
scene. Conventions:

* world frame (:mod:`~stereohead.scenes.frames`): metres, z up, floor z = 0, room x in [0, W],
  y in [0, D]; camera poses are 4x4 camera-to-world matrices with OpenCV axes
  (x right, y down, z forward) of the LEFT camera;
* lights (:mod:`~stereohead.scenes.lighting`): spectra normalised to unit luminous integral, so
  ``Light.intensity`` is candela (point) or cd/m^2 (area); presets in
  ``lighting.toml``;
* rooms (:mod:`~stereohead.scenes.room`, drawn by
  :mod:`~stereohead.scenes.room_sampling`): fixed mesh list ``MESH_NAMES`` with
  constant vertex and face counts; albedo textures from
  :mod:`~stereohead.scenes.textures`;
* placements (:mod:`~stereohead.scenes.scenario`) and head poses
  (:mod:`~stereohead.scenes.poses`) are pure functions of their generator /
  ``(seed, index)``; the distance band a user gives is checked by
  :mod:`stereohead.distance`.
"""
