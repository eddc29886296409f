"""Pose networks (Seemann, Nickel and Stiefelhagen 2004): training, saving, ensembles, ONNX.

Three-layer perceptrons from 32x24 gray, depth or depth+gray patterns to the head
angles, one net per angle (or one joint net), trained by back-propagation, and a
small CNN (``network="cnn"``)::

    from stereohead import TrainConfig, load_model, open_patterns, save_model, train_pose_model
    from stereohead.train.core import evaluate

    a = open_patterns("data/train-patterns", kind="depth+gray").arrays(detected_only=True)
    model = train_pose_model(a["patterns"], a["pose"], a["identity"], TrainConfig(inputs="depth+gray"))
    save_model(model, "models/depth+gray")
    model = load_model("models/depth+gray")
    model.predict(a["patterns"])             # (N, 3) pan, tilt, roll in degrees
    evaluate(model, a["patterns"], a["pose"])  # MAE and RMSE per angle

Modules: :mod:`~stereohead.train.config` (the settings; no torch, so that the
command line shows the defaults without it), :mod:`~stereohead.train.core` (the
loop), :mod:`~stereohead.train.data` (pattern datasets in),
:mod:`~stereohead.train.io` (model folders out, with the learning curve of
:mod:`~stereohead.train.plots`), :mod:`~stereohead.train.checkpoint` (a stopped
training goes on where it stopped), :mod:`~stereohead.train.ensemble`,
:mod:`~stereohead.train.export` (ONNX), :mod:`~stereohead.train.synthetic`
(known patterns for tests and benchmarks) and :mod:`~stereohead.train.headnet` (the
head net of the ``net`` detector, from rendered full frames). ``stereohead train``,
``ensemble``, ``export`` and ``train-detector`` wrap these. The networks and model loading themselves are robot-side
code (:mod:`stereohead.model`).
"""
