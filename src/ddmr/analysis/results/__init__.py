"""Reading results directories back: what ``ddmr report`` and ``ddmr animate`` consume.

Two kinds of directory are understood:

- a run directory, as ``ddmr run`` writes it: ``scenario.toml``, ``metadata.json``,
  ``metrics.json`` and ``timeseries.parquet`` and/or ``timeseries.csv`` (the Parquet
  read first);
- a reproduction, as ``ddmr reproduce`` writes it: ``metrics.json`` with the paper's
  ``claims`` and one run directory per run under ``runs/``.

Everything read is checked before it is drawn, and a problem is one
:class:`ResultsError` line naming the file, the key (or line and column) and the value:

- ``scenario.toml`` is validated as a scenario file (``ddmr validate`` lists every
  problem); ``metadata.json`` must give ``status`` (``ok`` or ``diverged``) and, where
  present, ``samples``, ``t_end_s`` and ``diverged_at_s`` of the right types;
  ``metrics.json`` must be an object of numbers or nulls (and ``status``).
- The time series must hold the rows the metadata says (``samples``; for directories
  written before that key existed, ``duration_s / control_period_s + 1`` for a run that
  did not diverge), with ``t`` from 0 strictly increasing to ``t_end_s``, and, when both
  files are there, as many rows in the parquet as in the CSV. ``t, x, y, theta, x_r, y_r``
  must be finite (and ``|x|, |y| <= 1e9`` m, ``|theta| <= 1e6`` rad) in every row but the
  last row of a diverged run.
- A diverged run is a result: its signals stop at the last sample before the divergence
  (the diverged state, which is non-finite or out of bounds, is in ``meta["reason"]``) and
  :attr:`RunData.diverged_at_s` says when.

Limits, so that no file can exhaust the memory: JSON and TOML files up to
:data:`MAX_DOCUMENT_BYTES` (nested at most :data:`MAX_NESTING` levels), time series up to
:data:`ddmr.sim.engine.MAX_SAMPLES` rows (``ddmr run``'s own limit), and a CSV no larger
than that many rows of its columns can take (26 bytes a number).

The reading is split by concern: :mod:`.data` (what is read into, the limits),
:mod:`.documents` (``scenario.toml`` and the JSON files), :mod:`.timeseries` (the signals)
and :mod:`.reader` (the directories); every name is importable from here.
"""

from .data import (MAX_DOCUMENT_BYTES, MAX_HEADING_RAD, MAX_POSITION_M, PLOT_SIGNALS, REQUIRED_SIGNALS, Results,
                   ResultsError, RunData)
from .reader import is_reproduction, load_results, load_run, make_results, written_run

__all__ = ["MAX_DOCUMENT_BYTES", "MAX_HEADING_RAD", "MAX_POSITION_M", "PLOT_SIGNALS", "REQUIRED_SIGNALS", "Results",
           "ResultsError", "RunData", "is_reproduction", "load_results", "load_run", "make_results", "written_run"]
