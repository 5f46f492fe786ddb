"""A sweep's results directory: chunks written as they complete, verified and resumable,
then the per-run table, the summary and the figures.

Layout of ``DIR``::

    sweep.toml, base_scenario.toml   what was swept (the base resolved: every default filled in)
    fingerprint.json                 written with them: sha256 of both (with the ddmr version),
                                     their content, the chunk size and the run count
    chunks/LOOP_START-STOP.SHA256.npz
                                     metrics and position-error traces of runs START..STOP-1
                                     with velocity loop LOOP; SHA256 is the file's own sha256,
                                     and the file holds the fingerprint, LOOP, START and STOP
    runs.csv (runs.parquet)          one row per run and controller: draws and metrics
    summary.json                     mean, p5, p50, p95 per metric and controller,
                                     captured and diverged fractions
    figures/*.png                    metric distributions, the position-error envelope,
                                     each key metric against each swept parameter
    metadata.json                    written last: status "complete"

Every file appears by an atomic rename, so a sweep killed at any moment leaves complete
files only (and hidden ``.NAME.ddmr-XXXXXXXX.partial`` temporaries, which its journal names
and a resume removes). Every file is recorded, with its sha256, in the directory's
manifest or journal (:mod:`ddmr.analysis.outputs`). A chunk's
name carries its checksum, so a chunk and its checksum appear together, in one rename.

:func:`open_sweep` (``--resume``) trusts nothing it has not checked, before any
simulation: the stored files against the fingerprint (a change is refused, naming it),
the chunk size, each chunk's checksum and identity (a damaged chunk is removed and
recomputed; a file in ``chunks/`` that ddmr did not write is left alone and ignored, and a
``chunks/`` or ``figures/`` that is a link is refused).
Problems are :class:`SweepError`, one line naming the directory and what is wrong.

Its modules: :mod:`.store` (the fingerprint, the state, a new directory), :mod:`.resume`
(the checks of ``--resume``), :mod:`.simulate` (the chunks), :mod:`.summary` (runs.csv,
runs.parquet, summary.json, the text table), :mod:`.figures` and :mod:`.assembly` (the
chunks gathered into all of those).
"""

from .assembly import assemble, chunk_files, envelope_runs, read_traces
from .figures import KEY_METRICS, draw_figures, subset
from .resume import open_sweep
from .simulate import compute, compute_chunk
from .store import (CHUNK_ARRAYS, DEFAULT_CHUNK_SIZE, FINGERPRINT, SweepError, SweepState, canonical_json, check_new_out,
                    chunk_label, file_sha256, fingerprint, loop_file_digests, loop_files, prepare, stored_documents,
                    take_lock)
from .summary import controller_summary, path_end_times, summary_table, write_runs_csv, write_runs_parquet

# (the names these two had when the package was one module: tests/sweep/test_engine.py calls them)
_chunk_files, _traces = chunk_files, read_traces

__all__ = ["CHUNK_ARRAYS", "DEFAULT_CHUNK_SIZE", "FINGERPRINT", "KEY_METRICS", "SweepError", "SweepState", "assemble",
           "canonical_json", "check_new_out", "chunk_files", "chunk_label", "compute", "compute_chunk",
           "controller_summary", "draw_figures", "envelope_runs", "file_sha256", "fingerprint", "loop_file_digests",
           "loop_files", "open_sweep", "path_end_times", "prepare", "read_traces", "stored_documents", "subset",
           "summary_table", "take_lock", "write_runs_csv", "write_runs_parquet"]
