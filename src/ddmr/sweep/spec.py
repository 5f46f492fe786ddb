"""Sweep files: a base scenario and distributions over any of its keys (issue 4, groundwork).

A sweep file is TOML::

    scenario = "base.toml"          # relative to this file
    runs = 1000                     # random draws (per grid point when there are grids)
    seed = 42
    controllers = ["pid", "smc"]    # every draw runs with each velocity loop

    [parameters]
    "robot.chassis_mass_kg" = { dist = "uniform", low = 0.55, high = 0.75 }
    "disturbances.payload[0].mass_kg" = { dist = "normal", mean = 1.0, std = 0.2, min = 0.0 }
    "disturbances.payload[0].time_s" = { dist = "choice", values = [3.0, 5.0, 7.0] }
    "simulation.initial_pose[2]" = { dist = "grid", values = [-0.5, 0.0, 0.5] }
    "disturbances.noise.seed" = { dist = "seed" }
    "controller.pid.kp" = { dist = "fixed", value = 20.0 }

Grids form a full factorial; the random parameters are drawn ``runs`` times at every grid
point. Each parameter draws from its own generator, seeded by the sweep seed and the key,
so adding or removing one parameter does not change the draws of the others.
"""

from __future__ import annotations

import itertools
import re
import zlib
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError, model_validator

from ..scenario.load import ScenarioError, _describe, read_toml

Num = Annotated[float, Strict()]


class _Dist(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Fixed(_Dist):
    dist: Literal["fixed"]
    value: Any = Field(description="the value, for every run")


class Uniform(_Dist):
    dist: Literal["uniform"]
    low: Num
    high: Num

    @model_validator(mode="after")
    def _ordered(self):
        if not self.low < self.high:
            raise ValueError(f"low ({self.low}) must be < high ({self.high})")
        return self


class Normal(_Dist):
    dist: Literal["normal"]
    mean: Num
    std: Annotated[float, Strict(), Field(gt=0)]
    min: Num | None = Field(None, description="clip draws below this")
    max: Num | None = Field(None, description="clip draws above this")


class Choice(_Dist):
    dist: Literal["choice"]
    values: list[Any] = Field(min_length=1)


class Grid(_Dist):
    dist: Literal["grid"]
    values: list[Any] = Field(min_length=1)


class Seed(_Dist):
    dist: Literal["seed"]


Distribution = Annotated[Union[Fixed, Uniform, Normal, Choice, Grid, Seed], Field(discriminator="dist")]
_KEY = re.compile(r"^[A-Za-z_]\w*(\[\d+\])*(\.[A-Za-z_]\w*(\[\d+\])*)*$")


class Sweep(_Dist):
    """A sweep: base scenario, draws, controllers to compare."""

    scenario: str = Field(description="base scenario file, relative to the sweep file")
    runs: Annotated[int, Strict(), Field(ge=1, le=10_000_000)] = 1000
    seed: Annotated[int, Strict(), Field(ge=0, le=2**32 - 1)] = 0
    controllers: list[Literal["pid", "smc"]] = Field(["pid", "smc"], min_length=1)
    parameters: dict[str, Distribution] = {}

    @model_validator(mode="after")
    def _keys(self):
        bad = [k for k in self.parameters if not _KEY.match(k)]
        if bad:
            raise ValueError(f"parameters: not a key path: {bad[0]!r} (e.g. robot.chassis_mass_kg, "
                             "disturbances.payload[0].time_s)")
        return self


def _path(key: str) -> list:
    parts = []
    for part in key.split("."):
        name, *idx = re.split(r"\[|\]", part.replace("]", ""))
        parts.append(name)
        parts += [int(i) for i in idx if i != ""]
    return parts


def set_path(doc: dict, key: str, value) -> None:
    """Set ``doc[key]`` for a dotted key path with list indices, creating tables as needed."""
    parts = _path(key)
    node = doc
    for part, nxt in zip(parts[:-1], parts[1:]):
        if isinstance(part, int):
            while len(node) <= part:
                node.append({})
            node = node[part]
        else:
            if part not in node:
                node[part] = [] if isinstance(nxt, int) else {}
            node = node[part]
    last = parts[-1]
    if isinstance(last, int):
        while len(node) <= last:
            node.append(None)
    node[last] = value


def draw(sweep: Sweep) -> dict[str, list]:
    """The value of every parameter for every run, in run order (grid-major)."""
    grids = {k: d.values for k, d in sweep.parameters.items() if isinstance(d, Grid)}
    points = list(itertools.product(*grids.values())) or [()]
    n = len(points) * sweep.runs
    out: dict[str, list] = {}
    for key, d in sweep.parameters.items():
        rng = np.random.default_rng([sweep.seed, zlib.crc32(key.encode())])
        if isinstance(d, Grid):
            j = list(grids).index(key)
            out[key] = [p[j] for p in points for _ in range(sweep.runs)]
        elif isinstance(d, Fixed):
            out[key] = [d.value] * n
        elif isinstance(d, Uniform):
            out[key] = rng.uniform(d.low, d.high, n).tolist()
        elif isinstance(d, Normal):
            x = rng.normal(d.mean, d.std, n)
            out[key] = np.clip(x, d.min if d.min is not None else -np.inf,
                               d.max if d.max is not None else np.inf).tolist()
        elif isinstance(d, Choice):
            out[key] = [d.values[i] for i in rng.integers(0, len(d.values), n)]
        else:
            out[key] = rng.integers(0, 2**32, n, dtype=np.int64).tolist()
    return out


def load_sweep(path: Path | str) -> tuple[Sweep, dict]:
    """Read and validate a sweep file; returns it and its base scenario document."""
    path = Path(path)
    data = read_toml(path)
    try:
        sweep = Sweep.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError([f"{path}: {_describe(e)}" for e in exc.errors()]) from None
    base = read_toml(path.parent / sweep.scenario)
    return sweep, base
