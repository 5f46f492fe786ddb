"""The ``[simulation]``, ``[metrics]`` and ``[output]`` sections: how a run is simulated, where
its metrics look, and what it writes."""

from __future__ import annotations

import math
from typing import Annotated, Literal

from pydantic import Field, Strict, TypeAdapter, ValidationError, field_validator, model_validator
from pydantic_core import PydanticCustomError

from ...sim.integrators import INTEGRATORS
from ...sim.signals import CONTROL_PERIOD_S, DURATION_S, MAX_SAMPLES, MODES, SIGNAL_UNITS
from ...sim.windows import MetricSettings
from .sections import Flag, Num, Pos, Section, section_model


#: ``simulation.duration_s = "auto"`` runs this long past the trajectory's end, and past each
#: payload landing [s]: three time constants ``1/k1`` of the along-track error with the
#: default gains (k1 = 1.5 1/s).
AUTO_SETTLING_S = 2.0


def auto_duration_s(path_end_s: float, payload_times_s=()) -> tuple[float, str]:
    """``simulation.duration_s = "auto"`` [s]: :data:`AUTO_SETTLING_S` past the later of the
    path's end ``path_end_s`` and the last payload landing (``payload_times_s`` [s]); and
    how it came about, as text (``" = the trajectory's end at 38.2 s + 2 s"``)."""
    last = max(payload_times_s, default=-math.inf)
    if last > path_end_s:
        return last + AUTO_SETTLING_S, f" = the last payload's landing at {last:g} s + {AUTO_SETTLING_S:g} s"
    return path_end_s + AUTO_SETTLING_S, f" = the trajectory's end at {path_end_s:g} s + {AUTO_SETTLING_S:g} s"


_SubstepsInt = Annotated[int, Strict(), Field(ge=1, le=10_000)]
_SUBSTEPS_ADAPTER = TypeAdapter(_SubstepsInt)


class Simulation(Section):
    """How the run is simulated."""

    duration_s: Pos | Literal["auto"] = Field(DURATION_S, description=(
        f'simulated time [s], or "auto": to the end of the trajectory (it must have one: kind = "waypoints") '
        f'or the last payload landing, whichever is later, plus {AUTO_SETTLING_S:g} s to settle; the resolved '
        'scenario holds the number. A payload must land before the end'))
    control_period_s: Pos = Field(CONTROL_PERIOD_S, description="controller sample period [s] (the logging interval)")
    substeps: _SubstepsInt | Literal["auto"] = Field("auto", description=(
        'integrator steps per control period [-], or "auto": the fewest whose step keeps the integrator '
        "stable and accurate (error <= 1e-4 per time constant) on the fastest mode of the plant simulated "
        "(the motors' electrical mode, each payload phase, the mismatch; in continuous mode the controller's "
        'filters too): 4 for the default robot at 1 kHz; metadata.json records the number used as substeps_used. '
        "A number too small for the plant is refused with the count that works"))
    mode: Literal[MODES] = Field(MODES[0], description="zero-order-hold digital controller, or evaluated at every integrator stage")
    integrator: Literal[tuple(INTEGRATORS)] = Field("rk4", description="fixed-step scheme")
    initial_pose: tuple[Num, Num, Num] | Literal["path"] = Field((0.0, 0.0, 0.0), description=(
        '[x_m, y_m, theta_rad], or "path": the reference\'s own start (x_r, y_r, theta_r at t = 0). The default is '
        "the origin (the paper's start), whatever the trajectory: left unset, a start farther from the reference "
        "than metrics.capture_radius_m is warned about (a start set here is taken as meant)"))
    initial_velocity: tuple[Num, Num] = Field((0.0, 0.0), description="[v_m_s, omega_rad_s]")
    seed: Annotated[int, Strict(), Field(ge=0, le=2**32 - 1)] = Field(0, description="seed of every random draw of the run")

    @field_validator("substeps", mode="before")
    @classmethod
    def _substeps_or_auto(cls, v):
        # one message per problem, as for a plain integer (not one per branch of the union)
        if v == "auto":
            return v
        if isinstance(v, str):
            raise PydanticCustomError("int_type", 'Input should be a valid integer or "auto"')
        try:
            return _SUBSTEPS_ADAPTER.validate_python(v)
        except ValidationError as exc:
            err = exc.errors()[0]
            raise PydanticCustomError(err["type"], err["msg"]) from None

    @model_validator(mode="after")
    def _period_within_duration(self):
        if self.duration_s != "auto":          # "auto" is checked once resolved (Scenario)
            self.check_timing(self.duration_s, self.control_period_s)
        return self

    @staticmethod
    def check_timing(duration_s: float, control_period_s: float, auto: str = "") -> None:
        """``ValueError`` unless ``control_period_s <= duration_s`` and the run has at most
        ``MAX_SAMPLES`` samples; ``auto`` describes a duration that "auto" resolved."""
        if control_period_s > duration_s:
            raise ValueError(f"simulation.control_period_s: must be <= simulation.duration_s "
                             f"({duration_s}{auto}), got {control_period_s}")
        if duration_s / control_period_s > MAX_SAMPLES:
            raise ValueError(f"simulation.duration_s: {duration_s} s{auto} at {control_period_s} s "
                             f"per sample is more than {MAX_SAMPLES:,} samples; shorten it or "
                             "lengthen control_period_s")


Metrics = section_model(MetricSettings, "Where the metrics look (defaults: the paper's).", "Metrics")


FIGURES = ("path", "errors", "velocities", "wheels")


class Output(Section):
    """What a run writes."""

    signals: list[str] | Literal["all"] = Field("all", description="signals in the time series: 'all' or a list of names")
    figures: list[Literal[FIGURES]] | bool = Field(True, description=f"figures to draw: true (all), false, or a list of {list(FIGURES)}")
    parquet: Flag = Field(True, description="write the time series as timeseries.parquet (binary, exact, units in its schema)")
    csv: Flag = Field(False, description="also write the time series as timeseries.csv (text, every float exact)")
    log: Literal["samples", "plant"] = Field("samples", description=(
        "samples: the time series at the control samples; plant: also timeseries_plant.parquet, the plant at every "
        "integrator step (currents, torques, armature voltages, power: what happens between samples), which the "
        "wheels figure then draws (reduced model only)"))

    @field_validator("signals")
    @classmethod
    def _known_signals(cls, v):
        if v != "all":
            unknown = [s for s in v if s not in SIGNAL_UNITS]
            if unknown:
                raise ValueError(f"unknown signal(s) {unknown}; known: {sorted(SIGNAL_UNITS)}")
        return v

    @model_validator(mode="after")
    def _some_time_series(self):
        if self.log == "plant" and not self.parquet:
            raise ValueError('output.log: "plant" writes timeseries_plant.parquet: it needs output.parquet = true')
        if not (self.parquet or self.csv):
            raise ValueError("output.parquet: false with output.csv false writes no time series, which "
                             "`ddmr report` and `ddmr animate` read; set one of them true")
        return self
