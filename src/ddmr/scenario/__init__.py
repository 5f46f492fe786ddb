"""Scenario files: TOML, validated (pydantic), the one way to describe a run."""

from .build import RunSpec, build
from .load import ScenarioError, apply_overrides, load_scenario, read_toml, validate_data
from .model import Scenario

__all__ = ["RunSpec", "Scenario", "ScenarioError", "apply_overrides", "build", "load_scenario",
           "read_toml", "validate_data"]
