"""stereohead: synthetic stereo head-pose data and stereo head-pose estimation.

Conventions (defined once, in :mod:`stereohead.pose` and :mod:`stereohead.rig`):

* units: metres for lengths, degrees for angles at every public interface;
* camera frame: OpenCV (x right, y down, z forward), left camera = reference;
* head pose: (pan, tilt, roll) of the head relative to the left camera frame,
  see :func:`stereohead.pose.pose_to_matrix`;
* images: ``(rows, columns[, channels])`` numpy arrays, RGB channel order, uint8.

The names a program imports are available here (``from stereohead import
Estimator``); each is imported from its module on first use, so ``import
stereohead`` loads no torch, OpenCV or Mitsuba. ``docs/api.md`` lists them.
"""

from stereohead._lazy import lazy_exports

__version__ = "0.1.0"

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    # conventions
    "stereohead.pose": ("Pose", "pose_to_matrix", "matrix_to_pose"),
    "stereohead.rig": ("StereoRig",),
    "stereohead.errors": ("UserError", "InputNotFoundError"),
    # the estimator (what runs on the robot)
    "stereohead.runtime.estimator": ("Estimator", "EstimateResult"),
    "stereohead.runtime.tracking": ("FilterSettings", "PoseFilter"),
    "stereohead.runtime.coverage": ("TrainedCamera", "CoverageWarning"),
    "stereohead.frontend.pipeline": ("FrontEnd", "FrontEndResult"),
    "stereohead.frontend.track": ("TrackSettings",),
    "stereohead.frontend.stereo": ("StereoSettings", "DisparityMap", "compute_disparity", "window_disparity",
                                   "depth_from_disparity"),
    "stereohead.frontend.refine": ("refine_disparity",),
    "stereohead.frontend.residual": ("CalibrationResidual", "estimate_residual", "undo_residual"),
    "stereohead.frontend.pattern": ("extract_pattern", "pattern_box"),
    "stereohead.frontend.aim": ("Aim", "aimed_pose", "camera_pose", "box_ray_angles", "remove_ray_share"),
    "stereohead.frontend.detect.base": ("HeadDetection",),
    "stereohead.frontend.detect": ("make_detector", "DETECTORS"),
    "stereohead.model.loading": ("PoseModel", "load_model"),
    "stereohead.model.validation": ("check_validated",),
    # real cameras
    "stereohead.camera.rigfile": ("StereoCalibration", "load_rig", "save_rig", "load_calibration"),
    "stereohead.camera.calibrate": ("Board", "calibrate_stereo"),
    "stereohead.camera.rectify": ("rectify_folder",),
    "stereohead.camera.resize": ("PairResize", "resize_rig", "load_resize", "resize_folder"),
    "stereohead.camera.formats": ("read_calibration", "write_calibration"),
    "stereohead.live.sources": ("ImagePairFrames", "DatasetFrames"),
    "stereohead.live.capture": ("camera_frames", "video_pair_frames", "side_by_side_video_frames"),
    "stereohead.live.outputs": ("run_estimator",),
    # datasets (numpy only)
    "stereohead.data.renders": ("RenderDataset", "open_dataset"),
    "stereohead.data.patterns": ("PatternDataset", "PatternWriter", "open_patterns"),
    "stereohead.data.errors": ("DatasetError", "DatasetMismatchError", "NotADatasetError", "CorruptShardError"),
    # the data side: rendering, patterns, training, evaluation
    "stereohead.render.config": ("RenderConfig", "load_config"),
    "stereohead.render.runner": ("render_dataset",),
    "stereohead.patterns.build": ("build_patterns", "measure_box_errors"),
    "stereohead.patterns.box_errors": ("BoxErrors", "load_box_errors"),
    "stereohead.train.config": ("TrainConfig",),
    "stereohead.train.core": ("train_pose_model",),
    "stereohead.train.io": ("save_model",),
    "stereohead.eval.gate": ("Thresholds", "validate_model"),
    "stereohead.eval.ray_share": ("measure_ray_share",),
    "stereohead.eval.sweep": ("SweepConfig", "load_sweep", "run_sweep", "list_presets"),
    "stereohead.eval.protocol": ("run_protocol",),
    "stereohead.eval.store": ("Store",),
})
