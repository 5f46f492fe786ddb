"""Scenario files: TOML, validated (pydantic), the one way to describe a run.

The names below are imported on first use (PEP 562): ``import ddmr.scenario.model`` (the
schema) imports neither the simulation engine nor numba; a run imports the engine when it
starts (:meth:`RunSpec.simulate`).
"""

import sys
import types

from .._lazy import exports

_WHERE = {"RunSpec": "build", "Scenario": "model", "ScenarioError": "errors", "apply_overrides": "load",
          "build": "build", "load_scenario": "load", "read_toml": "load", "validate_data": "load"}

__all__ = ["RunSpec", "Scenario", "ScenarioError", "apply_overrides", "build", "load_scenario",
           "read_toml", "validate_data"]


__getattr__, __dir__ = exports(__name__, _WHERE)


class _Package(types.ModuleType):
    """This package, whose ``build`` is the function :func:`build` even once its submodule
    ``build`` is imported (the import system sets a package's attribute to each submodule it
    loads: ``ddmr.scenario.build`` would then be the module)."""

    def __setattr__(self, name, value):
        if name == "build" and isinstance(value, types.ModuleType):
            value = value.build
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
