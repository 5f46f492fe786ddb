"""The ``[trajectory]`` section: one table per kind of reference path (``kind`` selects it)."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Annotated, Literal, Union

from pydantic import Field, ValidationInfo, field_validator, model_validator

from ...trajectory.circle import Circle
from ...trajectory.lemniscate import FigureEight
from ...trajectory.line import Line
from ...trajectory.sine_then_line import SineThenLine
from .sections import NonNeg, Num, Pos, Section, section_model


# The sections of the analytic paths, generated from the trajectories' own declarations
# (ddmr._params.param: default, unit, bounds and description written once, in the class).
SineThenLineTrajectory = section_model(
    SineThenLine, "The paper's reference: x = c t, y = A sin t until switch_time_s, then the line y = 0.",
    "SineThenLineTrajectory", "sine_then_line")
LineTrajectory = section_model(Line, "A straight line at constant speed.", "LineTrajectory", "line")
CircleTrajectory = section_model(Circle, "A circle at constant speed.", "CircleTrajectory", "circle")
FigureEightTrajectory = section_model(FigureEight, "A figure-eight (lemniscate of Gerono).", "FigureEightTrajectory",
                                      "figure_eight")


class WaypointsTrajectory(Section):
    """Straight legs through waypoints joined by blended corners (clothoids by default), from rest to
    rest at the last waypoint."""

    kind: Literal["waypoints"]
    points_m: list[tuple[Num, Num]] | None = Field(None, description="[[x, y], ...] inline [m]; or give `file`")
    file: str | None = Field(None, description="CSV file of waypoints [m], relative to the scenario file: a header "
                             "naming the x and y columns (x,y / X,Y / x_m,y_m, any case; other columns ignored) or "
                             "none (the first two columns); separated by ',', ';' or tabs; # comment and blank "
                             "lines skipped")
    speed_m_s: Pos = Field(0.5, description="cruise speed on the legs, never exceeded [m/s]")
    corner_radius_m: NonNeg = Field(0.25, description="smallest radius of a corner's blend (the arc's radius for "
                                    "corners = \"arc\"), clipped per corner so that the blend fits within half of "
                                    "each adjacent leg; 0: sharp corners, where the reference stops and turns on "
                                    "the spot [m]")
    corners: Literal["clothoid", "arc", "turn_in_place"] = Field("clothoid", description=(
        "how corners are blended: clothoid (curvature 0 to 1/corner_radius_m and back, linear in arc length: "
        "omega_r continuous), arc (a circular arc: omega_r steps where it meets a leg; the corners of earlier "
        "ddmr versions), turn_in_place (stop at each corner and turn on the spot); a reversal (U-turn) always "
        "turns on the spot"))
    max_yaw_rate_rad_s: Pos = Field(1.0, description="largest |omega_r| of a turn on the spot [rad/s]")
    max_yaw_acceleration_rad_s2: Pos = Field(2.0, description="largest |d omega_r/dt| of a turn on the spot, "
                                             "which stays continuous [rad/s^2]")
    max_acceleration_m_s2: Pos = Field(0.5, description="largest magnitude of dv_r/dt, which stays continuous "
                                       "(smooth speed changes from rest to rest) [m/s^2]")
    max_lateral_acceleration_m_s2: Pos = Field(0.5, description="on a blend of smallest radius r the speed is at "
                                               "most sqrt(this * r), so v_r^2 |kappa| <= this [m/s^2]")

    def make(self):
        """The :class:`ddmr.trajectory.Waypoints` of this table (one object per distinct table)."""
        return _waypoints(tuple(self.points_m), self.speed_m_s, self.corner_radius_m,
                          self.max_acceleration_m_s2, self.max_lateral_acceleration_m_s2, self.corners,
                          self.max_yaw_rate_rad_s, self.max_yaw_acceleration_rad_s2)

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


@functools.lru_cache(maxsize=16)
def _waypoints(points, speed, corner, acceleration, lateral, corners="clothoid", yaw_rate=1.0, yaw_acceleration=2.0):
    from ...trajectory.waypoints import Waypoints
    return Waypoints(points_m=points, speed_m_s=speed, corner_radius_m=corner,
                     max_acceleration_m_s2=acceleration, max_lateral_acceleration_m_s2=lateral, corners=corners,
                     max_yaw_rate_rad_s=yaw_rate, max_yaw_acceleration_rad_s2=yaw_acceleration)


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
TRAJECTORY_KINDS = ("sine_then_line", "line", "circle", "figure_eight", "waypoints")
