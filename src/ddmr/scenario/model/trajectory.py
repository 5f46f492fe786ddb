"""The ``[trajectory]`` section: one table per kind of reference path (``kind`` selects it)."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import Field, ValidationInfo, create_model, field_validator, model_validator

from ...trajectory.circle import Circle
from ...trajectory.lemniscate import FigureEight
from ...trajectory.line import Line
from ...trajectory.sine_then_line import SineThenLine
from ...trajectory.waypoints import Waypoints
from .sections import Num, Section, declared_fields, section_declarations, section_model


#: The analytic paths: ``{kind: (class, the section's one line)}``.
ANALYTIC_PATHS = {
    "sine_then_line": (SineThenLine, "The paper's reference: x = c t, y = A sin t until switch_time_s, then the "
                       "line y = 0."),
    "line": (Line, "A straight line at constant speed."),
    "circle": (Circle, "A circle at constant speed."),
    "figure_eight": (FigureEight, "A figure-eight (lemniscate of Gerono)."),
}


class _AnalyticPath(Section):
    def make(self):
        """The trajectory of this table."""
        return ANALYTIC_PATHS[self.kind][0](**self.model_dump(exclude={"kind"}))


def _analytic_section(kind: str) -> type[Section]:
    cls, doc = ANALYTIC_PATHS[kind]
    return section_model(cls, doc, f"{cls.__name__}Trajectory", kind, _AnalyticPath)


# The sections of the analytic paths, generated from the trajectories' own declarations
# (ddmr._params.param: default, unit, bounds and description written once, in the class).
SineThenLineTrajectory = _analytic_section("sine_then_line")
LineTrajectory = _analytic_section("line")
CircleTrajectory = _analytic_section("circle")
FigureEightTrajectory = _analytic_section("figure_eight")


class _WaypointsSource(Section):
    """Straight legs through waypoints joined by blended corners (clothoids by default), from rest to
    rest at the last waypoint."""

    kind: Literal["waypoints"]
    points_m: list[tuple[Num, Num]] | None = Field(None, description="[[x, y], ...] inline [m]; or give `file`")
    file: str | None = Field(None, description="CSV file of waypoints [m], relative to the scenario file: a header "
                             "naming the x and y columns (x,y / X,Y / x_m,y_m, any case; other columns ignored) or "
                             "none (the first two columns); separated by ',', ';' or tabs; # comment and blank "
                             "lines skipped")

    def make(self):
        """The :class:`ddmr.trajectory.Waypoints` of this table (one object per distinct table)."""
        return _waypoints(tuple(self.points_m), tuple((k, getattr(self, k)) for k in section_declarations(Waypoints)))

    def end_time_s(self) -> float:
        """When the reference stops at the last waypoint [s]."""
        return self.make().end_time_s

    @field_validator("points_m", mode="before")
    @classmethod
    def _pairs(cls, v):
        if isinstance(v, list) and v and not all(isinstance(p, (list, tuple)) and len(p) == 2 for p in v):
            bad = next(i for i, p in enumerate(v) if not (isinstance(p, (list, tuple)) and len(p) == 2))
            raise ValueError(f"must be a list of [x, y] pairs, e.g. [[0.0, 0.0], [1.0, 1.0]]; "
                             f"entry [{bad}] is {v[bad]!r}")
        return v

    @field_validator("points_m")
    @classmethod
    def _enough_points(cls, v):
        if v is not None and len(v) < 2:
            raise ValueError(f"needs at least 2 waypoints, got {len(v)}")
        return v

    @field_validator("file")
    @classmethod
    def _readable_file(cls, v, info: ValidationInfo):
        if v is not None:
            points = _read_waypoints(Path((info.context or {}).get("base_dir", ".")) / v)
            if len(points) < 2:
                raise ValueError(f"needs at least 2 waypoints, got {len(points)} in {v}")
        return v

    @model_validator(mode="after")
    def _one_source(self, info: ValidationInfo):
        if (self.points_m is None) == (self.file is None):
            raise ValueError("trajectory: give exactly one of `points_m` and `file`")
        if self.file is not None:
            base = Path((info.context or {}).get("base_dir", "."))
            object.__setattr__(self, "points_m", _read_waypoints(base / self.file))
        return self


#: ``[trajectory]`` of kind "waypoints": the points, then the path's parameters, generated from
#: :class:`ddmr.trajectory.Waypoints`' declarations.
WaypointsTrajectory = create_model("WaypointsTrajectory", __base__=_WaypointsSource,
                                   __doc__=_WaypointsSource.__doc__, **declared_fields(Waypoints))


@functools.lru_cache(maxsize=16)
def _waypoints(points, params):
    return Waypoints(points_m=points, **dict(params))


_MAX_WAYPOINT_FILE_BYTES = 16 * 2**20


def _read_waypoints(path: Path) -> list[tuple[float, float]]:
    from ..._files import FileReadError, read_limited
    try:
        # a regular file only, read no further than the limit (a FIFO or /dev/zero is refused unread)
        raw = read_limited(path, _MAX_WAYPOINT_FILE_BYTES, "a waypoint CSV file")
        text = raw.decode("utf-8").removeprefix("\ufeff")
    except FileReadError as exc:
        if exc.kind == "missing":
            raise ValueError(f"no such waypoint file: {path}") from None
        if exc.kind == "too-large":
            raise ValueError(f"waypoint file {path}: {exc.reason.replace(' for a waypoint CSV file', '')}") from None
        raise ValueError(f"waypoint file {path}: {exc.reason}") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"waypoint file {path}: not UTF-8 text (byte {exc.start})") from None
    from ...trajectory.waypoints import parse_waypoint_csv
    try:
        return parse_waypoint_csv(text)       # the forms accepted: its docstring
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


Trajectory = Annotated[Union[SineThenLineTrajectory, LineTrajectory, CircleTrajectory,
                             FigureEightTrajectory, WaypointsTrajectory], Field(discriminator="kind")]
TRAJECTORY_KINDS = (*ANALYTIC_PATHS, "waypoints")
