"""``ddmr report``: one self-contained HTML file comparing runs.

The file needs no network to open: plotly.js, the styles and every plot's data are inside
it. It holds, in order: the paper's claims with holds / does not hold (for a ``ddmr
reproduce`` directory), the scenario of each run, the metrics side by side with the best
value of each row marked, and interactive plots (path vs reference, errors, velocities
against their commands, wheel voltages, currents and torques) with the payload landings and
the reference's switch marked. The same inputs give the same bytes (no time stamp).

Plots carry at most :data:`MAX_POINTS` samples per trace: a longer signal is reduced to the
minimum and the maximum of each of ``MAX_POINTS // 2`` equal stretches, which keeps the
envelope of a chattering signal (plain striding would alias it).
"""

from .document import METRIC_ROWS, best_columns, build_report, escape_html, page, plot_block, plot_specs, write_report
from .plotting import (MAX_POINTS, PALETTE, PAYLOAD_COLOR, SWITCH_COLOR, color, decimate, diverged_text, figures,
                       path_figure, time_figure)
from .scenarios import scenario_rows

__all__ = [
    "MAX_POINTS", "METRIC_ROWS", "PALETTE", "PAYLOAD_COLOR", "SWITCH_COLOR", "best_columns", "build_report", "color",
    "decimate", "diverged_text", "escape_html", "figures", "page", "path_figure", "plot_block", "plot_specs",
    "scenario_rows", "time_figure", "write_report",
]
