"""The files of a run's results directory, as ``ddmr run`` and ``ddmr reproduce`` write them:
``scenario.toml`` (the scenario, resolved), the time series (``timeseries.parquet``,
``timeseries.csv``, ``timeseries_plant.parquet``), ``metrics.json``, ``figures/`` and
``metadata.json``. Bounding a run and claiming its directory are :mod:`ddmr.analysis.run`'s.
"""

from __future__ import annotations

import contextlib
import json
import platform
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import tomli_w

from .. import __version__
from ..scenario.checks import actuator_provenance, provenance_note, run_warnings
from ..scenario.model import FIGURES, Scenario
from ..sim.signals import SIGNAL_UNITS
from ..sim.result import SimResult
from .metrics import MetricSettings, run_metrics
from .plots import run_figures


def resolved_doc(scenario: Scenario) -> dict:
    """The scenario with every default filled in, as a document (waypoints inline, so it stands alone)."""
    data = scenario.model_dump(mode="json", exclude_none=True)
    if data["trajectory"]["kind"] == "waypoints":
        data["trajectory"].pop("file", None)
    return data


def resolved_toml(scenario: Scenario) -> str:
    """:func:`resolved_doc` as TOML: a results directory's ``scenario.toml``."""
    return tomli_w.dumps(resolved_doc(scenario))


def divergence_reason(result: SimResult) -> str:
    """``diverged at t = T s: x=..., y=..., ...`` (the plant's state where it was found bad),
    led by what was not finite where that was not the plant's state: the last sample's
    command (``v_c, ω_c``, the wheel inputs) or a slot of the controller's state
    (:func:`ddmr.sim.engine.divergence_cause`)."""
    t = result.diverged_at_s
    labels = result.meta["plant"].state_labels
    state = ", ".join(f"{k}={result[k][-1]:.6g}" for k in labels)
    cause = result.meta.get("divergence") or {}
    lead = []
    if cause.get("command"):
        lead.append(f"the command {', '.join(f'{n} = {v:g}' for n, v in cause['command'])} of the sample at "
                    f"t = {cause['command_t_s']:.6g} s is not finite")
    from ..model.plant import KERNEL_STATE
    plant = {v.label for v in KERNEL_STATE}
    slots = [(n, v) for n, v in cause.get("state", ()) if n not in plant]
    if slots:
        lead.append(f"the controller's state {', '.join(f'{n} = {v:g}' for n, v in slots)} is not finite")
    if not lead:
        return f"diverged at t = {t:.6g} s: {state}"
    return f"diverged at t = {t:.6g} s: {' and '.join(lead)}; the plant's state: {state}"


_BLOCK_ROWS = 200_000       # rows converted and written at a time


def names_of(result: SimResult, signals) -> list[str]:
    names = list(result.signals) if signals == "all" else ["t"] + [s for s in signals if s != "t"]
    return [n for n in names if n in result.signals]


def timeseries_schema(names, scenario_name: str = ""):
    """The Arrow schema of a run's time series: one float64 column per signal, its unit
    (:data:`ddmr.sim.engine.SIGNAL_UNITS`) in the field's metadata (``unit``), ddmr's
    version and the scenario's name in the schema's."""
    import pyarrow as pa
    return pa.schema([pa.field(n, pa.float64(), metadata={"unit": SIGNAL_UNITS.get(n, "")}) for n in names],
                     metadata={"ddmr_version": __version__, "scenario": scenario_name})


def write_plant_log(result: SimResult, directory: Path, scenario_name: str = "") -> str:
    """Write ``timeseries_plant.parquet``: the plant at every integrator step
    (:data:`ddmr.sim.engine.FINE_LABELS`, ``output.log = "plant"``); returns its name."""
    import pyarrow as pa
    import pyarrow.parquet as pq
    from ..sim.signals import FINE_UNITS
    log = result.meta["plant_log"]
    schema = pa.schema([pa.field(n, pa.float64(), metadata={"unit": FINE_UNITS[n]}) for n in log],
                       metadata={"ddmr_version": __version__, "scenario": scenario_name,
                                 "rows": "the plant at every integrator step"})
    pq.write_table(pa.table(dict(log), schema=schema), directory / "timeseries_plant.parquet")
    return "timeseries_plant.parquet"


