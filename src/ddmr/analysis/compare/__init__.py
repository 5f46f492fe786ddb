"""``ddmr compare``: tracking-law + velocity-loop combinations on one scenario (and, with
a sweep, on the same robustness draws), ranked by a metric, in one results directory.

A combination is ``TRACKING+LOOP`` (``kbbc+pid``). It becomes scenario overrides, the
``--set KEY=VALUE`` strings of ``ddmr run`` (:func:`combination_overrides`), so every
combination's single run is exactly the run ``ddmr run SCENARIO --set ...`` makes, and
its metrics are the same numbers, bit for bit. The tracking laws are those of
``ddmr.control.protocol.TRACKING_REGISTRY`` (:func:`tracking_names`); the velocity loops
are ddmr's own (:data:`ddmr.control.protocol.REGISTRY`), or a user's ``FILE.py:CLASS``.

With a sweep file, its draws (``runs``, ``seed``, ``parameters``) are applied to SCENARIO
(its ``--set`` overrides included) with each combination's overrides, through the batch
engine: the same draws for every combination. The sweep file's own ``scenario`` and
``controllers`` are not used.

``LOOP = none`` (ideal velocity tracking, no motors) is another robot: those combinations are
ranked apart, after the scenario's robot's (:func:`rank`). A combination the scenario does
not fit (its controller refuses the control period) is skipped with a note (:func:`notes`);
the runs' warnings are said once each, with the combinations they concern
(:func:`grouped_warnings`).

The directory (claimed and written atomically, :func:`ddmr.analysis.outputs.output_directory`)::

    ranking.json, ranking.csv   one record per combination, best first
    report.html                 the single runs overlaid and the ranking table (self-contained)
    figures/*.png               the report's plots as images
    scenario.toml               SCENARIO as compared (--set applied, every default filled in)
"""

from .controllers import CompareError, combination_id, combination_overrides, combinations, loop_names, tracking_names
from .figures import write_figures
from .html import build_html
from .outcome import (Outcome, csv_columns, grouped_warnings, notes, rank_unit, ranked_by_text, ranking_document,
                      ranking_table, table_columns, title, write_csv)
from .planning import CHUNK_SIZE, Combination, Plan, SweepPlan, plan
from .ranking import (DEFAULT_RANK_BY, IDEAL_LABEL, LARGER_IS_BETTER, SWEEP_FRACTIONS, SWEEP_STATS, check_rank_by,
                      default_rank_by, ideal_note, is_ideal, rank, rank_choices, rank_text, rank_value)
from .running import DRAWN_SIGNALS, KEEP_SAMPLES, run_compare

__all__ = [
    "CHUNK_SIZE", "DEFAULT_RANK_BY", "DRAWN_SIGNALS", "IDEAL_LABEL", "KEEP_SAMPLES", "LARGER_IS_BETTER",
    "SWEEP_FRACTIONS", "SWEEP_STATS", "Combination", "CompareError", "Outcome", "Plan", "SweepPlan", "build_html",
    "check_rank_by", "combination_id", "combination_overrides", "combinations", "csv_columns", "default_rank_by",
    "grouped_warnings", "ideal_note", "is_ideal", "loop_names", "notes", "plan", "rank", "rank_choices", "rank_text",
    "rank_unit", "rank_value", "ranked_by_text", "ranking_document", "ranking_table", "run_compare", "table_columns",
    "title", "tracking_names", "write_csv", "write_figures",
]
