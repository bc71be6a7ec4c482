"""Benchmark: predict_2d, the muscle-driven symmetric half gait cycle of the 2D model ->
``$GAITFLOW_BENCH_OUT/predict_2d.json`` (default results/benchmarks).

Records (fields of tests/benchmarks/engine.py):

- ``predict_2d``: the cold prediction from the muscle-driven tracking (predict_2d_chain) at 50 and
  100 intervals (targets 60 s and 180 s): ``solve_s`` the prediction's solves (the coarse-mesh
  continuation's included), ``build_s`` its builds, ``wall_s`` both; the tracking steps before it
  in ``chain_steps``;
- ``predict_2d_warm``: at 15 nodes (14 intervals, the adaptive-IOC size), the built problem
  re-solved warm from the cold solution after +1 % and +5 % speed changes (target 1 s).

``GAITFLOW_BENCH_SMOKE=1``: 5 intervals, cold and warm, no continuation (seconds once compiled).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from gaitflow.ocp.problems import predict_2d_chain

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data/opensim_moco_2d_walking"
TARGETS = {50: 60.0, 100: 180.0}
WARM_TARGET_S = 1.0


def _chain(n: int):
    return predict_2d_chain(DATA / "2D_gait.osim", DATA / "referenceCoordinates.sto", DATA / "referenceGRF.sto",
                            DATA / "referenceGRF.xml", n_intervals=n)


def cold_record(chain, n: int, target: float | None) -> dict:
    steps = [s for s in chain.steps if s["problem"].startswith("predict")]
    report = chain.predict_solution.report
    return {"problem": "predict_2d", "n_intervals": n, "transcription": "hermite-simpson",
            "build_s": sum(s["build_s"] for s in steps), "solve_s": sum(s["solve_s"] for s in steps),
            "wall_s": chain.timings["predict_s"], "cpu_s": sum(s["cpu_s"] for s in steps),
            "iterations": report.iterations, "iterations_all_steps": sum(s["iterations"] for s in steps),
            "status": report.status, "objective": report.objective,
            "compiled": all(s["compiled"] for s in steps), "cached_build": all(s["cached_build"] for s in steps),
            "load_average": steps[0]["load_average"], "target_s": target,
            "continuation": [s["n_intervals"] for s in steps[:-1]], "steps": steps,
            "chain_steps": [s for s in chain.steps if not s["problem"].startswith("predict")],
            "note": "cold from the muscle-driven tracking; solve_s includes the coarse-mesh continuation"}


def warm_records(chain, n: int) -> list[dict]:
    cold = chain.predict_solution
    out = []
    for factor in (1.01, 1.05):
        load = os.getloadavg()[0]
        warm = chain.predict.ocp.solve({"speed": chain.speed * factor}, warm_start=cold)
        r = warm.report
        out.append({"problem": "predict_2d_warm", "n_intervals": n, "transcription": "hermite-simpson",
                    "build_s": chain.predict.ocp.build_s, "solve_s": r.wall_time_s, "wall_s": r.wall_time_s,
                    "cpu_s": r.extra.get("cpu_time_s"), "iterations": r.iterations, "status": r.status,
                    "objective": r.objective, "compiled": chain.predict.ocp.compiled,
                    "cached_build": chain.predict.ocp.cached_build, "load_average": load,
                    "target_s": WARM_TARGET_S, "speed_factor": factor,
                    "note": "the built problem re-solved warm from the cold solution after a speed change"})
    return out


def test_predict_2d_benchmark() -> None:
    smoke = os.environ.get("GAITFLOW_BENCH_SMOKE") == "1"
    out = Path(os.environ.get("GAITFLOW_BENCH_OUT", ROOT / "results/benchmarks"))
    out.mkdir(parents=True, exist_ok=True)
    records: list[dict] = []

    def write() -> None:  # after every size: a stopped run keeps what it measured
        (out / "predict_2d.json").write_text(json.dumps(records, indent=1))

    if smoke:
        chain = _chain(5)
        records += [{**cold_record(chain, 5, None), "smoke": True},
                    *({**r, "smoke": True} for r in warm_records(chain, 5))]
    else:
        chain = _chain(14)
        records += warm_records(chain, 14)
        write()
        for n in (50, 100):
            records.append(cold_record(_chain(n), n, TARGETS[n]))
            write()
    write()
    print(json.dumps([{k: v for k, v in r.items() if k not in ("steps", "chain_steps")} for r in records], indent=1))
    assert all(r["status"] == "Solve_Succeeded" for r in records), [r["status"] for r in records]