def write_timeseries(result: SimResult, signals, directory: Path, *, parquet: bool = True, csv: bool = False,
                     scenario_name: str = "", progress=None) -> list[str]:
    """Write ``timeseries.parquet`` (with ``parquet``) and ``timeseries.csv`` (with ``csv``),
    both exact: float64 columns in the parquet, and in the CSV each float's shortest text
    that reads back to the same bits (Arrow's writer); returns their names.

    Both are written block by block, so no text or table copy of the whole run is ever
    held; ``progress(rows_done, rows_total)`` is called after each block.
    """
    import pyarrow as pa
    import pyarrow.csv as pa_csv
    import pyarrow.parquet as pq

    names = names_of(result, signals)
    cols = [np.asarray(result[n], dtype=float) for n in names]
    n = len(result.t_s)
    tick = progress or (lambda done, total: None)
    schema = timeseries_schema(names, scenario_name)
    with contextlib.ExitStack() as stack:
        writers = []
        if parquet:
            writers.append(stack.enter_context(pq.ParquetWriter(directory / "timeseries.parquet", schema)))
        if csv:
            fh = stack.enter_context(open(directory / "timeseries.csv", "wb"))
            fh.write((",".join(names) + "\n").encode())
            writers.append(stack.enter_context(pa_csv.CSVWriter(
                fh, schema, write_options=pa_csv.WriteOptions(include_header=False, quoting_style="none"))))
        for start in range(0, max(n, 1), _BLOCK_ROWS):
            table = pa.table({name: c[start:start + _BLOCK_ROWS] for name, c in zip(names, cols)}, schema=schema)
            for w in writers:
                w.write_table(table)
            tick(min(n, start + _BLOCK_ROWS), n)
    return [f for f, on in (("timeseries.parquet", parquet), ("timeseries.csv", csv)) if on]


def write_run(directory: Path, scenario: Scenario, result: SimResult, *, wall_time_s: float,
              formats: tuple[str, ...] = ("png",), progress=None) -> tuple[dict, dict]:
    """Write the files of a results directory for ``result`` into the existing ``directory``
    (scenario.toml, timeseries, metrics.json, figures/, metadata.json); returns (metrics, metadata).

    ``progress(stage, done, total)`` is told how far the writing and the drawing are."""
    tick = progress or (lambda stage, done, total: None)
    metrics = run_metrics(result, MetricSettings(**scenario.metrics.model_dump())) if len(result.t_s) > 1 else {}
    meta = dict(ddmr_version=__version__, scenario=scenario.name, seed=scenario.simulation.seed,
                status="ok" if result.ok else "diverged",
                reason=None if result.ok else divergence_reason(result),
                diverged_at_s=result.diverged_at_s, samples=int(len(result.t_s)),
                t_end_s=float(result.t_s[-1]),
                wall_time_s=wall_time_s, created_utc=datetime.now(timezone.utc).isoformat(timespec="seconds"),
                python=platform.python_version())
    # provenance: the actuator's parameters, which the scenario set and which are ddmr's
    # (assumed) defaults; the integrator steps as set ("auto") and as used
    provenance = actuator_provenance(scenario)
    meta.update(metric_settings=scenario.metrics.model_dump(),
                substeps=scenario.simulation.substeps, substeps_used=int(result.meta["substeps"]),
                actuator_parameters=provenance, assumptions=[provenance_note(provenance)],
                warnings=run_warnings(scenario, metrics, diverged=not result.ok))
    if result.meta.get("backend") is not None:         # a plant stepped in Python (MuJoCo): how far it slipped
        meta["backend"] = dict(result.meta["backend"])
    if result.meta.get("planner") is not None:          # a tracking law solved in Python (NMPC): its solves
        meta["planner"] = dict(result.meta["planner"])
        meta["warnings"] += planner_warnings(result)
    from ..control.user import plugin_info
    plugin = plugin_info(type(result.meta["controller"].velocity))
    if plugin is not None:      # a user's loop: what readers need of it, so that they never import it
        meta["plugin"] = plugin
    law = plugin_info(type(result.meta["controller"].kinematic))
    if law is not None:         # a user's tracking law, likewise
        meta["tracking_plugin"] = law
    tmp = Path(directory)
    (tmp / "scenario.toml").write_text(resolved_toml(scenario))
    files = ["scenario.toml"]
    files += write_timeseries(result, scenario.output.signals, tmp, parquet=scenario.output.parquet,
                              csv=scenario.output.csv, scenario_name=scenario.name,
                              progress=lambda done, total: tick("writing the time series (rows)", done, total))
    if result.meta.get("plant_log"):
        files.append(write_plant_log(result, tmp, scenario.name))
    (tmp / "metrics.json").write_text(json.dumps(dict(status=meta["status"], **metrics), indent=2) + "\n")
    files.append("metrics.json")
    which = FIGURES if scenario.output.figures is True else (scenario.output.figures or [])
    if which and len(result.t_s) > 1:
        from ..control.protocol import loop_title
        title = ", ".join(filter(None, [scenario.name, f"{loop_title(result.meta['controller'].kinematic.name)} + {loop_title(result.meta['controller'].name)}"]))
        figs = run_figures(result, tmp / "figures", which, title=title, formats=formats,
                           note=f"ddmr {__version__}. {provenance_note(provenance, short=True)}",
                           progress=lambda done, total: tick("drawing the figures", done, total))
        files += [f"figures/{p.name}" for p in figs]
    meta["files"] = files + ["metadata.json"]
    (tmp / "metadata.json").write_text(json.dumps(meta, indent=2) + "\n")
    return metrics, meta


def planner_warnings(result: SimResult) -> list[str]:
    """The warning of a run whose planner (NMPC) failed to solve at some of its samples."""
    p = result.meta.get("planner")
    if p is None or not p["failures"]:
        return []
    return [f"{p['failures']} of {p['solves']} NMPC solves did not converge (the last plan was kept, shifted): "
            "raise controller.nmpc.max_iterations, or loosen its limits"]
