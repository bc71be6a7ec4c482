"""The paper comparison's cohort rows from several participants' IOC and GA results (the
benchmark's ``--cohort`` directories): the mean ± SD of their DC solves and the GA/IOC ratio,
by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gaitflow.io import write_parquet
from tests.benchmarks import adaptive_ioc_synthetic as bench

SOLVES = {"p01": (150, 900), "p04": (148, 1001), "p07": (130, 1300)}  # (IOC, GA)


def _results(tmp_path: Path) -> list[str]:
    dirs = []
    table = pd.DataFrame({"time": [0.0, 0.1]})
    for k, (p, (ioc, ga)) in enumerate(SOLVES.items()):
        d = tmp_path / p
        d.mkdir()
        common = {"true_weights": [0.1, 0.5, 0.7, 0.2], "errors": {"rmse_sum": 0.2 + k}, "wall_s": 10.0 * (k + 1)}
        write_parquet(d / "ioc_ones_solution.parquet", table, units={"time": "s"},
                      metadata={**common, "weights": [0.2, 0.5, 0.7, 0.2], "dc_solves": ioc, "ioc_status": "converged"})
        write_parquet(d / "ga_solution.parquet", table, units={"time": "s"},
                      metadata={**common, "weights": [3.0, 0.3, 0.5, 0.4], "dc_solves": ga, "ga_stop": "converged"})
        dirs.append(str(d))
    return dirs


def test_cohort_rows_from_three_participants(tmp_path: Path) -> None:
    record = {"init": "larger", "rerun": 0, "weights": [0.5] * 4, "weight_error": 0.01, "dc_solves": 61,
              "wall_s": 100.0, "true_weights": [0.5] * 4}
    study = {"true_weights": {"p01": [0.1, 0.2, 0.3, 0.4], "p02": [0.2, 0.1, 0.3, 0.5], "p03": [0.3, 0.3, 0.1, 0.2]}}
    out = tmp_path / "out"
    # an earlier table: its measured-subject row is kept as it is, its old cohort row (SYNTHETIC) is not
    earlier = tmp_path / "earlier.csv"
    pd.DataFrame([{"table": "Table IV", "quantity": "dc_solves", "method": "IOC", "variable": "", "paper_mean": 385,
                   "paper_sd": 157, "paper_source": "x", "ours_mean": 105, "ours_sd": 0, "n": 1,
                   "gait": "measured (pipeline)", "synthetic": False, "note": "IOC status max_iterations",
                   "run": "measured run"},
                  {"table": "Table IV", "quantity": "dc_solves", "method": "GA", "variable": "", "paper_mean": 3124,
                   "paper_sd": 941, "paper_source": "x", "ours_mean": 1001, "ours_sd": 0, "n": 1,
                   "gait": "SYNTHETIC cohort reference (p04)", "synthetic": True, "note": "", "run": "old"}]
                 ).to_csv(earlier, index=False)
    bench.write_comparison([record], [], str(out), "label", study, _results(tmp_path), "cohort label",
                           keep_measured=str(earlier))
    table = pd.read_csv(out / "paper_comparison.csv")
    cohort = table[table["run"] == "cohort label"].set_index(["quantity", "method"])
    ioc, ga = cohort.loc[("dc_solves", "IOC")], cohort.loc[("dc_solves", "GA")]
    assert ioc["ours_mean"] == pytest.approx(np.mean([150, 148, 130]))
    assert ioc["ours_sd"] == pytest.approx(np.std([150, 148, 130], ddof=1), rel=1e-3)
    assert ga["ours_mean"] == pytest.approx(np.mean([900, 1001, 1300]))
    assert ga["ours_sd"] == pytest.approx(np.std([900, 1001, 1300], ddof=1), rel=1e-3)
    assert ioc["n"] == ga["n"] == 3 and ga["note"] == "GA stop: converged"
    ratio = cohort.loc[("dc_solves_ratio", "GA/IOC")]
    assert ratio["paper_mean"] == pytest.approx(3124 / 385)
    assert ratio["ours_mean"] == pytest.approx(np.mean([900, 1001, 1300]) / np.mean([150, 148, 130]))
    assert "p01, p04, p07" in ratio["gait"] and "SYNTHETIC" in ratio["gait"]
    # the known-weight records' own row stays
    own = table[(table["quantity"] == "dc_solves") & (table["method"] == "IOC") & (table["run"] == "label")]
    assert own["ours_mean"].iloc[0] == 61
    kept = table[table["run"] == "measured run"]
    assert len(kept) == 1 and kept["ours_mean"].iloc[0] == 105 and not kept["synthetic"].iloc[0]
    assert "old" not in set(table["run"])
