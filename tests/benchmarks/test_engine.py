"""Benchmark: the engine's torque-driven 2D tracking (track_2d) -> results/benchmarks/track_2d.json.

Records {problem ("track_2d" cold from the reference guess, "track_2d_warm" re-solved from the
previous solution: the IOC pattern, build once, re-solve), n_intervals, scheme, repetitions,
build_s, solve_s (median wall), cpu_s (median CPU), wall_s (build + every solve), iterations,
status, compiled, cached_build, load_average, target_s, target_build_s} per mesh and scheme.
``build_s`` is the whole problem build (symbolic model, derivatives, compile or cached library);
``load_average`` the 1-minute load when the case started. The issue's targets apply to the cold
Hermite-Simpson solve at 50 intervals (< 3 s solve, < 5 s build).

``GAITFLOW_BENCH_SMOKE=1``: 4 intervals, one repetition, CasADi's virtual machine (no compile);
``GAITFLOW_BENCH_OUT``: output directory.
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
SMOKE = os.environ.get("GAITFLOW_BENCH_SMOKE") == "1"
REPETITIONS = 1 if SMOKE else 3
MESHES = (4,) if SMOKE else (15, 25, 50)
SCHEMES = ("hermite-simpson",) if SMOKE else ("hermite-simpson", "trapezoidal")
if SMOKE:  # the virtual machine: no compile in the smoke run
    os.environ.setdefault("GAITFLOW_COMPILE", "0")


def test_engine_benchmark() -> None:
    model = read_osim(DATA / "2D_gait.osim")
    contacts = read_smooth_contacts(DATA / "2D_gait.osim")
    coords = read_storage(DATA / "referenceCoordinates.sto").data
    grf = ground_reactions(read_external_loads(DATA / "referenceGRF.xml"), read_storage(DATA / "referenceGRF.sto"))
    final_time = float(coords["time"].iloc[-1])
    weights = {"w_q": 10.0, "w_grf": 1.0, "w_effort": 0.1}
    records = []
    for scheme in SCHEMES:
        for n in MESHES:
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
            wall = time.perf_counter() - start
            target = scheme == "hermite-simpson" and n == 50
            for kind, sols in (("track_2d", cold), ("track_2d_warm", warm)):
                records.append({
                    "problem": kind, "n_intervals": n, "scheme": scheme, "repetitions": REPETITIONS,
                    "build_s": build_s, "solve_s": statistics.median(s.report.wall_time_s for s in sols),
                    "cpu_s": statistics.median(s.report.extra["cpu_time_s"] for s in sols), "wall_s": wall,
                    "iterations": sols[0].report.iterations, "status": sols[0].report.status,
                    "compiled": problem.ocp.compiled, "cached_build": problem.ocp.cached_build,
                    "load_average": load,
                    "target_s": 3.0 if target and kind == "track_2d" else None,
                    "target_build_s": 5.0 if target and kind == "track_2d" else None,
                })
    out = Path(os.environ.get("GAITFLOW_BENCH_OUT", ROOT / "results/benchmarks"))
    out.mkdir(parents=True, exist_ok=True)
    (out / "track_2d.json").write_text(json.dumps(records, indent=1))
    print(json.dumps(records, indent=1))
    assert all(r["status"] == "Solve_Succeeded" for r in records)
