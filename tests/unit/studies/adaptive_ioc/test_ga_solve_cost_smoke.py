"""The GA solve-cost benchmark (tests/benchmarks/adaptive_ioc_ga_solve_cost.py) at a tiny size, so
that `make test` keeps it working: p01's inputs made by the stage functions, three weight vectors
at 4 intervals, each solved warm from w = 1 and warm from the nearest evaluated weights."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.benchmarks import adaptive_ioc_ga_solve_cost as bench


def test_ga_solve_cost_benchmark_smoke(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GAITFLOW_COMPILE", "0")
    out = tmp_path / "out.json"
    bench.main(["--n-intervals", "4", "--samples", "30", "--order", "2", "--uniform", "2",
                "--workdir", str(tmp_path / "work"), "--out", str(out)])
    record = json.loads(out.read_text())
    summary = record["summary"]
    assert summary["n_intervals"] == 4 and summary["solves"] == 3 and set(record["runs"]) == {"base", "nearest"}
    assert all(len(record["runs"][m]) == 3 for m in ("base", "nearest"))
    # the first vector's nearest evaluated weights are w = 1 itself: both modes start from the same
    # solution and must reach the same optimum (the same solve, so to the last digits)
    base, nearest = record["runs"]["base"][0], record["runs"]["nearest"][0]
    assert base["success"] and base["iterations"] == nearest["iterations"] > 0
    assert base["objective"] == pytest.approx(nearest["objective"], rel=1e-12)
    assert summary["other_optimum"] + summary["nearest_lower"] + summary["nearest_higher"] <= 3
