"""The tracking_formulations benchmark (tests/benchmarks/test_tracking_formulations.py) in its smoke
mode: tiny window and mesh, uncompiled, so that the benchmark cannot rot."""

from __future__ import annotations

import json

from tests.benchmarks import test_tracking_formulations as bench
from tests.benchmarks.engine import FIELDS


def test_benchmark_smoke_mode_writes_its_records(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("GAITFLOW_BENCH_SMOKE", "1")
    monkeypatch.setenv("GAITFLOW_BENCH_OUT", str(tmp_path))
    bench.test_tracking_formulations_benchmark()
    records = json.loads((tmp_path / "tracking_formulations.json").read_text())
    assert [r["problem"] for r in records] == ["formulation_D1"] * 2 + ["formulation_C1"] * 2
    for r in records:
        assert set(FIELDS) <= set(r)
        assert r["smoke"] and r["n_intervals"] == 3 and r["status"] == "Solve_Succeeded"
        assert r["target_s"] == {"formulation_D1": 30.0, "formulation_C1": 60.0}[r["problem"]]
