"""Sweep files: a base scenario and distributions over any of its keys; and their draws.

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

The draws are made once, as arrays (:func:`draw_columns`): floats for ``uniform`` and
``normal``, integers for ``seed``, and for ``fixed``, ``choice`` and ``grid`` integer
indices into the listed values; a chunk of runs takes its slice (:meth:`Column.take`).
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError, field_validator, model_validator

from ..scenario.keys import EXAMPLES, KeyPathError, format_key, parse_key, set_key
from ..scenario.load import ScenarioError, read_toml
from ..scenario.load import describe_error as describe_scenario_error

Num = Annotated[float, Strict()]
CONTROLLERS = ("pid", "smc")


class _Dist(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Fixed(_Dist):
    """The same value for every run."""

    dist: Literal["fixed"]
    value: Any = Field(description="the value of every run (any TOML value the key takes)")


class Uniform(_Dist):
    """Uniform on [low, high)."""

    dist: Literal["uniform"]
    low: Num = Field(description="lower bound, included [the key's unit]")
    high: Num = Field(description="upper bound, excluded; > low [the key's unit]")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.low < self.high:
            raise ValueError(f"low ({self.low}) must be < high ({self.high})")
        return self


class Normal(_Dist):
    """Gaussian, optionally clipped to [min, max] (a clipped draw is the bound itself)."""

    dist: Literal["normal"]
    mean: Num = Field(description="mean [the key's unit]")
    std: Annotated[float, Strict(), Field(gt=0)] = Field(description="standard deviation, > 0 [the key's unit]")
    min: Num | None = Field(None, description="draws below are set to min; unset: no lower clip")
    max: Num | None = Field(None, description="draws above are set to max; unset: no upper clip; > min")

    @model_validator(mode="after")
    def _ordered(self):
        if self.min is not None and self.max is not None and not self.min < self.max:
            same = (f"; every draw would be {self.min}: use {{ dist = \"fixed\", value = {self.min} }}"
                    if self.min == self.max else "")
            raise ValueError(f"min ({self.min}) must be < max ({self.max}){same}")
        return self


class Choice(_Dist):
    """One of the values, each equally likely, drawn independently for every run."""

    dist: Literal["choice"]
    values: list[Any] = Field(min_length=1, description="the values to choose from (at least one)")


class Grid(_Dist):
    """Every value in turn: the grids of a sweep form a full factorial."""

    dist: Literal["grid"]
    values: list[Any] = Field(min_length=1, description="the grid's points (at least one)")


class Seed(_Dist):
    """An independent random integer in [0, 2^32) for every run (e.g. a noise seed)."""

    dist: Literal["seed"]


DISTRIBUTIONS = {"fixed": Fixed, "uniform": Uniform, "normal": Normal, "choice": Choice,
                 "grid": Grid, "seed": Seed}
Distribution = Annotated[Union[Fixed, Uniform, Normal, Choice, Grid, Seed], Field(discriminator="dist")]

#: Keys a sweep may not draw, and why (the message's second half).
FORBIDDEN_KEYS = {
    "controller.velocity_loop": "the controllers axis sets it: list the loops to compare in "
                                "`controllers = [\"pid\", \"smc\"]` instead",
    "trajectory.kind": "the base's other trajectory keys belong to its kind; run one sweep per "
                       "trajectory kind instead",
}


class Sweep(_Dist):
    """A sweep: base scenario, draws, controllers to compare."""

    scenario: str = Field(description="the base scenario file, relative to the sweep file")
    runs: Annotated[int, Strict(), Field(ge=1, le=10_000_000)] = Field(
        1000, description="random draws, at every grid point [-]")
    seed: Annotated[int, Strict(), Field(ge=0, le=2**32 - 1)] = Field(
        0, description="seed of every draw; with the key, it seeds each parameter's generator [-]")
    controllers: list[str] = Field(
        list(CONTROLLERS), min_length=1,
        description=("velocity loops each draw runs with (each at most once), on identical draws: "
                     "names of ddmr's loops (pid, smc, sta, computed_torque, none) or a user's FILE.py:CLASS "
                     "(relative to the base scenario)"))
    parameters: dict[str, Distribution] = Field(
        {}, description="key path of the base scenario = distribution (a table with `dist`)")

    @field_validator("controllers")
    @classmethod
    def _once_each(cls, v):
        from ..control.protocol import REGISTRY
        unknown = [c for c in v if ":" not in c and c not in REGISTRY]
        if unknown:
            raise ValueError(f"unknown velocity loop(s) {', '.join(map(repr, unknown))}; expected "
                             f"{', '.join(REGISTRY)} or FILE.py:CLASS")
        twice = sorted({c for c in v if v.count(c) > 1})
        if twice:
            raise ValueError(f"{', '.join(map(repr, twice))} listed more than once; each controller runs "
                             "every draw once")
        return v

    @model_validator(mode="after")
    def _keys(self):
        problems = []
        parsed = {}
        for key in self.parameters:
            try:
                parsed[key] = parse_key(key)
            except KeyPathError:
                problems.append(f'parameters."{key}": not a key path ({EXAMPLES})')
                continue
            canonical = format_key(parsed[key])
            if canonical in FORBIDDEN_KEYS:
                problems.append(f'parameters."{key}": a sweep cannot draw it: {FORBIDDEN_KEYS[canonical]}')
        for key, parts in parsed.items():
            for other, o in parsed.items():
                if other != key and len(o) > len(parts) and o[:len(parts)] == parts:
                    problems.append(f'parameters."{key}" and "{other}": one lies inside the other; '
                                    "draw one or the other")
        if problems:
            raise ValueError("\n".join(problems))
        return self

    @property
    def grids(self) -> dict[str, Grid]:
        return {k: d for k, d in self.parameters.items() if isinstance(d, Grid)}

    @property
    def points(self) -> int:
        """The number of grid points (the product of the grids' lengths; 1 without grids)."""
        return math.prod(len(d.values) for d in self.grids.values())

    @property
    def draws(self) -> int:
        """Runs per controller: grid points x ``runs``."""
        return self.points * self.runs


def describe_error(err: dict) -> str:
    """One line for a pydantic error of :class:`Sweep`, naming the key as written."""
    loc = err["loc"]
    if loc[:1] == ("parameters",) and len(loc) >= 2:
        where = f'parameters."{loc[1]}"'
        rest = [str(p) for p in loc[3:]]       # loc[2] is the distribution's tag
        kind = err["type"]
        if kind == "union_tag_invalid":
            return (f"{where}.dist: unknown distribution {err['ctx']['tag']!r}; expected one of "
                    f"{', '.join(DISTRIBUTIONS)}")
        if kind == "union_tag_not_found":
            return f"{where}.dist: missing; expected one of {', '.join(DISTRIBUTIONS)}"
        if kind == "model_attributes_type":
            return (f"{where}: must be a table with `dist`, e.g. {{ dist = \"uniform\", low = 0.0, "
                    f"high = 1.0 }} (got {err.get('input')!r})")
        msg = err["msg"].removeprefix("Value error, ")
        if kind == "extra_forbidden":
            tag = loc[2] if len(loc) > 2 else "?"
            known = [f for f in DISTRIBUTIONS[tag].model_fields if f != "dist"] if tag in DISTRIBUTIONS else []
            msg = (f"unknown key for dist = {tag!r} (it takes {', '.join(known) or 'nothing else'})")
        elif kind == "missing":
            msg = "required key missing"
        text = f"{where}{''.join('.' + p for p in rest)}: {msg}"
        if err.get("input") is not None and kind not in ("value_error", "missing", "extra_forbidden") \
                and not isinstance(err["input"], dict):
            text += f" (got {err['input']!r})"
        return text
    if err["type"] == "value_error" and loc == ():
        return err["msg"].removeprefix("Value error, ")
    text = describe_scenario_error(err)
    return text.replace("`ddmr schema` lists every key", "docs/sweeps.md lists every key") \
        if err["type"] == "extra_forbidden" else text


#: Keys whose values the batch engine (every sweep) cannot run, and what it can instead.
_SINGLE_RUN_KEYS = {("controller", "tracking"): "draw only tracking laws a sweep runs (e.g. kbbc)",
                    ("plant", "model"): 'a sweep runs plant.model = "reduced" only'}


def single_run_value(target: tuple, value) -> bool:
    """Whether ``value`` at ``target`` (plant.model, controller.tracking) is one only the
    single-run engine runs (a registered law's name only: a user's FILE.py is not imported here)."""
    if not isinstance(value, str):
        return False
    if target == ("plant", "model"):
        return value == "mujoco"
    from ..control.protocol import TRACKING_REGISTRY
    law = TRACKING_REGISTRY.get(value) if ":" not in value else None
    return bool(getattr(law, "single_run_only", False))


def _single_run_only(sweep: Sweep) -> list[str]:
    """One line for each drawn value the batch engine cannot run (NMPC, a MuJoCo plant): the
    key and the value (``controller.tracking`` drawn, or a table that holds it, ``controller``)."""
    problems = []
    for key, d in sweep.parameters.items():
        values = [d.value] if isinstance(d, Fixed) else list(d.values) if isinstance(d, (Choice, Grid)) else []
        try:
            parts = tuple(parse_key(key))
        except KeyPathError:
            continue
        for target, instead in _SINGLE_RUN_KEYS.items():
            if len(parts) > len(target) or target[:len(parts)] != parts:
                continue
            for value in values:
                inner = value
                for part in target[len(parts):]:      # a drawn table: its entry
                    inner = inner.get(part) if isinstance(inner, dict) else None
                if single_run_value(target, inner):
                    name = format_key(list(target))
                    where = f' ({name} = "{inner}")' if len(parts) < len(target) else ""
                    shown = repr(values) if len(repr(values)) <= 60 else repr(values)[:57] + "..."
                    problems.append(f'parameters."{key}"{where}: {inner!r} runs only in the single-run engine '
                                    f"(ddmr run), not in a sweep: {instead} (got {shown})")
                    break
    return problems


def parse_sweep(data: Any, *, source: str, sweep_dir: Path | str | None = None) -> Sweep:
    """Validate a parsed sweep document; ``ScenarioError`` has one ``SOURCE: ...`` line per
    problem. With ``sweep_dir`` (the sweep file's folder), a user's ``FILE.py:CLASS`` in
    ``controllers`` becomes absolute (it is relative to the base scenario)."""
    if not isinstance(data, dict):
        raise ScenarioError([f"{source}: a sweep file must be a table, got {type(data).__name__}"])
    try:
        sweep = Sweep.model_validate(data)
    except ValidationError as exc:
        lines = [line for e in exc.errors() for line in describe_error(e).splitlines()]
        raise ScenarioError([f"{source}: {line}" for line in dict.fromkeys(lines)]) from None
    batch = _single_run_only(sweep)
    if batch:
        raise ScenarioError([f"{source}: {line}" for line in batch])
    if sweep_dir is not None:       # a user's FILE.py:CLASS is relative to the base scenario
        from ..control.user import absolute_spec
        base_dir = Path(sweep_dir) / Path(sweep.scenario).parent
        sweep = sweep.model_copy(update={"controllers": [absolute_spec(c, base_dir) for c in sweep.controllers]})
    return sweep


def load_sweep(path: Path | str) -> tuple[Sweep, dict]:
    """Read and validate a sweep file; returns it and its base scenario document (as read)."""
    path = Path(path)
    sweep = parse_sweep(read_toml(path), source=str(path), sweep_dir=path.parent)
    base = read_toml(path.parent / sweep.scenario)
    return sweep, base


# ---------------------------------------------------------------------------- draws

@dataclasses.dataclass(frozen=True, eq=False)
class Column:
    """The values of one parameter for the runs ``0 .. n-1``: ``data[i]``, or
    ``values[data[i]]`` when ``values`` is given (fixed, choice, grid)."""

    data: np.ndarray
    values: tuple | None = None

    def __len__(self) -> int:
        return self.data.shape[0]

    def take(self, start: int, stop: int) -> list:
        """The values of runs ``start .. stop-1`` as Python objects."""
        part = self.data[start:stop].tolist()
        return part if self.values is None else [self.values[j] for j in part]

    def codes(self) -> np.ndarray:
        """(n,) int64 that are equal exactly where two runs' values are (floats by their bits)."""
        data = np.asarray(self.data)
        return data.view(np.int64) if data.dtype == np.float64 else data.astype(np.int64)


def _generator(sweep: Sweep, key: str) -> np.random.Generator:
    return np.random.default_rng([sweep.seed, zlib.crc32(key.encode())])


def draw_columns(sweep: Sweep) -> dict[str, Column]:
    """The value of every parameter for every run, in run order (grid-major: the last grid
    varies fastest, and the ``runs`` draws of a grid point are consecutive)."""
    grids = list(sweep.grids)
    sizes = [len(sweep.parameters[k].values) for k in grids]
    n = sweep.draws
    out: dict[str, Column] = {}
    for key, d in sweep.parameters.items():
        if isinstance(d, Grid):
            j = grids.index(key)
            stride = math.prod(sizes[j + 1:])
            point = np.arange(n, dtype=np.int64) // sweep.runs
            out[key] = Column((point // stride) % sizes[j], tuple(d.values))
        elif isinstance(d, Fixed):
            out[key] = Column(np.broadcast_to(np.zeros(1, dtype=np.int64), (n,)), (d.value,))
        elif isinstance(d, Uniform):
            out[key] = Column(_generator(sweep, key).uniform(d.low, d.high, n))
        elif isinstance(d, Normal):
            x = _generator(sweep, key).normal(d.mean, d.std, n)
            out[key] = Column(np.clip(x, d.min if d.min is not None else -np.inf,
                                      d.max if d.max is not None else np.inf))
        elif isinstance(d, Choice):
            out[key] = Column(_generator(sweep, key).integers(0, len(d.values), n), tuple(d.values))
        else:
            out[key] = Column(_generator(sweep, key).integers(0, 2**32, n, dtype=np.int64))
    return out


def draw(sweep: Sweep) -> dict[str, list]:
    """The value of every parameter for every run, in run order, as lists (see :func:`draw_columns`)."""
    return {k: c.take(0, len(c)) for k, c in draw_columns(sweep).items()}


def set_path(doc: dict, key: str, value) -> None:
    """Set ``doc[key]`` for a key path (:func:`ddmr.scenario.keys.set_key`)."""
    set_key(doc, parse_key(key), value)
