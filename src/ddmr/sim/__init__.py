"""Simulation: fixed-step integrators, the closed-loop engine, open-loop replay, results.

The names below are imported on first use (PEP 562): importing a light module of this
package (:mod:`ddmr.sim.signals`, :mod:`ddmr.sim.windows`) does not import the engine.
"""

import importlib

_WHERE = {"MODES": "signals", "SIGNAL_UNITS": "signals", "replay": "engine", "simulate": "engine",
          "INTEGRATORS": "integrators", "Tableau": "integrators", "SimResult": "result", "Status": "result"}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'ddmr.sim' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
