"""What a results directory is read into (:class:`RunData`, :class:`Results`), the limits
on what is read, and what the readers share: :class:`ResultsError` and its wording."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ..._files import FileReadError
from ...scenario.load import MAX_INPUT_BYTES

#: Signals a report or an animation draws; a run without some of them is drawn without those.
PLOT_SIGNALS = ("t", "x_r", "y_r", "theta_r", "v_r", "omega_r", "x", "y", "theta", "v", "omega",
                "i_R", "i_L", "e_x", "e_y", "e_theta", "v_c", "omega_c", "u_R", "u_L", "tau_R", "tau_L",
                "position_error", "mass")
#: Signals without which a run cannot be drawn at all.
REQUIRED_SIGNALS = ("t", "x", "y", "theta", "x_r", "y_r")
#: Largest scenario.toml, metrics.json or metadata.json read [bytes] (as any input file).
MAX_DOCUMENT_BYTES = MAX_INPUT_BYTES
#: Largest |x|, |y| [m] and |theta| [rad] drawn (|theta| as the simulator's divergence bound).
MAX_POSITION_M, MAX_HEADING_RAD = 1e9, 1e6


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
        The resolved scenario (``scenario.toml``, validated) as nested dicts.
    metrics, meta : Mapping
        ``metrics.json`` and ``metadata.json``.
    signals : Mapping[str, ndarray (T,)]
        The time series by name (SI units, see :data:`ddmr.sim.engine.SIGNAL_UNITS`); for a
        diverged run, up to the last sample before the divergence.
    diverged_at_s : float or None
        When the run diverged [s] (its last logged sample), None if it did not.
    """

    label: str
    path: Path
    scenario: Any
    metrics: Any
    meta: Any
    signals: Any
    diverged_at_s: float | None = None

    def __post_init__(self) -> None:
        for arr in self.signals.values():
            arr.flags.writeable = False
        object.__setattr__(self, "signals", MappingProxyType(dict(self.signals)))

    @property
    def t_s(self) -> np.ndarray:
        return self.signals["t"]

    @property
    def t_end_s(self) -> float:
        """Where the run ends [s]: its last sample, or when it diverged."""
        return float(self.t_s[-1]) if self.diverged_at_s is None else float(self.diverged_at_s)

    @property
    def control_period_s(self) -> float:
        """The logging interval [s] (the scenario's, else the first step of ``t``)."""
        period = self.scenario.get("simulation", {}).get("control_period_s")
        if isinstance(period, (int, float)) and not isinstance(period, bool) and period > 0:
            return float(period)
        return float(self.t_s[1] - self.t_s[0]) if len(self.t_s) > 1 else 1.0

    @property
    def payloads(self) -> list[dict]:
        """The payload events, ``[{mass_kg, time_s, offset_m}, ...]``, by landing time."""
        events = self.scenario.get("disturbances", {}).get("payload", [])
        return sorted(({"offset_m": 0.0, **e} for e in events), key=lambda e: e["time_s"])

    @property
    def actuator_kind(self) -> str:
        """``"dc"``, ``"torque"`` or ``"velocity"`` (the scenario's ``actuator.kind``)."""
        return self.scenario.get("actuator", {}).get("kind", "dc")

    @property
    def is_dc(self) -> bool:
        return self.actuator_kind == "dc"


@dataclasses.dataclass(frozen=True)
class Results:
    """The runs of one or more results directories and, for a reproduction, its claims."""

    runs: tuple[RunData, ...]
    claims: tuple[dict, ...] = ()
    study: Any = None          # a reproduction's metrics.json without its runs: gains, setting, ...
    sources: tuple[str, ...] = ()


# ---------------------------------------------------------------- small helpers

def shown_value(value, limit: int = 40) -> str:
    """``repr(value)``, cut to ``limit`` characters (a message stays one short line)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def file_problem(exc: FileReadError) -> str:
    """One line for a file of a results directory that cannot be read (not a missing one)."""
    reason = exc.reason.removeprefix("cannot read it: ")
    return f"{exc.path}: {reason}" if exc.kind == "not-regular" else f"{exc.path}: cannot read it ({reason})"
