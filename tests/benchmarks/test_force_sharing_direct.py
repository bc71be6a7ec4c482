"""Benchmark: the vectorised direct force-sharing problem on 100 frames of 35 muscles (the issue's
size) -> results/benchmarks/force_sharing_direct.csv: build time, cold and warm solve times and
IPOPT iterations for the stance and swing synthetic weights, and one KKT sensitivity (wall times,
and process CPU times in the *_cpu_s columns: the machine may be shared).

Measured the same hour (2 cores loaded ~4x by other jobs, so wall ~ 2x CPU), wall / CPU:

- before (nlpsol expanding the mapped NLP into one SX graph of all frames and differentiating it
  whole; every max-term epigraph row in every solve): build 26.2 s / 12.6 s; stance cold 9.2 s /
  4.4 s (27 IPOPT iterations), warm 3.6 s / 1.7 s (12); swing cold 6.5 s / 3.2 s (23), warm
  3.6 s / 1.8 s (14).
- after (per-frame derivative functions mapped over the frames, block-diagonal Jacobian and
  Hessian given to IPOPT; epigraph rows of zero-weight max terms left out): build 0.64 s /
  0.34 s, plus 0.8 s wall for the NLP of each new set of weighted max terms (nlp_build_s, in the
  first solve's CPU time); stance cold 2.4 s / 1.5 s (20), warm 1.3 s / 0.64 s (11); swing (one
  max term weighted, w12) cold 5.8 s / 3.3 s (24), warm 3.3 s / 1.7 s (13).

The KKT system was block-diagonal per frame before and after (Hessian 359, Jacobian 674
non-zeros per frame). What remains is IPOPT's own linear algebra (MUMPS): ~1.4 ms CPU per frame
and iteration with the 3 x 35 max-term epigraph rows, ~0.35 ms without them; casadi's function
evaluations are ~0.3-0.5 s CPU of a solve. ``mu_strategy: monotone`` halves a solve again but at
the same ``tol`` stops ~0.1 N from the adaptive solution (final barrier parameter ~tol/10)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pandas as pd

from gaitflow.studies.force_sharing.objectives import candidate_objectives, normalised, objective_scales
from gaitflow.studies.force_sharing.direct import DirectSolver
from gaitflow.studies.force_sharing.synthetic import weight_vector
from tests.unit.studies.force_sharing._data import random_frames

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
                     "warm_cpu_s": round(warm_cpu, 3), "nlp_build_s": round(cold.solver.extra["nlp_build_s"], 3)})
    table = pd.DataFrame(rows)
    out = ROOT / "results/benchmarks"
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "force_sharing_direct.csv", index=False)
    print(table.to_string(index=False))
    assert (table["status"] == "Solve_Succeeded").all() and (table["torque_error_nm"] < 1e-6).all()
