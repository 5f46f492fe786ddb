"""Sweeps over scenarios (issue 4, in progress): the file format and the draws."""

from .run import run_specs, run_sweep
from .spec import Sweep, draw, load_sweep, set_path

__all__ = ["Sweep", "draw", "load_sweep", "run_specs", "run_sweep", "set_path"]
