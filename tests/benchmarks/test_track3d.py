"""Benchmark: track_3d, torque-driven tracking of the Rajagopal walk (31 DoF incl. arms, 12 contact
spheres, pelvis residuals bounded) over the whole right gait cycle (right heel strike to right heel
strike from the GRF events, 1.145 s), 50 Hermite-Simpson intervals -> results/benchmarks/track_3d.json.

The stage's inputs (trial.parquet, events.parquet, ik.parquet, id.parquet) are made first, in a
temporary directory, by the upstream stage functions the rules call (preprocess_trial,
scale_model, inverse_kinematics, inverse_dynamics); then the problem is built twice, cold (an empty
compiled-function cache in the temporary directory) and cached (its library from that cache), and
solved after each build from the first guess of ``run_track_3d`` (IK, pelvis height fitted to the
measured vertical GRF, ID torques and clipped ID pelvis residuals).

Records (a list, one per build): {problem: "track_3d", n_intervals, build_s, solve_s, wall_s (build +
solve), cpu_s (solve), iterations, status, compiled, cached_build, load_average (1-minute load at the
start of the record), target_s: 30, target_build_s: 60 cold / 5 cached, window, build_timings,
max_angle_rms_deg, residual_max, smoke}.

``GAITFLOW_BENCH_SMOKE=1``: 3 intervals over 0.1 s (window: time, from 0.3 s of the first 0.5 s of
the trial) in CasADi's virtual machine (no compile), cheap enough for ``make test``;
``GAITFLOW_BENCH_OUT`` overrides the output directory (default results/benchmarks; a smoke run there
writes track_3d_smoke.json).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest

from gaitflow.config import load_yaml, validate_config
from gaitflow.ocp.problems import build_track_3d
from gaitflow.studies.engine_reference.stages import track_3d_data
from tests.benchmarks.stage_inputs import rajagopal_walk_stages

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data/opensim_rajagopal_walk"
TARGET_S, TARGET_BUILD_S, TARGET_CACHED_BUILD_S = 30.0, 60.0, 5.0
SMOKE = {"n_intervals": 3, "window": "time", "start_s": 0.3, "duration_s": 0.1}


def _smoke() -> bool:
    return os.environ.get("GAITFLOW_BENCH_SMOKE", "") not in ("", "0")


def _stage_inputs(workdir: Path, config: dict, smoke: bool) -> dict[str, Path]:
    """trial, events, ik and id of the Rajagopal walk, as the upstream rules make them (smoke: the
    first 0.5 s)."""
    return rajagopal_walk_stages(workdir, config, end_s=0.5 if smoke else None)


def _record(data, settings: dict, smoke: bool) -> dict:
    """Build (timed) and solve track_3d once; the benchmark record."""
    n = int(settings["n_intervals"])
    reference = data.reference(list(data.model.independent), n)
    load = os.getloadavg()[0]
    start = time.perf_counter()
    problem = build_track_3d(data.model, data.contacts, n_intervals=n, final_time=data.final_time,
                             residual_force=float(settings["residual_force_n"]),
                             residual_moment=float(settings["residual_moment_nm"]),
                             compiled=False if smoke else None)
    build_s = time.perf_counter() - start
    sol = problem.ocp.solve(problem.parameters(reference, dict(settings["weights"])), problem.guess(reference))
    report = sol.report
    model = data.model
    rotational = [i for i, c in enumerate(problem.coordinates) if model.coordinates[c].motion_type == "rotational"]
    rms = np.sqrt(np.mean((sol.states["q"] - reference["q"]) ** 2, axis=1))
    cached = problem.ocp.cached_build
    return {"problem": "track_3d", "n_intervals": n, "build_s": build_s, "solve_s": report.wall_time_s,
            "wall_s": time.perf_counter() - start, "cpu_s": report.extra["cpu_time_s"],
            "iterations": report.iterations, "status": report.status, "success": report.success,
            "compiled": problem.ocp.compiled, "cached_build": cached, "load_average": load, "target_s": TARGET_S,
            "target_build_s": TARGET_CACHED_BUILD_S if cached else TARGET_BUILD_S,
            "window": {"kind": settings["window"], "start_s": data.start_s, "duration_s": data.final_time},
            "build_timings": problem.ocp.build_timings, "max_angle_rms_deg": float(np.degrees(rms[rotational]).max()),
            "residual_max": np.abs(sol.controls["residual"]).max(axis=1).tolist(),
            "max_constraint_violation": report.max_constraint_violation, "smoke": smoke}


def test_track_3d_benchmark(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    smoke = _smoke()
    config = validate_config(load_yaml(ROOT / "config/config.yaml"), ROOT / "workflow/schemas/config.schema.yaml")
    # the full preset's size (config/full.yaml over config/config.yaml)
    full = (load_yaml(ROOT / "config/full.yaml").get("engine_reference") or {}).get("track_3d") or {}
    settings = {**config["engine_reference"]["track_3d"], **full}
    if smoke:
        settings.update(SMOKE)
    files = _stage_inputs(tmp_path, config, smoke)
    data = track_3d_data(DATA / "subject_walk_scaled.osim", [DATA / "subject_walk_scaled_ContactGeometrySet.xml",
                                                              DATA / "subject_walk_scaled_ContactForceSet.xml"],
                         files["ik"], files["id"], files["trial"], files["events"],
                         settings)
    monkeypatch.setenv("GAITFLOW_CACHE_DIR", str(tmp_path / "casadi"))  # cold: an empty cache
    records = [_record(data, settings, smoke)]
    if not smoke:
        records.append(_record(data, settings, smoke))  # cached: the library the first build compiled
    out = Path(os.environ.get("GAITFLOW_BENCH_OUT", ROOT / "results/benchmarks"))
    out.mkdir(parents=True, exist_ok=True)
    name = "track_3d_smoke.json" if smoke and "GAITFLOW_BENCH_OUT" not in os.environ else "track_3d.json"
    (out / name).write_text(json.dumps(records, indent=1))
    for record in records:
        print({k: v for k, v in record.items() if k != "build_timings"})
    assert all(r["success"] for r in records)
    if not smoke:
        assert records[0]["compiled"] and not records[0]["cached_build"] and records[1]["cached_build"]
