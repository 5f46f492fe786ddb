"""The sweep file reference, docs/sweeps.md, generated from the sweep model so it cannot drift.

Regenerate with ``python -m ddmr.sweep.docs > docs/sweeps.md``; ``tests/sweep/test_docs.py``
keeps the file equal to this output.
"""

from __future__ import annotations

import sys

from ..scenario.docs import default_text, type_name
from ..scenario.keys import EXAMPLES
from . import budget
from .check import SWEEP_MARKERS
from .run import (BATCH_SHARED, BUILT_RUN_BYTES, KEEP_BUILT_RUNS, MAX_CHECK_WORKERS, PARALLEL_CHECKS, SHOWN_PROBLEMS,
                  TRACE_PERIOD_S)
from .spec import DISTRIBUTIONS, FORBIDDEN_KEYS, Sweep


# types type_name cannot spell from the annotation
_TYPES = {(Sweep, "controllers"): "list of loop names (pid, smc, sta, computed_torque, none) or FILE.py:CLASS", (Sweep, "parameters"): "table: KEY = distribution",
          (DISTRIBUTIONS["fixed"], "value"): "any"}


def _table(model, skip=()) -> list[str]:
    rows = ["| key | type | default | meaning [unit] |", "|---|---|---|---|"]
    for name, field in model.model_fields.items():
        if name in skip:
            continue
        default = default_text(field).replace("'", '"')
        rows.append(f"| `{name}` | {_TYPES.get((model, name)) or type_name(field.annotation)} | {default} | "
                    f"{(field.description or '').replace('|', '/')} |")
    return rows


