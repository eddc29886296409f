"""Validation of trained pose models and of the estimator on held-out renders.

Patterns: :mod:`~stereohead.eval.evaluate` (a model on pattern datasets) and
:mod:`~stereohead.eval.lighting` (changed lighting). The full estimator:
:mod:`~stereohead.eval.frames` (on rendered datasets), :mod:`~stereohead.eval.gate`
(the validation gate and ``validation.json``) over :mod:`~stereohead.eval.suite`
(the default suite); :mod:`~stereohead.eval.ray_share` (how much of the ray's angle a model
reports into its pose). Experiments: :mod:`~stereohead.eval.sweep` (lighting sweeps, their
rows :mod:`~stereohead.eval.sweep_results` and plots :mod:`~stereohead.eval.sweep_plots`)
and :mod:`~stereohead.eval.protocol` (the paper's protocols) over
:mod:`~stereohead.eval.store` (a content-keyed store); :mod:`~stereohead.eval.paper`
holds the paper's figures. The error metrics themselves are
:mod:`stereohead.model.metrics`, which training uses too.
"""
