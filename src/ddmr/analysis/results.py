"""Reading results directories back: what ``ddmr report`` and ``ddmr animate`` consume.

Two kinds of directory are understood:

- a run directory, as ``ddmr run`` writes it: ``scenario.toml``, ``timeseries.csv`` (or
  ``timeseries.parquet``), ``metrics.json``, ``metadata.json``;
- a reproduction, as ``ddmr reproduce`` writes it: ``metrics.json`` with the paper's
  ``claims`` and one run directory per run under ``runs/``.

Problems are reported as :class:`ResultsError` naming the directory and the file.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import tomllib
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

#: Signals a report or an animation draws; a run without some of them is drawn without those.
PLOT_SIGNALS = ("t", "x_r", "y_r", "theta_r", "v_r", "omega_r", "x", "y", "theta", "v", "omega",
                "i_R", "i_L", "e_x", "e_y", "e_theta", "v_c", "omega_c", "u_R", "u_L", "tau_R", "tau_L",
                "position_error", "mass")
#: Signals without which a run cannot be drawn at all.
REQUIRED_SIGNALS = ("t", "x", "y", "theta", "x_r", "y_r")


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
        The resolved scenario (``scenario.toml``) as nested dicts.
    metrics, meta : Mapping
        ``metrics.json`` and ``metadata.json``.
    signals : Mapping[str, ndarray (T,)]
        The time series by name (SI units, see :data:`ddmr.sim.engine.SIGNAL_UNITS`).
    """

    label: str
    path: Path
    scenario: Any
    metrics: Any
    meta: Any
    signals: Any

    def __post_init__(self) -> None:
        for arr in self.signals.values():
            arr.flags.writeable = False
        object.__setattr__(self, "signals", MappingProxyType(dict(self.signals)))

    @property
    def t_s(self) -> np.ndarray:
        return self.signals["t"]

    @property
    def payloads(self) -> list[dict]:
        """The payload events, ``[{mass_kg, time_s, offset_m}, ...]``, by landing time."""
        events = self.scenario.get("disturbances", {}).get("payload", [])
        return sorted(({"offset_m": 0.0, **e} for e in events), key=lambda e: e["time_s"])

    @property
    def is_dc(self) -> bool:
        return self.scenario.get("actuator", {}).get("kind", "dc") == "dc"


@dataclasses.dataclass(frozen=True)
class Results:
    """The runs of one or more results directories and, for a reproduction, its claims."""

    runs: tuple[RunData, ...]
    claims: tuple[dict, ...] = ()
    study: Any = None          # a reproduction's metrics.json without its runs: gains, setting, ...
    sources: tuple[str, ...] = ()


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ResultsError(f"{path.parent}: not a results directory (no {path.name}); "
                           "give a directory written by `ddmr run` or `ddmr reproduce`") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResultsError(f"{path}: cannot read it ({exc.__class__.__name__}: {exc})") from None
    if not isinstance(data, dict):
        raise ResultsError(f"{path}: expected a JSON object, got {type(data).__name__}")
    return data


def _read_timeseries(directory: Path) -> dict[str, np.ndarray]:
    parquet, text = directory / "timeseries.parquet", directory / "timeseries.csv"
    if parquet.exists():
        try:
            import pyarrow.parquet as pq
        except ImportError:
            pq = None
        if pq is not None:
            try:
                table = pq.read_table(parquet)
                return {n: np.asarray(table.column(n).to_numpy(), dtype=float) for n in table.column_names}
            except Exception as exc:     # a truncated or foreign file: fall back to the CSV
                if not text.exists():
                    raise ResultsError(f"{parquet}: cannot read it ({exc.__class__.__name__})") from None
    try:
        with open(text, newline="") as fh:
            rows = list(csv.reader(fh))
    except FileNotFoundError:
        raise ResultsError(f"{directory}: not a run directory (no timeseries.csv); give a directory "
                           "written by `ddmr run` or `ddmr reproduce`") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ResultsError(f"{text}: cannot read it ({exc.__class__.__name__})") from None
    if len(rows) < 3:
        raise ResultsError(f"{text}: needs a header and at least 2 rows, got {len(rows)} line(s)")
    header = rows[0]
    try:
        values = np.array(rows[1:], dtype=float)
    except ValueError:
        bad = next(n for n, r in enumerate(rows[1:], 2) if len(r) != len(header)
                   or not all(_is_float(c) for c in r))
        raise ResultsError(f"{text}: line {bad}: expected {len(header)} numbers") from None
    return {name: values[:, j].copy() for j, name in enumerate(header)}


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def load_run(directory: Path | str, label: str | None = None) -> RunData:
    """Read one run directory (see the module docstring); raises :class:`ResultsError`."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ResultsError(f"{directory}: no such results directory")
    try:
        scenario = tomllib.loads((directory / "scenario.toml").read_text())
    except FileNotFoundError:
        raise ResultsError(f"{directory}: not a run directory (no scenario.toml); give a directory "
                           "written by `ddmr run` or `ddmr reproduce`") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ResultsError(f"{directory / 'scenario.toml'}: cannot read it ({exc})") from None
    signals = _read_timeseries(directory)
    missing = [s for s in REQUIRED_SIGNALS if s not in signals]
    if missing:
        raise ResultsError(f"{directory / 'timeseries.csv'}: lacks the signal(s) {', '.join(missing)}; "
                           "rerun with output.signals = \"all\"")
    metrics = _read_json(directory / "metrics.json")
    meta = _read_json(directory / "metadata.json") if (directory / "metadata.json").exists() else {}
    name = label or scenario.get("name") or directory.resolve().name
    return RunData(label=name, path=directory, scenario=scenario, metrics=metrics, meta=meta,
                   signals={k: v for k, v in signals.items() if k in PLOT_SIGNALS})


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
    labels = [r.label for r in runs]
    for i, r in enumerate(runs):
        if labels.count(r.label) > 1:
            runs[i] = dataclasses.replace(r, label=f"{r.label} ({r.path})")
    sources = tuple(names) if names is not None else tuple(str(d) for d in directories)
    return Results(runs=tuple(runs), claims=tuple(claims), study=study, sources=sources)
