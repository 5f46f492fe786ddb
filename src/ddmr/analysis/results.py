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
"""

from __future__ import annotations

import dataclasses
import errno
import io
import json
import math
import os
from pathlib import Path
from types import MappingProxyType
from typing import Any, BinaryIO

import numpy as np

from .._files import FileReadError, open_regular, read_limited
from ..scenario.load import MAX_INPUT_BYTES, MAX_NESTING, nesting_depth, read_toml
from ..sim.engine import MAX_SAMPLES

#: Signals a report or an animation draws; a run without some of them is drawn without those.
PLOT_SIGNALS = ("t", "x_r", "y_r", "theta_r", "v_r", "omega_r", "x", "y", "theta", "v", "omega",
                "i_R", "i_L", "e_x", "e_y", "e_theta", "v_c", "omega_c", "u_R", "u_L", "tau_R", "tau_L",
                "position_error", "mass")
#: Signals without which a run cannot be drawn at all.
REQUIRED_SIGNALS = ("t", "x", "y", "theta", "x_r", "y_r")
#: Largest scenario.toml, metrics.json or metadata.json read [bytes] (as any input file).
MAX_DOCUMENT_BYTES = MAX_INPUT_BYTES
#: Largest |x|, |y| [m] and |theta| [rad] drawn (|theta| as the simulator's divergence bound).
MAX_POSITION_M, MAX_HEADING_RAD = 1e9, 1e6
_BYTES_PER_NUMBER = 26          # "-1.2345678901234567e-308" and its comma, with room for CRLF


class ResultsError(ValueError):
    """A results directory that cannot be read; the message names the path and the fix."""


@dataclasses.dataclass(frozen=True, eq=False)
class RunData:
    """One run read back from its results directory.

    Attributes
    ----------
    label : str
        Name shown in legends (the scenario's ``name``, else the directory name).
    path : Path
        The run directory.
    scenario : Mapping
        The resolved scenario (``scenario.toml``, validated) as nested dicts.
    metrics, meta : Mapping
        ``metrics.json`` and ``metadata.json``.
    signals : Mapping[str, ndarray (T,)]
        The time series by name (SI units, see :data:`ddmr.sim.engine.SIGNAL_UNITS`); for a
        diverged run, up to the last sample before the divergence.
    diverged_at_s : float or None
        When the run diverged [s] (its last logged sample), None if it did not.
    """

    label: str
    path: Path
    scenario: Any
    metrics: Any
    meta: Any
    signals: Any
    diverged_at_s: float | None = None

    def __post_init__(self) -> None:
        for arr in self.signals.values():
            arr.flags.writeable = False
        object.__setattr__(self, "signals", MappingProxyType(dict(self.signals)))

    @property
    def t_s(self) -> np.ndarray:
        return self.signals["t"]

    @property
    def t_end_s(self) -> float:
        """Where the run ends [s]: its last sample, or when it diverged."""
        return float(self.t_s[-1]) if self.diverged_at_s is None else float(self.diverged_at_s)

    @property
    def control_period_s(self) -> float:
        """The logging interval [s] (the scenario's, else the first step of ``t``)."""
        period = self.scenario.get("simulation", {}).get("control_period_s")
        if isinstance(period, (int, float)) and not isinstance(period, bool) and period > 0:
            return float(period)
        return float(self.t_s[1] - self.t_s[0]) if len(self.t_s) > 1 else 1.0

    @property
    def payloads(self) -> list[dict]:
        """The payload events, ``[{mass_kg, time_s, offset_m}, ...]``, by landing time."""
        events = self.scenario.get("disturbances", {}).get("payload", [])
        return sorted(({"offset_m": 0.0, **e} for e in events), key=lambda e: e["time_s"])

    @property
    def actuator_kind(self) -> str:
        """``"dc"``, ``"torque"`` or ``"velocity"`` (the scenario's ``actuator.kind``)."""
        return self.scenario.get("actuator", {}).get("kind", "dc")

    @property
    def is_dc(self) -> bool:
        return self.actuator_kind == "dc"


@dataclasses.dataclass(frozen=True)
class Results:
    """The runs of one or more results directories and, for a reproduction, its claims."""

    runs: tuple[RunData, ...]
    claims: tuple[dict, ...] = ()
    study: Any = None          # a reproduction's metrics.json without its runs: gains, setting, ...
    sources: tuple[str, ...] = ()


# ---------------------------------------------------------------- small helpers

def _shown(value, limit: int = 40) -> str:
    """``repr(value)``, cut to ``limit`` characters (a message stays one short line)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _read_text(path: Path, what: str) -> str:
    """The UTF-8 text of ``path`` (a leading BOM dropped), at most :data:`MAX_DOCUMENT_BYTES`;
    a regular file only (a FIFO, a device or a directory is refused unread)."""
    try:
        raw = read_limited(path, MAX_DOCUMENT_BYTES, what)
    except FileReadError as exc:
        if exc.kind == "missing":
            raise ResultsError(f"{path.parent}: not a results directory (no {path.name}); "
                               "give a directory written by `ddmr run` or `ddmr reproduce`") from None
        if exc.kind == "too-large":
            raise ResultsError(f"{path}: larger than {MAX_DOCUMENT_BYTES:,} bytes, the limit for {what}; "
                               "not a file ddmr wrote") from None
        raise ResultsError(_file_problem(exc)) from None
    try:
        return raw.decode("utf-8").removeprefix("\ufeff")
    except UnicodeDecodeError as exc:
        raise ResultsError(f"{path}: cannot read it (not UTF-8 text: byte {exc.start})") from None


def _read_json(path: Path) -> dict:
    text = _read_text(path, "a JSON file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ResultsError(f"{path}: cannot read it (JSONDecodeError: {exc})") from None
    except RecursionError:
        deep = True
    else:
        deep = nesting_depth(data) > MAX_NESTING
    if deep:
        raise ResultsError(f"{path}: cannot read it (nested more than {MAX_NESTING} levels deep)")
    if not isinstance(data, dict):
        raise ResultsError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


# ---------------------------------------------------------------- the documents

def _read_scenario(path: Path) -> dict:
    """``scenario.toml``, validated as a scenario file and returned fully resolved, as data
    only: a user's ``velocity_loop = "FILE.py:CLASS"`` is never imported (its section is
    checked as plain data; what the report needs of it is in ``metadata.json``'s ``plugin``)."""
    from ..scenario import ScenarioError, validate_data
    if not path.exists():
        raise ResultsError(f"{path.parent}: not a results directory (no {path.name}); "
                           "give a directory written by `ddmr run` or `ddmr reproduce`")
    try:
        data = read_toml(path)
    except ScenarioError as exc:
        raise ResultsError(exc.problems[0]) from None
    try:
        scenario = validate_data(data, source=str(path), base_dir=path.parent, allow_code=False)
    except ScenarioError as exc:
        more = len(exc.problems) - 1
        raise ResultsError(exc.problems[0] + (f" (and {more} more problem{'s' * (more > 1)}: "
                                              f"`ddmr validate {path}` lists them)" if more else "")) from None
    except RecursionError:
        raise ResultsError(f"{path}: cannot read it (nested too deeply)") from None
    return scenario.model_dump(mode="json", exclude_none=True)


def _check_meta(path: Path, meta: dict) -> None:
    """The keys of ``metadata.json`` that are read: status, reason, samples, t_end_s, diverged_at_s,
    warnings and assumptions (lists of strings)."""
    if "status" not in meta:
        raise ResultsError(f"{path}: status: missing (expected \"ok\" or \"diverged\")")
    if meta["status"] not in ("ok", "diverged"):
        raise ResultsError(f"{path}: status: expected \"ok\" or \"diverged\", got {_shown(meta['status'])}")
    if meta.get("reason") is not None and not isinstance(meta["reason"], str):
        raise ResultsError(f"{path}: reason: expected a string or null, got {_shown(meta['reason'])}")
    samples = meta.get("samples")
    if samples is not None and not (isinstance(samples, int) and not isinstance(samples, bool)
                                    and 1 <= samples <= MAX_SAMPLES + 1):
        raise ResultsError(f"{path}: samples: expected a whole number from 1 to {MAX_SAMPLES + 1:,}, "
                           f"got {_shown(samples)}")
    for key in ("t_end_s", "diverged_at_s"):
        value = meta.get(key)
        if value is not None and not (_is_number(value) and math.isfinite(value) and value >= 0):
            raise ResultsError(f"{path}: {key}: expected a finite number >= 0 [s], got {_shown(value)}")
    for key in ("warnings", "assumptions"):
        value = meta.get(key, [])
        if not (isinstance(value, list) and all(isinstance(w, str) for w in value)):
            raise ResultsError(f"{path}: {key}: expected a list of strings, got {_shown(value)}")


def _check_metrics(path: Path, metrics: dict) -> None:
    """A run's ``metrics.json``: every value a number or null, ``status`` a string."""
    for key, value in metrics.items():
        if key == "status":
            if not isinstance(value, str):
                raise ResultsError(f"{path}: status: expected a string, got {_shown(value)}")
        elif value is not None and not _is_number(value):
            raise ResultsError(f"{path}: {_shown(key)[1:-1]}: expected a number or null, got {_shown(value)}")


def _check_study(path: Path, doc: dict) -> None:
    """The keys of a reproduction's ``metrics.json`` that the report reads."""
    def fail(key, expected, value):
        raise ResultsError(f"{path}: {key}: expected {expected}, got {_shown(value)}")
    claims = doc.get("claims", [])
    if not isinstance(claims, list):
        fail("claims", "a list", claims)
    for i, c in enumerate(claims):
        if not isinstance(c, dict):
            fail(f"claims[{i}]", "an object", c)
        for key, kind, name in (("claim", str, "a string"), ("evidence", str, "a string"),
                                ("holds", bool, "true or false")):
            if not isinstance(c.get(key), kind):
                fail(f"claims[{i}].{key}", name, c.get(key))
    runs = doc.get("runs", [])
    if not isinstance(runs, list):
        fail("runs", "a list", runs)
    for i, r in enumerate(runs):
        if not isinstance(r, dict):
            fail(f"runs[{i}]", "an object", r)
        for key in ("scenario", "controller"):
            if not isinstance(r.get(key), str):
                fail(f"runs[{i}].{key}", "a string", r.get(key))
    if "gains" in doc and not isinstance(doc["gains"], str):
        fail("gains", "a string", doc["gains"])
    setting = doc.get("setting", {})
    if not isinstance(setting, dict):
        fail("setting", "an object", setting)
    for key in ("label", "why"):
        if key in setting and not isinstance(setting[key], str):
            fail(f"setting.{key}", "a string", setting[key])
    assumptions = doc.get("assumptions", [])
    if not (isinstance(assumptions, list) and all(isinstance(a, str) for a in assumptions)):
        fail("assumptions", "a list of strings", assumptions)


# ---------------------------------------------------------------- the time series

def _file_problem(exc: FileReadError) -> str:
    """One line for a file of a results directory that cannot be read (not a missing one)."""
    reason = exc.reason.removeprefix("cannot read it: ")
    return f"{exc.path}: {reason}" if exc.kind == "not-regular" else f"{exc.path}: cannot read it ({reason})"


def _open(path: Path) -> BinaryIO:
    """``path`` opened (binary), if it is a regular file: else ``ResultsError``, or
    ``FileNotFoundError`` where there is none (for the caller to say what it means)."""
    try:
        return open_regular(path, "a time series")
    except FileReadError as exc:
        if exc.kind == "missing":
            raise FileNotFoundError(errno.ENOENT, "no such file", str(path)) from None
        raise ResultsError(_file_problem(exc)) from None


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
                                       f"is not a number: {_shown(cell.strip())}") from None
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


def _read_timeseries(directory: Path, meta: dict, scenario: dict) -> tuple[Path, dict[str, np.ndarray]]:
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


def _drawn_rows(path: Path, signals: dict, diverged: bool) -> int:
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


def load_run(directory: Path | str, label: str | None = None) -> RunData:
    """Read one run directory (see the module docstring); raises :class:`ResultsError`."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ResultsError(f"{directory}: " + ("is a file, not a results directory" if directory.exists()
                                               else "no such results directory"))
    for names in (("scenario.toml",), ("timeseries.csv", "timeseries.parquet"), ("metrics.json",),
                  ("metadata.json",)):
        if not any((directory / n).exists() for n in names):
            raise ResultsError(_not_a_run(directory, names[0]))
    scenario = _read_scenario(directory / "scenario.toml")
    meta = _read_json(directory / "metadata.json")
    _check_meta(directory / "metadata.json", meta)
    metrics = _read_json(directory / "metrics.json")
    _check_metrics(directory / "metrics.json", metrics)
    path, signals = _read_timeseries(directory, meta, scenario)
    diverged = meta["status"] == "diverged"
    if diverged and meta.get("diverged_at_s") is not None and \
            not math.isclose(signals["t"][-1], meta["diverged_at_s"], rel_tol=1e-9, abs_tol=1e-12):
        raise ResultsError(f"{path}: ends at t = {signals['t'][-1]:g} s, metadata.json says the run diverged at "
                           f"{meta['diverged_at_s']:g} s; the file was cut or edited: rerun the scenario")
    n = _drawn_rows(path, signals, diverged)
    if n == 0:
        raise ResultsError(f"{directory}: diverged at its first sample (t = 0): nothing to draw")
    return _run_data(directory, scenario, metrics, meta, signals, n, label)


def _not_a_run(directory: Path, missing: str) -> str:
    """Why ``directory`` is no run directory: what ddmr wrote there instead (its manifest's
    kind), and what to report instead, or which file is missing."""
    from .outputs import read_manifest
    manifest = read_manifest(directory)
    kind = manifest["kind"] if manifest is not None else None
    runs = sorted(p.parent for p in directory.glob("*/metadata.json") if (p.parent / "scenario.toml").exists())
    inside = (f"; or report the run directories inside it: ddmr report {' '.join(str(r) for r in runs[:3])}"
              f"{' ...' if len(runs) > 3 else ''}") if runs else ""
    if kind == "compare" or (kind is None and (directory / "ranking.json").exists()):
        return (f"{directory}: a `ddmr compare` directory, not a run directory: its own report is "
                f"{directory / 'report.html'} (open it in a browser){inside}")
    if kind in ("sweep", "tune", "analyze"):
        own = {"sweep": "summary.json and figures/", "tune": "report.html", "analyze": "bode.png and poles.png"}[kind]
        return (f"{directory}: a `ddmr {kind}` directory, not a run directory: see its own {own}{inside}")
    return (f"{directory}: not a run directory (no {missing}); give a directory written by `ddmr run` or "
            f"`ddmr reproduce`{inside}")


def _run_data(directory: Path, scenario: dict, metrics: dict, meta: dict, signals, n: int,
              label: str | None) -> RunData:
    """The :class:`RunData` of the first ``n`` rows of ``signals`` (the drawn ones)."""
    drawn = {}
    for k, v in signals.items():
        if k in PLOT_SIGNALS:
            v = np.array(v[:n], dtype=float)
            v[~np.isfinite(v)] = np.nan            # gaps in a plot, never an infinite axis
            drawn[k] = v
    name = label or scenario.get("name") or Path(directory).resolve().name
    diverged = meta["status"] == "diverged"
    return RunData(label=name, path=Path(directory), scenario=scenario, metrics=metrics, meta=meta,
                   signals=drawn, diverged_at_s=float(signals["t"][-1]) if diverged else None)


def written_run(directory: Path | str, scenario, result, metrics: dict, meta: dict, signals="all") -> RunData:
    """The :class:`RunData` that :func:`load_run` reads from ``directory`` once
    :func:`ddmr.analysis.run.write_run` has written ``scenario``'s ``result`` there (with its
    ``metrics`` and ``meta``), made from them in memory instead of read back: the same
    scenario (every default filled in), documents (as JSON gives them back) and signals
    (``output.signals``; the files hold the very same floats)."""
    from .run import _names, resolved_doc
    as_json = lambda doc: json.loads(json.dumps(doc))     # noqa: E731 (tuples as lists, as read)
    scenario_doc = as_json(resolved_doc(scenario))
    meta = as_json(meta)
    series = {name: result[name] for name in _names(result, signals)}
    diverged = meta["status"] == "diverged"
    n = len(series["t"]) - (1 if diverged else 0)
    return _run_data(Path(directory), scenario_doc, as_json(dict(status=meta["status"], **metrics)), meta,
                     series, n, None)


def is_reproduction(directory: Path) -> bool:
    return (directory / "runs").is_dir() and (directory / "metrics.json").exists() \
        and not (directory / "scenario.toml").exists()


def load_results(directories, names=None) -> Results:
    """Read run directories and reproductions, in the order given.

    ``names``: how each directory is named in the report (default: the path as given).
    Run labels are made unique by appending the directory name where two runs share one.
    """
    directories = [Path(d) for d in directories]
    if not directories:
        raise ResultsError("give at least one results directory")
    runs, claims, study = [], [], None
    for d in directories:
        if is_reproduction(d):
            doc = _read_json(d / "metrics.json")
            _check_study(d / "metrics.json", doc)
            claims += doc.get("claims", [])
            study = {k: v for k, v in doc.items() if k not in ("runs", "claims")}
            subdirs = sorted(p for p in (d / "runs").iterdir() if p.is_dir())
            if not subdirs:
                raise ResultsError(f"{d / 'runs'}: holds no run directories")
            order = {f"{r['scenario']}_{r['controller']}": i for i, r in enumerate(doc.get("runs", []))}
            subdirs.sort(key=lambda p: order.get(p.name, len(order)))
            runs += [load_run(p) for p in subdirs]
        else:
            runs.append(load_run(d))
    sources = tuple(names) if names is not None else tuple(str(d) for d in directories)
    return make_results(runs, claims, study, sources)


def make_results(runs, claims=(), study=None, sources=()) -> Results:
    """:class:`Results` of ``runs`` (:class:`RunData`), their labels made unique by appending
    the directory where two runs share one."""
    runs = list(runs)
    labels = [r.label for r in runs]
    for i, r in enumerate(runs):
        if labels.count(r.label) > 1:
            runs[i] = dataclasses.replace(r, label=f"{r.label} ({r.path})")
    return Results(runs=tuple(runs), claims=tuple(claims), study=study, sources=tuple(sources))
