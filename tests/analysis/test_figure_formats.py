"""Static figures for print: --format png, pdf or both."""

import subprocess
import sys

import pytest

from ddmr.analysis.plots import save_figure
from ddmr.cli import main


def test_run_writes_each_figure_in_each_format(tmp_path):
    scen = tmp_path / "s.toml"
    scen.write_text('[simulation]\nduration_s = 0.5\n[output]\nfigures = ["path", "errors"]\n')
    out = tmp_path / "run"
    assert main(["run", str(scen), "--out", str(out), "--format", "png,pdf"]) == 0
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["errors.pdf", "errors.png", "path.pdf", "path.png"]
    assert (out / "figures" / "path.pdf").read_bytes().startswith(b"%PDF")
    assert main(["run", str(scen), "--out", str(out), "--format", "pdf", "--force"]) == 0
    assert sorted(p.name for p in (out / "figures").iterdir()) == ["errors.pdf", "path.pdf"]


@pytest.mark.parametrize("value", ["svg", "png,jpeg", ","])
def test_unknown_format_is_one_line_exit_2(tmp_path, value):
    scen = tmp_path / "s.toml"
    scen.write_text('[simulation]\nduration_s = 0.5\n')
    res = subprocess.run([sys.executable, "-m", "ddmr.cli", "run", str(scen), "--out", str(tmp_path / "run"),
                          "--format", value], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and res.stderr.count("\n") == 1
    assert f"--format must be png, pdf or png,pdf, got {value!r}" in res.stderr
    assert not (tmp_path / "run").exists()


def test_pdf_is_reproducible(tmp_path):
    import matplotlib.pyplot as plt
    pdfs = []
    for name in ("a", "b"):
        fig, ax = plt.subplots()
        ax.plot([0, 1], [1, 0])
        pdfs += save_figure(fig, tmp_path / f"{name}.png", ("pdf",))
    assert pdfs[0].read_bytes() == pdfs[1].read_bytes()
    with pytest.raises(ValueError, match="formats"):
        save_figure(plt.figure(), tmp_path / "c.png", ("svg",))


def test_figures_drawn_in_parallel_are_the_same_files_as_drawn_one_by_one(tmp_path, monkeypatch):
    """The figures of a run, drawn in forked workers and in this process: the same bytes, and
    laid out inside the figure (every axis label and title within its bounds, none cut)."""
    import numpy as np
    from PIL import Image

    from ddmr.analysis import plots
    from ddmr.scenario import build, validate_data
    result = build(validate_data({"simulation": {"duration_s": 2.0}, "disturbances": {
        "payload": [{"mass_kg": 1.0, "time_s": 1.0}]}})).simulate()
    files = {}
    for workers in ("2", "1"):
        monkeypatch.setenv("DDMR_FIGURE_WORKERS", workers)
        out = tmp_path / workers
        paths = plots.run_figures(result, out, ["path", "errors", "velocities", "wheels"], title="t", note="a note")
        files[workers] = {p.name: p.read_bytes() for p in paths}
    assert files["1"] == files["2"] and len(files["1"]) == 4
    for name in files["1"]:
        image = np.asarray(Image.open(tmp_path / "1" / name).convert("L"))
        # the texts reach near the edges but leave a white frame (nothing drawn across it)
        for edge in (image[:, :3], image[:, -3:], image[:3, :]):
            assert edge.min() > 200, name
        assert image[:, :40].min() < 100, f"{name}: the y label should sit near the left edge"
