"""The adaptive-IOC benchmark (tests/benchmarks/test_adaptive_ioc.py) in its smoke mode, so that
`make test` (which skips tests/benchmarks) keeps it working: p04's inputs made by the stage
functions, then 3 IOC updates at 6 intervals, in CasADi's virtual machine (no compile)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.benchmarks import test_adaptive_ioc as bench


def test_adaptive_ioc_benchmark_smoke(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GAITFLOW_BENCH_SMOKE", "1")
    monkeypatch.setenv("GAITFLOW_BENCH_OUT", str(tmp_path / "out"))
    monkeypatch.setenv("GAITFLOW_COMPILE", "0")
    bench.test_adaptive_ioc_benchmark(tmp_path)
    [record] = json.loads((tmp_path / "out/adaptive_ioc.json").read_text())
    assert record["problem"] == "adaptive_ioc_100" and record["smoke"] and record["status"] == "max_iterations"
    assert record["updates"] == bench.SMOKE_UPDATES and record["inner_solves"] == 2 * (bench.SMOKE_UPDATES + 1)
    assert not record["compiled"] and record["iterations"] > 0 and 0 <= record["weight_error"] < 10
    assert {"n_intervals", "build_s", "solve_s", "wall_s", "iterations", "status", "compiled", "cached_build",
            "load_average", "target_s", "inner_solves", "weight_error"} <= set(record)
