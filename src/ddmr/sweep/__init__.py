"""Sweeps over scenarios: the file format, the draws, checking and running them."""

from .run import run_sweep
from .spec import Column, Sweep, draw, draw_columns, load_sweep, parse_sweep, set_path

__all__ = ["Column", "Sweep", "draw", "draw_columns", "load_sweep", "parse_sweep", "run_sweep", "set_path"]
