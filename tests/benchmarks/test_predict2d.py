"""Benchmark: predict_2d (muscle-driven symmetric half cycle) at 15, 50 and 100 nodes ->
results/benchmarks/predict_2d.json: cold solve from the muscle-driven tracking, and warm re-solves
after +1 % and +5 % speed changes (the re-solve pattern of the adaptive-reference IOC)."""

from __future__ import annotations

import json
from pathlib import Path

from gaitflow.ocp.problems import predict_2d_chain

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data/opensim_moco_2d_walking"


def test_predict_2d_benchmark() -> None:
    records = []
    for n in (14, 49, 99):
        chain = predict_2d_chain(DATA / "2D_gait.osim", DATA / "referenceCoordinates.sto", DATA / "referenceGRF.sto",
                                 DATA / "referenceGRF.xml", n_intervals=n)
        cold = chain.predict_solution
        records.append({"problem": "predict_2d muscle-driven (cold, from tracking)", "n_nodes": n + 1,
                        "transcription": "hermite-simpson", "repetitions": 1, "median_s": cold.report.wall_time_s,
                        "iterations": cold.report.iterations, "status": cold.report.status, **chain.timings})
        for factor in (1.01, 1.05):
            warm = chain.predict.ocp.solve({"speed": chain.speed * factor}, warm_start=cold)
            records.append({"problem": f"predict_2d muscle-driven (warm, speed x{factor})", "n_nodes": n + 1,
                            "transcription": "hermite-simpson", "repetitions": 1, "median_s": warm.report.wall_time_s,
                            "iterations": warm.report.iterations, "status": warm.report.status})
        out = ROOT / "results/benchmarks"
        out.mkdir(parents=True, exist_ok=True)
        (out / "predict_2d.json").write_text(json.dumps(records, indent=1))
    print(json.dumps(records, indent=1))
    assert records[0]["status"] == "Solve_Succeeded"
