"""The time series of a run directory (``timeseries.parquet`` first, else ``timeseries.csv``),
read within bounds and checked against its metadata and scenario: rows, times, values."""

from __future__ import annotations

import errno
import io
import math
import os
from pathlib import Path
from typing import BinaryIO

import numpy as np

from ..._files import FileReadError, open_regular
from ...sim.signals import MAX_SAMPLES
from .data import (MAX_HEADING_RAD, MAX_POSITION_M, PLOT_SIGNALS, REQUIRED_SIGNALS, ResultsError, file_problem,
                   shown_value)

_BYTES_PER_NUMBER = 26          # "-1.2345678901234567e-308" and its comma, with room for CRLF


def _open(path: Path) -> BinaryIO:
    """``path`` opened (binary), if it is a regular file: else ``ResultsError``, or
    ``FileNotFoundError`` where there is none (for the caller to say what it means)."""
    try:
        return open_regular(path, "a time series")
    except FileReadError as exc:
        if exc.kind == "missing":
            raise FileNotFoundError(errno.ENOENT, "no such file", str(path)) from None
        raise ResultsError(file_problem(exc)) from None


def _count_rows(path: Path) -> int:
    """Data rows of a CSV (lines after the header), without holding it in memory."""
    lines, last = 0, b"\n"
    with _open(path) as fh:
        while chunk := fh.read(1 << 20):
            lines += chunk.count(b"\n")
            last = chunk[-1:]
    return lines + (last != b"\n") - 1


def _csv_header(path: Path, fh) -> list[str]:
    line = fh.readline(1 << 16)
    if not line.endswith("\n") and len(line) >= 1 << 16:
        raise ResultsError(f"{path}: line 1 is longer than 64 KB: not a time series ddmr wrote")
    header = [c.strip() for c in line.removeprefix("\ufeff").rstrip("\r\n").split(",")]
    if header == [""]:
        raise ResultsError(f"{path}: empty file; expected a header (t,x,y,...) and one row per sample")
    return header


def _read_csv(path: Path, max_rows: int) -> dict[str, np.ndarray]:
    try:
        binary = _open(path)
        size = os.fstat(binary.fileno()).st_size
        with io.TextIOWrapper(binary, encoding="utf-8", newline="") as fh:
            header = _csv_header(path, fh)
            limit = fh.tell() + max_rows * (_BYTES_PER_NUMBER * len(header) + 1)
            if size > limit:
                raise ResultsError(f"{path}: {size:,} bytes, more than {max_rows:,} rows of {len(header)} "
                                   f"numbers can take ({limit:,}); not a time series ddmr wrote")
            try:
                values = np.loadtxt(fh, delimiter=",", comments=None, ndmin=2, encoding=None)
            except ValueError:
                values = None
    except FileNotFoundError:
        raise ResultsError(f"{path.parent}: not a run directory (no timeseries.csv); give a directory "
                           "written by `ddmr run` or `ddmr reproduce`") from None
    except UnicodeDecodeError as exc:
        raise ResultsError(f"{path}: cannot read it (not UTF-8 text: byte {exc.start})") from None
    except OSError as exc:
        raise ResultsError(f"{path}: cannot read it ({exc.strerror or exc.__class__.__name__})") from None
    if values is None:
        _raise_bad_line(path, header)
    if values.size == 0:
        values = values.reshape(0, len(header))
    if values.shape[1] != len(header):
        raise ResultsError(f"{path}: line 2: expected {len(header)} numbers (as the header has columns), "
                           f"got {values.shape[1]}")
    return _named(path, header, values)


def _raise_bad_line(path: Path, header: list[str]):
    """Find the first line that is not ``len(header)`` numbers (the slow way, only on failure)."""
    with io.TextIOWrapper(_open(path), encoding="utf-8", newline="") as fh:
        fh.readline(1 << 16)
        for n, line in enumerate(fh, 2):
            cells = line.rstrip("\r\n").split(",")
            if len(cells) == 1 and not cells[0].strip():
                continue
            if len(cells) != len(header):
                raise ResultsError(f"{path}: line {n}: expected {len(header)} numbers, got {len(cells)} values")
            for name, cell in zip(header, cells):
                try:
                    float(cell)
                except ValueError:
                    raise ResultsError(f"{path}: line {n}: expected {len(header)} numbers; column {name} "
                                       f"is not a number: {shown_value(cell.strip())}") from None
    raise ResultsError(f"{path}: cannot read it as comma-separated numbers")


