"""Analysis: metrics, figures and the paper reproduction (the only place with matplotlib and files)."""

from .metrics import CAPTURE_RADIUS_M, METRIC_UNITS, capture_time_s, run_metrics

__all__ = ["CAPTURE_RADIUS_M", "METRIC_UNITS", "capture_time_s", "run_metrics"]
