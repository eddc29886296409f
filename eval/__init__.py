"""Validation of trained pose models and of the estimator on held-out renders."""

from stereohead.eval.evaluate import evaluate_patterns, format_report, plot_errors
from stereohead.eval.lighting import format_lighting_transfer, lighting_transfer, plot_lighting_transfer
from stereohead.model.metrics import angle_errors, error_table, summarize_errors

__all__ = ["angle_errors", "summarize_errors", "error_table", "evaluate_patterns", "format_report", "plot_errors",
           "lighting_transfer", "format_lighting_transfer", "plot_lighting_transfer"]
