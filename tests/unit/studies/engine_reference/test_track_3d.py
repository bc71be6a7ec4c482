"""track_3d: the window by gait events, and the benchmark (tests/benchmarks/test_track3d.py) in its
smoke mode so that `make test` (which skips tests/benchmarks) keeps it working."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from gaitflow.errors import DataError
from gaitflow.studies.engine_reference.stages import track_3d_window
from tests.benchmarks import test_track3d as bench

# the Rajagopal walk's events (results/preprocess/tracking_formulations/rajagopal_walk/events.parquet)
EVENTS = pd.DataFrame({"time": [0.2669, 0.8360, 1.0150, 1.4114, 1.5830, 2.1580],
                       "side": ["r", "l", "r", "r", "l", "r"],
                       "event": ["heel_strike", "heel_strike", "toe_off", "heel_strike", "toe_off", "toe_off"]})


def test_window_is_the_first_right_cycle_by_default() -> None:
    assert track_3d_window(EVENTS, {}) == pytest.approx((0.2669, 1.4114 - 0.2669))
    assert track_3d_window(EVENTS, {"window": "time", "start_s": 0.5, "duration_s": 0.4}) == (0.5, 0.4)


def test_a_side_without_a_complete_cycle_is_a_clear_error() -> None:
    with pytest.raises(DataError, match="1 l heel strike.*a complete cycle needs two"):
        track_3d_window(EVENTS, {"window": "left_cycle"})


def test_track_3d_benchmark_smoke(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GAITFLOW_BENCH_SMOKE", "1")
    monkeypatch.setenv("GAITFLOW_BENCH_OUT", str(tmp_path / "out"))
    bench.test_track_3d_benchmark(tmp_path, monkeypatch)
    [record] = json.loads((tmp_path / "out/track_3d.json").read_text())
    assert record["problem"] == "track_3d" and record["smoke"] and record["n_intervals"] == 3
    assert record["status"] == "Solve_Succeeded" and not record["compiled"]
    assert {"n_intervals", "build_s", "solve_s", "wall_s", "iterations", "compiled", "cached_build", "load_average",
            "target_s"} <= set(record)
