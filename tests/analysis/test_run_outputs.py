"""Results directories: the time series is Parquet by default, CSV on request, both exact."""

import csv

import numpy as np
import pyarrow.parquet as pq
import pytest

from ddmr.analysis.run import run_scenario
from ddmr.scenario import ScenarioError, validate_data
from ddmr.sim.engine import SIGNAL_UNITS


def test_the_default_is_parquet_alone_with_the_units_in_its_schema(tmp_path):
    scenario = validate_data({"name": "units", "simulation": {"duration_s": 0.2}, "output": {"figures": False}})
    result, _, meta, _ = run_scenario(scenario, tmp_path / "run")
    assert "timeseries.parquet" in meta["files"] and "timeseries.csv" not in meta["files"]
    assert not (tmp_path / "run" / "timeseries.csv").exists()
    schema = pq.read_schema(tmp_path / "run" / "timeseries.parquet")
    assert schema.metadata[b"scenario"] == b"units" and b"ddmr_version" in schema.metadata
    for field in schema:
        assert field.metadata[b"unit"].decode() == SIGNAL_UNITS[field.name], field.name
    table = pq.read_table(tmp_path / "run" / "timeseries.parquet")
    for name in table.column_names:            # the simulated floats themselves
        assert np.array_equal(table.column(name).to_numpy(), result[name], equal_nan=True), name


def test_parquet_equals_csv_bit_for_bit(tmp_path):
    scenario = validate_data({"simulation": {"duration_s": 0.5}, "disturbances": {"noise": {"x_m": 0.01}},
                              "output": {"figures": False, "csv": True}})
    result, _, _, _ = run_scenario(scenario, tmp_path / "run")
    table = pq.read_table(tmp_path / "run" / "timeseries.parquet")
    with open(tmp_path / "run" / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    header, values = rows[0], np.array(rows[1:], dtype=float)
    assert table.column_names == header and values.shape == (501, len(header))
    for j, name in enumerate(header):
        # the CSV holds each float's shortest text that reads back to the same float64
        assert np.array_equal(values[:, j], result[name], equal_nan=True), name
        assert np.array_equal(table.column(name).to_numpy(), values[:, j], equal_nan=True), name


def test_a_run_must_write_some_time_series():
    with pytest.raises(ScenarioError, match=r"output.parquet: false with output.csv false writes no time series"):
        validate_data({"output": {"parquet": False}})
