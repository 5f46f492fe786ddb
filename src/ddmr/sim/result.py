"""The frozen result of a simulation."""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np


class Status(enum.Enum):
    """How a run ended; each value is the message a user reads."""

    OK = "completed"
    DIVERGED = ("diverged: the state became non-finite or left its physical bounds "
                "(|v| <= 50 m/s, |ω| <= 500 rad/s, |i| <= 1000 A, |θ| <= 1e6 rad); lower the gains, or raise "
                "the filter time constants or the control rate")


@dataclasses.dataclass(frozen=True, eq=False)
class SimResult:
    """Logged signals of one run, one row per control sample.

    Attributes
    ----------
    t_s : ndarray (T,)
        Sample times [s].
    signals : Mapping[str, ndarray (T,)]
        Every logged signal by name (see :data:`ddmr.sim.engine.SIGNAL_UNITS`); also
        ``result["name"]``.
    status : Status
        ``Status.OK``, or ``Status.DIVERGED`` with the run cut at :attr:`diverged_at_s`.
    meta : Mapping[str, Any]
        Settings of the run (plant, controller, mode, ...), for reports.
    """

    t_s: np.ndarray
    signals: Mapping[str, np.ndarray]
    status: Status
    meta: Mapping[str, Any]
    diverged_at_s: float | None = None

    def __post_init__(self) -> None:
        for arr in self.signals.values():
            arr.flags.writeable = False
        object.__setattr__(self, "signals", MappingProxyType(dict(self.signals)))
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; available: {', '.join(self.signals)}") from None

    @property
    def ok(self) -> bool:
        return self.status is Status.OK

    def state(self, labels) -> np.ndarray:
        """Stack the named signals as ``(T, len(labels))``."""
        return np.stack([self[n] for n in labels], axis=-1)
