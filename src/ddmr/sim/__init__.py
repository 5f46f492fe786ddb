"""Simulation: fixed-step integrators, the closed-loop engine, open-loop replay, results.

The names below are imported on first use (PEP 562): importing a light module of this
package (:mod:`ddmr.sim.signals`, :mod:`ddmr.sim.windows`) does not import the engine.
"""

from .._lazy import exports

_WHERE = {"MODES": "signals", "SIGNAL_UNITS": "signals", "replay": "engine", "simulate": "engine",
          "INTEGRATORS": "integrators", "Tableau": "integrators", "SimResult": "result", "Status": "result"}

__all__ = sorted(_WHERE)


__getattr__, __dir__ = exports(__name__, _WHERE)
