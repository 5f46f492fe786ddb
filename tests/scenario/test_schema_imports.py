"""The schema imports no engine (issue 23): ``import ddmr.scenario.model``, and validating a
scenario, leave the simulation engine and numba unimported; the package's names are imported
on first use, and ``ddmr.scenario.build`` stays the function once its module is imported."""

import subprocess
import sys
from importlib import resources

import pytest

HEAVY = ("ddmr.sim.engine", "ddmr.sim.batch", "numba")


def _imported_after(code: str) -> list[str]:
    """The modules of :data:`HEAVY` that ``code``, run in a fresh interpreter, imports."""
    probe = code + f"\nimport sys\nprint([m for m in {HEAVY!r} if m in sys.modules])"
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    return res.stdout.strip().splitlines()[-1]


@pytest.mark.parametrize("code", ["import ddmr.scenario.model",
                                  "import ddmr.scenario",
                                  "from ddmr.scenario import Scenario, ScenarioError\nScenario()",
                                  "from ddmr.scenario.docs import json_schema, markdown\njson_schema(); markdown()"])
def test_the_schema_imports_no_engine_and_no_numba(code):
    assert _imported_after(code) == "[]"


def test_validating_a_scenario_imports_no_engine_and_no_numba():
    scenario = str(resources.files("ddmr") / "scenarios" / "paper_nominal_pid.toml")
    code = ("from ddmr.scenario import load_scenario\n"
            "from ddmr.scenario.checks import path_warnings, reference_warnings, setting_warnings\n"
            f"s = load_scenario({scenario!r})\n"
            "setting_warnings(s), path_warnings(s), reference_warnings(s)")
    assert _imported_after(code) == "[]"


def test_build_is_the_function_once_its_module_is_imported():
    code = ("import ddmr.scenario.build\n"
            "import ddmr.scenario\n"
            "from ddmr.scenario import build\n"
            "assert callable(build) and build is ddmr.scenario.build, build\n"
            "assert build.__module__ == 'ddmr.scenario.build'\n"
            "import sys\n"
            "assert sys.modules['ddmr.scenario.build'].build is build")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
