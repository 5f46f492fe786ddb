"""Running a sweep through the batch engine, in chunks."""

from __future__ import annotations

import numpy as np

from ..scenario.load import ScenarioError, validate_and_build, validate_data
from ..sim.batch import METRIC_KEYS, simulate_batch
from .spec import Sweep, draw, set_path


def _copy_tree(node):
    """A copy of a parsed TOML/JSON document (dicts, lists, scalars): ``copy.deepcopy``
    without its generality, which cost most of a sweep's per-run set-up."""
    if isinstance(node, dict):
        return {k: _copy_tree(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_copy_tree(v) for v in node]
    return node


def run_specs(sweep: Sweep, base: dict, draws: dict[str, list], loop: str, indices) -> list:
    """The :class:`ddmr.scenario.RunSpec` of runs ``indices`` with velocity loop ``loop``.

    Draws are applied to the *resolved* base scenario (every default filled in), so list
    entries such as ``simulation.initial_pose[2]`` exist to be replaced.
    """
    resolved = validate_data(base, source="base scenario").model_dump(mode="json", exclude_none=True)
    specs = []
    for i in indices:
        doc = _copy_tree(resolved)
        set_path(doc, "controller.velocity_loop", loop)
        for key, values in draws.items():
            set_path(doc, key, values[i])
        try:
            specs.append(validate_and_build(doc, source=f"run {i}")[1])
        except ScenarioError as exc:
            raise ScenarioError([f"{p} (drawn values: "
                                 + ", ".join(f"{k}={v[i]!r}" for k, v in draws.items()) + ")"
                                 for p in exc.problems]) from None
    return specs


def run_sweep(sweep: Sweep, base: dict, *, chunk_size: int = 256) -> dict:
    """Every run of ``sweep`` with every controller; metrics per run and controller.

    Returns ``{"draws": {key: list}, loop: {metric: ndarray (N,), "ok": ndarray}}``.
    """
    draws = draw(sweep)
    n = len(next(iter(draws.values()))) if draws else sweep.runs
    out: dict = {"draws": draws}
    for loop in sweep.controllers:
        parts = []
        for start in range(0, n, chunk_size):
            idx = range(start, min(n, start + chunk_size))
            parts.append(simulate_batch(run_specs(sweep, base, draws, loop, idx)))
        out[loop] = {k: np.concatenate([p[k] for p in parts]) for k in (*METRIC_KEYS, "ok")}
    return out
