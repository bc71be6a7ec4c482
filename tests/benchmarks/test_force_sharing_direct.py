"""Benchmark: the vectorised direct force-sharing problem on 100 frames of 35 muscles (the issue's
size) -> results/benchmarks/force_sharing_direct.csv: build time, cold and warm solve times and
IPOPT iterations for the stance and swing synthetic weights, and one KKT sensitivity (wall times,
and process CPU times in the *_cpu_s columns: the machine may be shared).

Measured (2 cores loaded ~4x by other jobs, so wall ~ 2x CPU; stance weights):
before the fix (one expanded SX graph of all frames, differentiated whole by nlpsol): build
19.8 s wall / 9.7 s CPU, cold solve 7.1 s / 3.4 s CPU (27 iterations), warm 3.1 s / 1.5 s CPU
(12 iterations). After (per-frame derivative functions mapped over the frames, block-diagonal
Jacobian and Hessian handed to IPOPT): build BUILD_AFTER, cold COLD_AFTER, warm WARM_AFTER. The
KKT system was block-diagonal per frame before and after (Hessian 359, Jacobian 674 non-zeros
per frame); what remains of a solve is IPOPT's own work (MUMPS on a 4700-variable, 11800-row
problem: ~60-110 ms CPU per iteration here), not the casadi functions (~0.5 s CPU per solve)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from gaitflow.ioc.objectives import candidate_objectives, normalised, objective_scales
from gaitflow.ioc.sharing import DirectSolver
from gaitflow.ioc.synthetic import weight_vector
from tests.unit._force_sharing_data import random_frames

ROOT = Path(__file__).resolve().parents[2]
WEIGHTS = {"stance": {"w5": 0.22, "w6": 0.18, "w10": 0.05, "w13": 0.33, "w14": 0.22},
           "swing": {"w7": 0.61, "w12": 0.25, "w13": 0.15}}


def test_direct_problem_speed() -> None:
    d = random_frames(n_t=100, n_j=4, n_m=35, seed=0)
    terms = normalised(candidate_objectives(d), objective_scales(d, candidate_objectives(d)))
    start, cpu = time.perf_counter(), time.process_time()
    solver = DirectSolver(d, terms, {"tol": 1e-8})
    build, build_cpu = time.perf_counter() - start, time.process_time() - cpu
    rows = []
    for phase, weights in WEIGHTS.items():
        w = weight_vector(weights)
        cpu = time.process_time()
        cold = solver.solve(w)
        cold_cpu = time.process_time() - cpu
        w2 = w.copy()
        w2[w2 > 0] *= np.linspace(0.9, 1.1, int((w2 > 0).sum()))
        cpu = time.process_time()
        warm = solver.solve(w2, warm=cold)
        warm_cpu = time.process_time() - cpu
        start = time.perf_counter()
        solver.sensitivity(w, cold)
        sens = time.perf_counter() - start
        torque = np.einsum("tjm,tm->tj", d.moment_arms, cold.forces)
        rows.append({"weights": phase, "frames": d.n_frames, "muscles": d.n_muscles, "build_s": round(build, 3),
                     "cold_s": round(cold.wall_time_s, 3), "cold_iterations": cold.iterations,
                     "warm_s": round(warm.wall_time_s, 3), "warm_iterations": warm.iterations,
                     "sensitivity_s": round(sens, 3),
                     "torque_error_nm": float(np.abs(torque - d.torques).max()), "status": cold.status,
                     "build_cpu_s": round(build_cpu, 3), "cold_cpu_s": round(cold_cpu, 3),
                     "warm_cpu_s": round(warm_cpu, 3), "nlp_build_s": round(cold.report["nlp_build_s"], 3)})
    table = pd.DataFrame(rows)
    out = ROOT / "results/benchmarks"
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "force_sharing_direct.csv", index=False)
    print(table.to_string(index=False))
    assert (table["status"] == "Solve_Succeeded").all() and (table["torque_error_nm"] < 1e-6).all()
