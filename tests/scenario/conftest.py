"""Shared paths and a subprocess runner for the scenario-file tests."""

import os
import subprocess
import sys
import tempfile
from importlib import resources
from pathlib import Path

import pytest

# Hypothesis keeps caches in ./.hypothesis unless told otherwise; keep the checkout clean
# (read lazily by hypothesis, on the first example run).
os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY",
                      os.path.join(tempfile.gettempdir(), "ddmr-tests-hypothesis"))

TEMPLATE = Path(str(resources.files("ddmr") / "scenarios" / "paper_nominal_pid.toml"))


def run_ddmr(*args, cwd, timeout=120, **kwargs):
    """``python -m ddmr.cli ARGS`` as a user runs it; returns the CompletedProcess (text)."""
    return subprocess.run([sys.executable, "-m", "ddmr.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, **kwargs)


@pytest.fixture(scope="session")
def ddmr_cli():
    return run_ddmr


@pytest.fixture(scope="session")
def template() -> Path:
    return TEMPLATE
