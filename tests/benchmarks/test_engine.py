"""Benchmark: the engine's reference problems -> results/benchmarks/engine.json (+ .md).

Records {problem, n_nodes, n_intervals, transcription, repetitions, median_s, solve_s, cpu_s,
iterations, status, build_s, compiled, cached_build, load_average} per case: cold solves from the
reference guess and warm re-solves from the previous solution (the IOC pattern: build once,
re-solve). ``build_s`` is the whole problem build (symbolic model, derivatives, compile or cached
library); ``load_average`` the 1-minute load when the case started (the machine is shared).
"""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path

from gaitflow.io import ground_reactions, read_external_loads, read_storage
from gaitflow.model.osim import read_osim
from gaitflow.ocp.contact import read_smooth_contacts
from gaitflow.ocp.problems import build_track_2d, reference_on_mesh

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data/opensim_moco_2d_walking"
REPETITIONS = 3


def test_engine_benchmark() -> None:
    model = read_osim(DATA / "2D_gait.osim")
    contacts = read_smooth_contacts(DATA / "2D_gait.osim")
    coords = read_storage(DATA / "referenceCoordinates.sto").data
    grf = ground_reactions(read_external_loads(DATA / "referenceGRF.xml"), read_storage(DATA / "referenceGRF.sto"))
    final_time = float(coords["time"].iloc[-1])
    weights = {"w_q": 10.0, "w_grf": 1.0, "w_effort": 0.1}
    records = []
    for scheme in ("hermite-simpson", "trapezoidal"):
        for n in (15, 25, 50):
            load = os.getloadavg()[0]
            start = time.perf_counter()
            problem = build_track_2d(model, contacts, n_intervals=n, scheme=scheme, final_time=final_time)
            build_s = time.perf_counter() - start
            reference = reference_on_mesh(coords, grf, problem.coordinates, n, final_time)
            params = problem.parameters(reference, weights)
            cold, warm = [], []
            for _ in range(REPETITIONS):
                c = problem.ocp.solve(params, problem.guess(reference))
                w = problem.ocp.solve(params, warm_start=c)
                cold.append(c)
                warm.append(w)
            for kind, sols in (("cold", cold), ("warm", warm)):
                records.append({
                    "problem": f"track_2d torque-driven ({kind})", "n_nodes": n + 1, "n_intervals": n,
                    "transcription": scheme, "repetitions": REPETITIONS,
                    "median_s": statistics.median(s.report.wall_time_s for s in sols),
                    "solve_s": statistics.median(s.report.wall_time_s for s in sols),
                    "cpu_s": statistics.median(s.report.extra["cpu_time_s"] for s in sols),
                    "iterations": sols[0].report.iterations, "status": sols[0].report.status,
                    "build_s": build_s, "compiled": problem.ocp.compiled, "cached_build": problem.ocp.cached_build,
                    "load_average": load,
                })
    out = ROOT / "results/benchmarks"
    out.mkdir(parents=True, exist_ok=True)
    (out / "engine.json").write_text(json.dumps(records, indent=1))
    lines = ["| problem | nodes | transcription | median s | cpu s | iterations | status | build s | compiled | cached "
             "| load |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['problem']} | {r['n_nodes']} | {r['transcription']} | {r['median_s']:.3f} | {r['cpu_s']:.3f} | "
              f"{r['iterations']} | {r['status']} | {r['build_s']:.1f} | {r['compiled']} | {r['cached_build']} | "
              f"{r['load_average']:.2f} |" for r in records]
    (out / "engine.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    assert all(r["status"] == "Solve_Succeeded" for r in records)
