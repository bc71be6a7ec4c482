"""The force-sharing benchmark at smoke size (5 frames), so that it cannot rot."""

from __future__ import annotations

import json

from tests.benchmarks import test_force_sharing_direct as bench

FIELDS = {"problem", "n_intervals", "build_s", "solve_s", "wall_s", "iterations", "status", "compiled",
          "cached_build", "load_average", "target_s"}


def test_benchmark_smoke(tmp_path, monkeypatch):
    monkeypatch.setenv("GAITFLOW_BENCH_SMOKE", "1")
    monkeypatch.setenv("GAITFLOW_BENCH_OUT", str(tmp_path))
    bench.test_direct_problem_speed()
    records = json.loads((tmp_path / "force_sharing_direct.json").read_text())
    assert len(records) == 4 and {r["method"] for r in records} == {"batched", "ipopt"}
    for r in records:
        assert FIELDS <= set(r) and r["problem"] == "force_sharing_direct" and r["n_frames"] == 5
        # the 50 ms target is the default (batched) method's; the IPOPT fallback has none
        assert r["target_s"] == (0.05 if r["method"] == "batched" else None) and r["status"] == "Solve_Succeeded"
