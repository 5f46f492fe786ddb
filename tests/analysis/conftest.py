"""Results directories shared by the report and animation tests (written once per session)."""

import pytest

from ddmr.analysis.reproduce import reproduce
from ddmr.analysis.run import run_scenario
from ddmr.scenario import validate_data


@pytest.fixture(scope="session")
def reproduction(tmp_path_factory):
    """A ``ddmr reproduce`` directory (paper gains): figures, metrics, runs/, report.html."""
    out = tmp_path_factory.mktemp("repro") / "ddmr-reproduction"
    reproduce(out, gains="paper")
    return out


def _short(loop: str, **extra) -> dict:
    return {"name": f"short-{loop}", "controller": {"velocity_loop": loop},
            "simulation": {"duration_s": 3.0, "control_period_s": 0.002},
            "disturbances": {"payload": [{"mass_kg": 1.0, "time_s": 1.5}]},
            "output": {"figures": False}, **extra}


@pytest.fixture(scope="session")
def short_runs(tmp_path_factory):
    """Two 3 s run directories, KBBC + PID and KBBC + SMC, a 1 kg payload at 1.5 s."""
    base = tmp_path_factory.mktemp("short")
    dirs = []
    for loop in ("pid", "smc"):
        run_scenario(validate_data(_short(loop)), base / loop)
        dirs.append(base / loop)
    return dirs
