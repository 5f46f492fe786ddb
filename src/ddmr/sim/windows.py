"""Where a run's metrics look: the late window, the capture radius, the payload windows.

Shared by the metrics of one run (:func:`ddmr.analysis.metrics.run_metrics`) and the batch
engine's running sums (:mod:`ddmr.sim.batch`).
"""

from __future__ import annotations

import dataclasses

from .._params import check_params, param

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

    late_after_s: float = param(10.0, unit="s", gt=0, description="start of the late window of "
                                "max_position_error_late_m")
    capture_radius_m: float = param(0.05, unit="m", gt=0, description="the path is captured once the "
                                    "position error stays below this")

    def __post_init__(self) -> None:
        check_params(self)


#: The defaults (the paper's windows), as the constants earlier versions exported.
CAPTURE_RADIUS_M = MetricSettings().capture_radius_m
LATE_AFTER_S = MetricSettings().late_after_s
