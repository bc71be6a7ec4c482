"""The muscle_geometry benchmark (tests/benchmarks/test_muscle_geometry.py) in its smoke mode, so
that `make test` (which skips tests/benchmarks) keeps it working: a few frames, four muscles."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.benchmarks import test_muscle_geometry as bench


def test_muscle_geometry_benchmark_smoke(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GAITFLOW_BENCH_SMOKE", "1")
    monkeypatch.setenv("GAITFLOW_BENCH_OUT", str(tmp_path / "out"))
    bench.test_muscle_geometry_benchmark(tmp_path)
    [record] = json.loads((tmp_path / "out/muscle_geometry_smoke.json").read_text())
    assert record["problem"] == "muscle_geometry" and record["status"] == "ok" and record["smoke"]
    assert {"n_intervals", "build_s", "solve_s", "wall_s", "iterations", "compiled", "cached_build", "load_average",
            "target_s"} <= set(record)
