"""Pose networks (Seemann, Nickel and Stiefelhagen 2004): training, saving, ensembles, ONNX.

Three-layer perceptrons from 32x24 gray, depth or depth+gray patterns to the head
angles, one net per angle (or one joint net), trained by back-propagation, and a
small CNN (``network="cnn"``)::

    from stereohead import TrainConfig, load_model, open_patterns, save_model, train_pose_model
    from stereohead.train import evaluate

    a = open_patterns("data/train-patterns", kind="depth+gray").arrays(detected_only=True)
    model = train_pose_model(a["patterns"], a["pose"], a["identity"], TrainConfig(inputs="depth+gray"))
    save_model(model, "models/depth+gray")
    model = load_model("models/depth+gray")
    model.predict(a["patterns"])             # (N, 3) pan, tilt, roll in degrees
    evaluate(model, a["patterns"], a["pose"])  # MAE and RMSE per angle

``stereohead train``, ``ensemble`` and ``export`` wrap these. The networks and
model loading themselves are robot-side code (:mod:`stereohead.model`). The names
are imported on first use, so that :mod:`stereohead.train.config` (the defaults
the command line shows) loads without torch.
"""

from stereohead._lazy import lazy_exports

__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "stereohead.train.config": ("TrainConfig", "OPTIMIZERS", "SCHEDULES", "NETWORKS"),
    "stereohead.train.core": ("train_pose_model", "split_identities", "evaluate"),
    "stereohead.train.ensemble": ("ensemble_models",),
    "stereohead.train.io": ("save_model",),
    "stereohead.train.export": ("export_onnx",),
    "stereohead.train.data": ("load_pattern_sets",),
    "stereohead.train.synthetic": ("synthetic_patterns",),
})
