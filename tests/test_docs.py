"""Docs generated from code must equal what the code generates now."""

from pathlib import Path

from ddmr.scenario.docs import markdown

ROOT = Path(__file__).resolve().parents[1]


def test_scenario_reference_is_up_to_date():
    assert (ROOT / "docs" / "scenarios.md").read_text() == markdown(), (
        "docs/scenarios.md is stale: regenerate it with `ddmr schema --markdown > docs/scenarios.md`")


def test_every_model_key_is_documented():
    from ddmr.scenario.model import Scenario
    text = (ROOT / "docs" / "scenarios.md").read_text()

    def walk(model):
        for name, field in model.model_fields.items():
            yield name
            for sub in getattr(field.annotation, "__args__", ()) + (field.annotation,):
                if isinstance(sub, type) and hasattr(sub, "model_fields"):
                    yield from walk(sub)

    missing = [k for k in set(walk(Scenario)) if f"`{k}`" not in text and f"[{k}" not in text
               and f".{k}]" not in text and f".{k}." not in text]
    assert not missing, missing


def test_readme_scenario_example_validates(tmp_path):
    import re

    from ddmr.scenario import load_scenario
    block = re.search(r"```toml\n(.*?)```", (ROOT / "README.md").read_text(), re.S).group(1)
    (tmp_path / "path.csv").write_text("x,y\n0,0\n1,0.5\n2,0\n")
    (tmp_path / "s.toml").write_text(block)
    s = load_scenario(tmp_path / "s.toml")
    assert s.controller.velocity_loop == "smc" and s.disturbances.encoder.counts_per_rev == 2048
    assert s.trajectory.points_m[1] == (1.0, 0.5)


def test_readme_sweep_example_validates(tmp_path):
    import re

    from ddmr.sweep import draw, load_sweep
    block = re.findall(r"```toml\n(.*?)```", (ROOT / "README.md").read_text(), re.S)[1]
    (tmp_path / "base.toml").write_text("[[disturbances.payload]]\nmass_kg = 1.0\ntime_s = 5.0\n")
    (tmp_path / "s.toml").write_text(block)
    sweep, _ = load_sweep(tmp_path / "s.toml")
    assert len(draw(sweep)["robot.chassis_mass_kg"]) == 3000     # 1000 draws x 3 grid points


def test_metrics_reference_is_up_to_date():
    from ddmr.sim.metric_defs import markdown as metrics_markdown
    assert (ROOT / "docs" / "metrics.md").read_text() == metrics_markdown(), (
        "docs/metrics.md is stale: regenerate it with `python -m ddmr.sim.metric_defs > docs/metrics.md`")
