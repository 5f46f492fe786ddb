"""Where a run's metrics look: the late window, the capture radius, the payload windows.

Shared by the metrics of one run (:func:`ddmr.analysis.metrics.run_metrics`) and the batch
engine's running sums (:mod:`ddmr.sim.batch`).
"""

from __future__ import annotations

import dataclasses
import math

CAPTURE_RADIUS_M = 0.05
LATE_AFTER_S = 10.0
#: Payload landings that get their own window metrics (``payload1_…`` to ``payload3_…``).
MAX_LANDINGS = 3


@dataclasses.dataclass(frozen=True, slots=True, kw_only=True)
class MetricSettings:
    """Where the metrics look (the scenario's ``[metrics]`` section).

    Attributes
    ----------
    late_after_s : float
        Start of the late window of ``max_position_error_late_m`` [s], > 0 (default: the
        paper's 10 s).
    capture_radius_m : float
        The path counts as captured once the position error stays below this [m], > 0.

    >>> MetricSettings(late_after_s=2.0).capture_radius_m
    0.05
    """

    late_after_s: float = LATE_AFTER_S
    capture_radius_m: float = CAPTURE_RADIUS_M

    def __post_init__(self) -> None:
        for name in ("late_after_s", "capture_radius_m"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                raise ValueError(f"`{name}` must be finite and > 0, got {value!r}.")
