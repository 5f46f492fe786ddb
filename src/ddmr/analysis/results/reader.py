"""Reading results directories: one run directory (:func:`load_run`), run directories and
reproductions (:func:`load_results`), and a run just written, from memory (:func:`written_run`)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from .data import PLOT_SIGNALS, Results, ResultsError, RunData
from .documents import check_meta, check_metrics, check_study, read_json, read_scenario
from .timeseries import drawn_rows, read_timeseries


def load_run(directory: Path | str, label: str | None = None) -> RunData:
    """Read one run directory (see :mod:`ddmr.analysis.results`); raises :class:`ResultsError`."""
    directory = Path(directory)
    if not directory.is_dir():
        raise ResultsError(f"{directory}: " + ("is a file, not a results directory" if directory.exists()
                                               else "no such results directory"))
    for names in (("scenario.toml",), ("timeseries.csv", "timeseries.parquet"), ("metrics.json",),
                  ("metadata.json",)):
        if not any((directory / n).exists() for n in names):
            raise ResultsError(_not_a_run(directory, names[0]))
    scenario = read_scenario(directory / "scenario.toml")
    meta = read_json(directory / "metadata.json")
    check_meta(directory / "metadata.json", meta)
    metrics = read_json(directory / "metrics.json")
    check_metrics(directory / "metrics.json", metrics)
    path, signals = read_timeseries(directory, meta, scenario)
    diverged = meta["status"] == "diverged"
    if diverged and meta.get("diverged_at_s") is not None and \
            not math.isclose(signals["t"][-1], meta["diverged_at_s"], rel_tol=1e-9, abs_tol=1e-12):
        raise ResultsError(f"{path}: ends at t = {signals['t'][-1]:g} s, metadata.json says the run diverged at "
                           f"{meta['diverged_at_s']:g} s; the file was cut or edited: rerun the scenario")
    n = drawn_rows(path, signals, diverged)
    if n == 0:
        raise ResultsError(f"{directory}: diverged at its first sample (t = 0): nothing to draw")
    return _run_data(directory, scenario, metrics, meta, signals, n, label)


def _not_a_run(directory: Path, missing: str) -> str:
    """Why ``directory`` is no run directory: what ddmr wrote there instead (its manifest's
    kind), and what to report instead, or which file is missing."""
    from ..outputs import read_manifest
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
    from ..run_files import names_of, resolved_doc
    as_json = lambda doc: json.loads(json.dumps(doc))     # noqa: E731 (tuples as lists, as read)
    scenario_doc = as_json(resolved_doc(scenario))
    meta = as_json(meta)
    series = {name: result[name] for name in names_of(result, signals)}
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
            doc = read_json(d / "metrics.json")
            check_study(d / "metrics.json", doc)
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
