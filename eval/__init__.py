"""Validation of trained pose models and of the estimator on held-out renders."""

from .metrics import angle_errors, error_table, summarize_errors
from .validate import evaluate_patterns, format_report, plot_errors

__all__ = ["angle_errors", "summarize_errors", "error_table", "evaluate_patterns", "format_report", "plot_errors"]