def markdown() -> str:
    size = budget.size
    out = ["# Sweep files", "",
           "Generated from `ddmr.sweep` by `python -m ddmr.sweep.docs`; a test keeps this file equal",
           "to that output. A sweep file names a base scenario (docs/scenarios.md) and distributions",
           "over any of its keys; `ddmr sweep SWEEP.toml --out DIR` runs every draw with each",
           "controller, `ddmr validate SWEEP.toml` checks it all without running anything.", "",
           "```toml",
           'scenario = "base.toml"',
           "runs = 1000",
           "seed = 42",
           'controllers = ["pid", "smc"]',
           "",
           "[parameters]",
           '"disturbances.payload[0].mass_kg" = { dist = "uniform", low = 0.0, high = 2.0 }',
           '"robot.chassis_mass_kg" = { dist = "normal", mean = 0.65, std = 0.05, min = 0.3 }',
           '"simulation.initial_pose[2]" = { dist = "grid", values = [-0.3, 0.0, 0.3] }',
           '"disturbances.noise.seed" = { dist = "seed" }',
           "```", "",
           "## Top level", "", *_table(Sweep), "",
           f"`ddmr validate` takes a file for a sweep when it has a top-level "
           f"{' or '.join(f'`{k}`' for k in SWEEP_MARKERS)} (keys no scenario file has). Unknown "
           "keys are errors, at the top level and in each distribution.", "",
           "## Distributions", "",
           "Each entry of `[parameters]` is `\"KEY\" = { dist = \"NAME\", ... }`. Values are in the",
           "unit of the key they are drawn for (its name says it: `_kg`, `_s` ...). Each parameter",
           "draws from its own generator, seeded by `seed` and the key, so adding or removing one",
           "parameter leaves the draws of the others as they were. Grids form a full factorial;",
           "the random parameters are drawn `runs` times at every grid point; runs are numbered",
           "grid-major (the last grid varies fastest, the `runs` draws of a grid point are",
           "consecutive), and the number is the `run` column of `runs.csv`.", ""]
    for name, model in DISTRIBUTIONS.items():
        out += [f"### `dist = \"{name}\"`", "", (model.__doc__ or "").strip().splitlines()[0], ""]
        fields = [f for f in model.model_fields if f != "dist"]
        out += (_table(model, skip=("dist",)) if fields else ["No other keys."]) + [""]
    out += ["## Key paths", "",
            f"A key is a path into the base scenario: table keys joined by dots, list entries by "
            f"index ({EXAMPLES.removeprefix('e.g. ')}). The grammar is that of `ddmr run --set KEY=VALUE`.",
            "Draws are set in the *resolved* base scenario, every default filled in: tables along the",
            "path are created as needed, and an index addresses an entry that exists, in the base or",
            "in its defaults (`simulation.initial_pose[2]` works on a base without `initial_pose`;",
            "`disturbances.payload[1]` needs two payloads in the base). A key the scenario does not",
            "have (including one of another trajectory kind than the base's) is an error naming it.",
            "Two keys where one lies inside the other are refused. These keys cannot be drawn:", ""]
    out += [f"- `{k}`: {why}." for k, why in FORBIDDEN_KEYS.items()] + [""]
    out += ["Runs that differ in what a batch of the engine must share are simulated in separate",
            "batches, so any of these may be swept (a grid over them costs a few batches per chunk;",
            "a continuous draw of one of them, one batch per run): "
            + ", ".join(f"`{k}`" if " " not in k else f"`{k.split()[0]}` {' '.join(k.split()[1:])}"
                        for k in BATCH_SHARED) + ".", "",
            "## Checked before anything runs", "",
            "`ddmr sweep` and `ddmr validate` check, in order, each step once the ones before it pass:",
            "the sweep file's keys and values; the number of runs; the base scenario; the memory and",
            "disk the sweep needs (estimated); every key path against the resolved base; and the",
            "scenario of every draw with every controller (each distinct combination of drawn values",
            f"once per controller, about 1 ms a check on a 2-core machine; from {2 * PARALLEL_CHECKS:,} checks on, in up to "
            f"{MAX_CHECK_WORKERS} worker processes). `ddmr sweep` then simulates the very runs the check",
            f"built, not built again (up to {KEEP_BUILT_RUNS:,} checks; a larger sweep builds each chunk's runs",
            "as it goes).",
            "Every problem is one line, `ddmr: error: FILE: ...`, exit status 2,",
            "and nothing is created: `ddmr sweep` claims its `--out` first (an unwritable or refused",
            "directory is said before the draws are checked) and writes nothing until they all pass.",
            f"Invalid draws are listed in run order, the first {SHOWN_PROBLEMS} of them, then `... and N more`:", "",
            "```",
            "ddmr: error: sweep.toml: draw 1 (robot.chassis_mass_kg = -0.41): robot.chassis_mass_kg: "
            "Input should be greater than 0 (got -0.41)",
            "```", "",
            "A draw invalid with one controller only says so (`draw 3 with smc (...)`); a problem every",
            "draw has, whatever it drew (a user's loop that does not compile, say), is one line,",
            "`every draw with my_loop.py:MyLoop (1,000 of 1,000): ...`.", "",
            "## Bounds", "",
            "Estimated from the sweep file alone, before anything is drawn or created; a sweep past",
            "one is refused with the estimate:", "",
            f"- at most {budget.MAX_RUNS:,} runs (grid points x `runs` x controllers);",
            f"- at most {size(budget.MAX_MEMORY_BYTES)} of memory: the draws (8 bytes per draw and drawn key), "
            "their check (and its worker processes, about 200 MB each), the runs it built and keeps (about "
            f"{size(BUILT_RUN_BYTES)} each), one chunk being simulated (about "
            f"{size(budget.SPEC_BYTES)} per run and its trace), the metrics of every run while the tables "
            "and figures are made, the figures' runs;",
            f"- at most {size(budget.MAX_DISK_BYTES)} written (and no more than is free on the disk): the chunks "
            f"(the metrics and the position-error trace, every {TRACE_PERIOD_S * 1000:g} ms, of every "
            "run), `runs.csv`, `runs.parquet`, the figures.", "",
            "`ddmr validate` prints the estimate of a valid sweep. The envelope figure is computed from "
            f"at most {budget.ENVELOPE_RUNS:,} runs per controller ({budget.ENVELOPE_VALUES:,} trace samples "
            "for long runs), evenly spaced over the sweep's run numbers (every run of a smaller sweep; "
            f"a p5 from 2,000 runs is within about 0.5 percentile points); the metric-against-parameter "
            f"figures plot at most {budget.SCATTER_RUNS:,} runs per controller, chosen alike. The "
            "distributions, `summary.json` and `runs.csv` use every run.", "",
            "## The results directory and `--resume`", "",
            "`DIR/sweep.toml` and `DIR/base_scenario.toml` hold what is swept (the base resolved),",
            "`fingerprint.json` their sha256 with the ddmr version, their content and the chunk size;",
            "`chunks/LOOP_START-STOP.SHA256.npz` the metrics and traces of runs START to STOP - 1,",
            "named by their own sha256 and holding the fingerprint and their runs; then `runs.csv`,",
            "`runs.parquet`, `summary.json`, `figures/` and, last, `metadata.json`. Every file appears",
            "by an atomic rename, so a sweep stopped at any moment (Ctrl-C, a crash, SIGKILL) leaves",
            "only complete files.", "",
            "`ddmr sweep --resume DIR` checks before simulating anything, and refuses with one line",
            "naming what changed: an edited `sweep.toml` or `base_scenario.toml` (e.g. `sweep.toml",
            "changed since the sweep started (seed 42 -> 43)`), a missing one, a damaged",
            "`fingerprint.json`, another ddmr version, a `--chunk-size` other than the sweep's own",
            "(leave it out: the stored one is used), a `SWEEP.toml` given with it that is not the",
            "stored sweep, a directory another `ddmr sweep` is running in. A damaged chunk (cut",
            "short, emptied, overwritten, another chunk's copy) is named on stderr, removed and",
            "simulated again; a file in `chunks/` that is not a chunk is left alone and ignored. The",
            "result is the uninterrupted sweep's, byte for byte (`runs.csv`, `summary.json`).", "",
            "`ddmr sweep SWEEP.toml --out DIR` on an earlier sweep refuses, naming `--resume DIR` and",
            "`--force` (which replaces it, if it holds nothing but ddmr's files); any other existing",
            "`--out` is refused as for every command (an empty directory is used)."]
    return "\n".join(out).rstrip() + "\n"


if __name__ == "__main__":
    sys.stdout.write(markdown())