def _named(path: Path, header: list[str], values: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    for j, name in enumerate(header):
        if not name:
            raise ResultsError(f"{path}: line 1, column {j + 1}: no name")
        if name in out:
            raise ResultsError(f"{path}: line 1: the column {name!r} appears twice")
        out[name] = np.ascontiguousarray(values[:, j], dtype=float)
    return out


def _read_parquet(path: Path) -> dict[str, np.ndarray]:
    """The drawn columns of ``timeseries.parquet``."""
    import pyarrow.parquet as pq
    fh = _open(path)               # a regular file only (pyarrow would read a FIFO or a device)
    try:
        pf = pq.ParquetFile(fh)
        names = pf.schema_arrow.names
        if pf.metadata.num_rows > MAX_SAMPLES + 1:
            raise ResultsError(f"{path}: {pf.metadata.num_rows:,} rows, more than {MAX_SAMPLES + 1:,} "
                               "(ddmr run's limit); not a time series ddmr wrote")
        table = pf.read(columns=[n for n in names if n in PLOT_SIGNALS])
    except ResultsError:
        raise
    except Exception as exc:     # a truncated or foreign file
        raise ResultsError(f"{path}: cannot read it ({exc.__class__.__name__}); if timeseries.csv is "
                           "intact, remove the parquet file to read the CSV instead") from None
    finally:
        fh.close()
    out = {}
    for name in table.column_names:
        try:
            out[name] = np.asarray(table.column(name).to_numpy(), dtype=float)
        except Exception:
            raise ResultsError(f"{path}: column {name}: not numbers "
                               f"({table.schema.field(name).type})") from None
    return out


def _expected_rows(directory: Path, meta: dict, scenario: dict) -> tuple[int | None, float | None, str]:
    """(rows, last t [s], where that comes from) the time series must have, as far as known."""
    sim = scenario["simulation"]
    n = round(sim["duration_s"] / sim["control_period_s"])
    samples = meta.get("samples")
    if samples is not None:
        if samples > n + 1 or (meta["status"] == "ok" and samples != n + 1):
            raise ResultsError(f"{directory / 'metadata.json'}: samples: {samples:,}, but scenario.toml's "
                               f"simulation.duration_s = {sim['duration_s']:g} s at control_period_s = "
                               f"{sim['control_period_s']:g} s make {n + 1:,}"
                               f"{'' if meta['status'] == 'ok' else ' at most'}; one of them was edited: rerun "
                               "the scenario")
        return samples, meta.get("t_end_s"), "metadata.json says"
    if meta["status"] != "ok":           # a diverged run written before `samples` existed
        return None, meta.get("diverged_at_s"), "metadata.json says"
    return n + 1, n * sim["control_period_s"], "the scenario's duration_s / control_period_s give"


def read_timeseries(directory: Path, meta: dict, scenario: dict) -> tuple[Path, dict[str, np.ndarray]]:
    """The time series (parquet first), checked against the metadata and the scenario."""
    parquet, text = directory / "timeseries.parquet", directory / "timeseries.csv"
    rows, t_end, said = _expected_rows(directory, meta, scenario)
    signals = _read_parquet(parquet) if parquet.exists() else None
    if signals is not None:
        path = parquet
        n = len(next(iter(signals.values()))) if signals else 0
        if text.exists():
            try:
                n_csv = _count_rows(text)
            except OSError as exc:
                raise ResultsError(f"{text}: cannot read it ({exc.strerror or exc.__class__.__name__})") from None
            if n_csv != n and (rows is None or n == rows):
                raise ResultsError(f"{text}: holds {n_csv:,} rows, timeseries.parquet {n:,}: one of them was cut "
                                   "or edited; rerun the scenario")
    else:
        path = text
        signals = _read_csv(text, (rows or MAX_SAMPLES + 1))
        n = len(signals.get("t", ()))
    missing = [s for s in REQUIRED_SIGNALS if s not in signals]
    if missing:
        raise ResultsError(f"{path}: lacks the signal(s) {', '.join(missing)}; "
                           "rerun with output.signals = \"all\"")
    if rows is not None and n != rows:
        raise ResultsError(f"{path}: holds {n:,} rows, {said} {rows:,} samples"
                           f"{f' (t = 0 to {t_end:g} s)' if t_end is not None else ''}; the file was cut or "
                           "edited: rerun the scenario")
    if n == 0:
        raise ResultsError(f"{path}: holds no rows")
    _check_time(path, signals["t"], t_end, said)
    return path, signals


def _line(path: Path, k: int) -> str:
    """Where row ``k`` is: ``line N`` of a CSV (header = line 1), ``row N`` of a parquet."""
    return f"line {k + 2}" if path.suffix == ".csv" else f"row {k + 1}"


def _check_time(path: Path, t: np.ndarray, t_end: float | None, said: str) -> None:
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ResultsError(f"{path}: {_line(path, bad[0])}: t = {t[bad[0]]:g}, expected a finite time [s]")
    if t[0] != 0:
        raise ResultsError(f"{path}: {_line(path, 0)}: t = {t[0]:g}, expected 0: a run starts at t = 0")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = back[0] + 1
        raise ResultsError(f"{path}: {_line(path, k)}: t = {t[k]:g} after {t[k - 1]:g}: rows out of time "
                           "order (t must increase)")
    if t_end is not None and not math.isclose(t[-1], t_end, rel_tol=1e-9, abs_tol=1e-12):
        raise ResultsError(f"{path}: ends at t = {t[-1]:g} s, {said} {t_end:g} s; the file was cut or edited: "
                           "rerun the scenario")


def drawn_rows(path: Path, signals: dict, diverged: bool) -> int:
    """How many rows are drawn: all of them, or all but a diverged run's last (its diverged
    state); raises if a drawn value is non-finite or out of range."""
    n = len(signals["t"]) - (1 if diverged else 0)
    bounds = {"x": MAX_POSITION_M, "y": MAX_POSITION_M, "x_r": MAX_POSITION_M, "y_r": MAX_POSITION_M,
              "theta": MAX_HEADING_RAD}
    for name, bound in bounds.items():
        v = signals[name][:n]
        bad = np.flatnonzero(~(np.abs(v) <= bound))
        if bad.size:
            k = bad[0]
            when = (f"before the divergence at t = {signals['t'][-1]:g} s" if diverged
                    else "in a run that did not diverge (status ok)")
            what = "not finite" if not np.isfinite(v[k]) else f"out of range (|{name}| <= {bound:g})"
            raise ResultsError(f"{path}: {_line(path, k)}, column {name}: {name} = {v[k]:g} at t = "
                               f"{signals['t'][k]:g} s, {what}, {when}")
    return n
