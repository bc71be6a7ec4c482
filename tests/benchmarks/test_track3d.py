"""Benchmark: track_3d, torque-driven tracking of the Rajagopal walk (31 DoF incl. arms, 12 contact
spheres, pelvis residuals bounded) -> results/benchmarks/track_3d.json.

Measured once (10 Hermite-Simpson intervals over 0.5 s from t = 0.5 s): build 101 s (expanded SX),
solve 135 s, 343 iterations, joint angles within 1.8 deg RMS, residuals at their bounds (5 N m,
10 N). The 30 s target of the engine issue is not met yet.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from gaitflow.io import ground_reactions, read_external_loads, read_storage
from gaitflow.model.osim import read_osim
from gaitflow.ocp.contact import read_smooth_contacts
from gaitflow.ocp.problems import build_track_3d, reference_on_mesh

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data/opensim_rajagopal_walk"
N, START, DURATION = 10, 0.5, 0.5


def test_track_3d_benchmark() -> None:
    geometry = DATA / "subject_walk_scaled_ContactGeometrySet.xml"
    forces = DATA / "subject_walk_scaled_ContactForceSet.xml"
    model = read_osim(DATA / "subject_walk_scaled.osim", extra_files=[geometry])
    contacts = read_smooth_contacts(DATA / "subject_walk_scaled.osim", extra_files=[geometry, forces])
    coords = read_storage(DATA / "coordinates.sto").data
    coords["mtp_angle_r"] = 0.0  # pins in the model, not tracked in coordinates.sto
    coords["mtp_angle_l"] = 0.0
    coords = coords[(coords["time"] >= START) & (coords["time"] <= START + DURATION)].reset_index(drop=True)
    coords["time"] -= START
    grf = ground_reactions(read_external_loads(DATA / "grf_walk.xml"), read_storage(DATA / "grf_walk.mot"))
    grf["time"] -= START
    final_time = float(coords["time"].iloc[-1])
    start = time.perf_counter()
    problem = build_track_3d(model, contacts, n_intervals=N, final_time=final_time)
    build_s = time.perf_counter() - start
    reference = reference_on_mesh(coords, grf, problem.coordinates, N, final_time)
    sol = problem.ocp.solve(problem.parameters(reference, {"w_q": 10.0, "w_grf": 1.0, "w_effort": 0.01}),
                            problem.guess(reference))
    rotational = [i for i, c in enumerate(problem.coordinates) if model.coordinates[c].motion_type == "rotational"]
    rms = np.sqrt(np.mean((sol.states["q"] - reference["q"]) ** 2, axis=1))
    record = {"problem": "track_3d torque-driven", "n_nodes": N + 1, "transcription": "hermite-simpson",
              "repetitions": 1, "median_s": sol.report.wall_time_s, "iterations": sol.report.iterations,
              "status": sol.report.status, "build_s": build_s,
              "max_angle_rms_deg": float(np.degrees(rms[rotational]).max()),
              "residual_max": np.abs(sol.controls["residual"]).max(axis=1).tolist()}
    out = ROOT / "results/benchmarks"
    out.mkdir(parents=True, exist_ok=True)
    (out / "track_3d.json").write_text(json.dumps([record], indent=1))
    print(record)
    assert sol.report.success
