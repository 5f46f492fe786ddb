"""docs/sweeps.md is generated from the sweep model and must equal what it generates now."""

from pathlib import Path

from ddmr.sweep import budget
from ddmr.sweep.docs import markdown
from ddmr.sweep.spec import DISTRIBUTIONS, FORBIDDEN_KEYS, Sweep

DOC = Path(__file__).resolve().parents[2] / "docs" / "sweeps.md"


def test_sweep_reference_is_up_to_date():
    assert DOC.read_text() == markdown(), (
        "docs/sweeps.md is stale: regenerate it with `python -m ddmr.sweep.docs > docs/sweeps.md`")


def test_every_field_distribution_and_bound_is_documented():
    text = markdown()
    for name in Sweep.model_fields:
        assert f"| `{name}` |" in text, name
    for dist, model in DISTRIBUTIONS.items():
        assert f'### `dist = "{dist}"`' in text, dist
        for field in model.model_fields:
            section = text.split(f'### `dist = "{dist}"`')[1].split("###")[0]
            assert field == "dist" or f"| `{field}` |" in section, (dist, field)
    for key in FORBIDDEN_KEYS:
        assert f"`{key}`" in text
    for bound in (f"{budget.MAX_RUNS:,} runs", budget.size(budget.MAX_MEMORY_BYTES),
                  budget.size(budget.MAX_DISK_BYTES), f"{budget.ENVELOPE_RUNS:,} runs per controller"):
        assert bound in text, bound
