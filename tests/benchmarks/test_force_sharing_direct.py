"""Benchmark: the vectorised direct force-sharing problem on 100 frames of 35 muscles (the issue's
size) -> results/benchmarks/force_sharing_direct.csv: build time, cold and warm solve times and
IPOPT iterations for the stance and swing synthetic weights, and one KKT sensitivity."""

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
    start = time.perf_counter()
    solver = DirectSolver(d, terms, {"tol": 1e-8})
    build = time.perf_counter() - start
    rows = []
    for phase, weights in WEIGHTS.items():
        w = weight_vector(weights)
        cold = solver.solve(w)
        w2 = w.copy()
        w2[w2 > 0] *= np.linspace(0.9, 1.1, int((w2 > 0).sum()))
        warm = solver.solve(w2, warm=cold)
        start = time.perf_counter()
        solver.sensitivity(w, cold)
        sens = time.perf_counter() - start
        torque = np.einsum("tjm,tm->tj", d.moment_arms, cold.forces)
        rows.append({"weights": phase, "frames": d.n_frames, "muscles": d.n_muscles, "build_s": round(build, 3),
                     "cold_s": round(cold.wall_time_s, 3), "cold_iterations": cold.iterations,
                     "warm_s": round(warm.wall_time_s, 3), "warm_iterations": warm.iterations,
                     "sensitivity_s": round(sens, 3),
                     "torque_error_nm": float(np.abs(torque - d.torques).max()), "status": cold.status})
    table = pd.DataFrame(rows)
    out = ROOT / "results/benchmarks"
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "force_sharing_direct.csv", index=False)
    print(table.to_string(index=False))
    assert (table["status"] == "Solve_Succeeded").all() and (table["torque_error_nm"] < 1e-6).all()
