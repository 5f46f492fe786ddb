"""Results directories: the Parquet time series equals the CSV one."""

import csv

import numpy as np
import pytest

from ddmr.analysis.run import run_scenario
from ddmr.scenario import validate_data

pq = pytest.importorskip("pyarrow.parquet")


def test_parquet_equals_csv(tmp_path):
    scenario = validate_data({"simulation": {"duration_s": 0.5}, "output": {"figures": False}})
    run_scenario(scenario, tmp_path / "run")
    table = pq.read_table(tmp_path / "run" / "timeseries.parquet")
    with open(tmp_path / "run" / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    header, values = rows[0], np.array(rows[1:], dtype=float)
    assert table.column_names == header
    for j, name in enumerate(header):
        # CSV holds 17 significant digits: a float64 round-trips exactly
        assert np.array_equal(table.column(name).to_numpy(), values[:, j], equal_nan=True)
