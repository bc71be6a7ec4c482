"""Benchmark: the direct force-sharing problem on 100 frames of 35 muscles (issue 13's size), by
the batched per-frame interior-point method (``DirectSolver`` default) and by the all-frames
IPOPT NLP (``method="ipopt"``), for the stance and swing synthetic weights ->
``results/benchmarks/force_sharing_direct.json``: a list of records with the fields of the
engine benchmark (the lead merges them into ``engine.json``) and a CSV beside it.

Record fields: ``problem`` "force_sharing_direct"; ``n_intervals`` None (the problem has frames,
``n_frames``/``n_muscles``); ``build_s`` (wall, solver construction); ``solve_s`` the *warm*
re-solve's process CPU time (issue 13's row and target are CPU times: the machine is shared),
``solve_wall_s`` its wall time; ``wall_s`` the wall time of the whole record (build, cold, warm);
``iterations`` of the warm solve (the batched method: its largest per-frame count);
``status``; ``compiled``/``cached_build`` false (no generated code); ``load_average`` (1-minute,
at the start of the record); ``target_s`` 0.05. Also cold times, the KKT sensitivity's time,
fallback frames, and the largest force difference between the two methods (N).

``GAITFLOW_BENCH_SMOKE=1``: 5 frames, written under ``GAITFLOW_BENCH_OUT`` if set (the unit
test ``tests/unit/studies/force_sharing/test_benchmark_smoke.py`` runs it so it cannot rot).

Measured (2 cores shared with other jobs, 1-minute load ~4.5; wall / CPU; iterations):

- before (one IPOPT NLP over all frames, load 4.8): build 0.18 s / 0.08 s; stance cold 0.46 s /
  0.41 s (20), warm 0.31 s / 0.18 s (11); swing cold 1.17 s / 0.88 s (24), warm 0.62 s / 0.42 s (13).
- after (batched per-frame interior point, load 4.45): build 0.12 s / 0.08 s; stance cold
  0.10 s / 0.060 s (12), warm 0.043 s / 0.029 s (7, mean 4.5 per frame); swing cold 0.092 s /
  0.061 s (14), warm 0.063 s / 0.038 s (10, mean 6.5). IPOPT in the same run: warm 0.27 s /
  0.18 s and 0.75 s / 0.50 s. No frame fell back to IPOPT.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gaitflow.studies.force_sharing.direct import DirectSolver
from gaitflow.studies.force_sharing.objectives import candidate_objectives, normalised, objective_scales
from gaitflow.studies.force_sharing.synthetic import weight_vector
from tests.unit.studies.force_sharing._data import random_frames

ROOT = Path(__file__).resolve().parents[2]
WEIGHTS = {"stance": {"w5": 0.22, "w6": 0.18, "w10": 0.05, "w13": 0.33, "w14": 0.22},
           "swing": {"w7": 0.61, "w12": 0.25, "w13": 0.15}}
TARGET_S = 0.05
IPOPT = {"tol": 1e-8}


def run(n_frames: int = 100, n_muscles: int = 35, out_dir: Path | None = None) -> list[dict[str, Any]]:
    """The records (one per method and weights) and the files in ``out_dir``."""
    d = random_frames(n_t=n_frames, n_j=4, n_m=n_muscles, seed=0)
    terms = normalised(candidate_objectives(d), objective_scales(d, candidate_objectives(d)))
    records: list[dict[str, Any]] = []
    forces: dict[tuple[str, str], np.ndarray] = {}
    for method in ("batched", "ipopt"):
        load = os.getloadavg()[0]
        start, cpu = time.perf_counter(), time.process_time()
        solver = DirectSolver(d, terms, IPOPT, method=method)
        build, build_cpu = time.perf_counter() - start, time.process_time() - cpu
        first = True
        for phase, weights in WEIGHTS.items():
            rec_start = time.perf_counter()
            if not first:
                load = os.getloadavg()[0]
            w = weight_vector(weights)
            cpu, wall = time.process_time(), time.perf_counter()
            cold = solver.solve(w)
            cold_cpu, cold_wall = time.process_time() - cpu, time.perf_counter() - wall
            w2 = w.copy()
            w2[w2 > 0] *= np.linspace(0.9, 1.1, int((w2 > 0).sum()))
            cpu, wall = time.process_time(), time.perf_counter()
            warm = solver.solve(w2, warm=cold)
            warm_cpu, warm_wall = time.process_time() - cpu, time.perf_counter() - wall
            start = time.perf_counter()
            solver.sensitivity(w, cold)
            sens = time.perf_counter() - start
            forces[(method, phase)] = warm.forces
            torque = np.einsum("tjm,tm->tj", d.moment_arms, warm.forces)
            records.append({
                "problem": "force_sharing_direct", "method": method, "weights": phase, "n_intervals": None,
                "n_frames": d.n_frames, "n_muscles": d.n_muscles,
                "build_s": round(build, 4) if first else 0.0, "build_cpu_s": round(build_cpu, 4) if first else 0.0,
                "nlp_build_s": round(float(cold.solver.extra.get("nlp_build_s", 0.0)), 4),
                "solve_s": round(warm_cpu, 4), "solve_wall_s": round(warm_wall, 4),
                "wall_s": round((build if first else 0.0) + time.perf_counter() - rec_start, 4),
                "iterations": int(warm.iterations), "status": warm.status, "success": bool(warm.success),
                "cold_s": round(cold_cpu, 4), "cold_wall_s": round(cold_wall, 4),
                "cold_iterations": int(cold.iterations),
                "fallback_frames": int(sum(s.solver.extra.get("fallback_frames", 0) for s in (cold, warm))),
                "sensitivity_s": round(sens, 4), "torque_error_nm": float(np.abs(torque - d.torques).max()),
                "compiled": False, "cached_build": False, "load_average": round(load, 2),
                # the target is the default method's; IPOPT on the all-frames NLP is the fallback
                "target_s": TARGET_S if method == "batched" else None})
            first = False
    for rec in records:
        other = "ipopt" if rec["method"] == "batched" else "batched"
        rec["max_force_difference_n"] = float(np.abs(forces[(rec["method"], rec["weights"])]
                                                     - forces[(other, rec["weights"])]).max())
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "force_sharing_direct.json").write_text(json.dumps(records, indent=1) + "\n")
        pd.DataFrame(records).to_csv(out_dir / "force_sharing_direct.csv", index=False)
    return records


def test_direct_problem_speed() -> None:
    smoke = os.environ.get("GAITFLOW_BENCH_SMOKE", "") not in ("", "0")
    out = Path(os.environ.get("GAITFLOW_BENCH_OUT", ROOT / "results/benchmarks"))
    records = run(n_frames=5 if smoke else 100, out_dir=out)
    table = pd.DataFrame(records).drop(columns=["problem", "n_intervals", "compiled", "cached_build"])
    print(table.to_string(index=False))
    assert all(r["success"] and r["status"] == "Solve_Succeeded" for r in records)
    assert all(r["torque_error_nm"] < 1e-6 for r in records)
    # the two methods' solutions agree to what IPOPT's tolerance (1e-8 here) leaves of the forces
    assert all(r["max_force_difference_n"] < 0.5 for r in records)
