"""Simulation: fixed-step integrators, the closed-loop engine, open-loop replay, results."""

from .engine import MODES, SIGNAL_UNITS, replay, simulate
from .integrators import INTEGRATORS, Tableau
from .result import SimResult, Status

__all__ = ["INTEGRATORS", "MODES", "SIGNAL_UNITS", "SimResult", "Status", "Tableau", "replay", "simulate"]
