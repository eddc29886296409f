"""stereohead: synthetic stereo head-pose data and stereo head-pose estimation.

Conventions (defined once, in :mod:`stereohead.pose` and :mod:`stereohead.rig`):

* units: metres for lengths, degrees for angles at every public interface;
* camera frame: OpenCV (x right, y down, z forward), left camera = reference;
* head pose: (pan, tilt, roll) of the head relative to the left camera frame,
  see :func:`stereohead.pose.pose_to_matrix`;
* images: ``(rows, columns[, channels])`` numpy arrays, RGB channel order, uint8.
"""

__version__ = "0.1.0"
