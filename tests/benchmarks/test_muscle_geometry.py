"""Benchmark: the muscle_geometry stage on the Rajagopal walk at the quick preset's size
-> results/benchmarks/muscle_geometry.json (a list with one record).

The stage's inputs (model.json, muscles.json, ik.parquet) are made first, in a temporary
directory, by the upstream stage functions the rules call (preprocess_trial, scale_model,
inverse_kinematics); only ``run_muscle_geometry`` is timed, called as the rule's script calls it,
with the ``muscles`` settings of config/config.yaml (frames every ``frame_step``, random surrogate
samples, polynomial order).

Record: {problem: "muscle_geometry", n_intervals: null, build_s: 0, solve_s, wall_s, cpu_s,
iterations: null, status, compiled: false, cached_build: false, load_average (1-minute load at the
start), target_s: 20, frames, muscles, smoke}.

``GAITFLOW_BENCH_SMOKE=1``: a smoke run cheap enough for ``make test`` -- the first 0.3 s of the
trial, every 6th frame, 8 surrogate samples, order 3, four muscles (one over two wrap cylinders,
one over one, two without wrapping); written to muscle_geometry_smoke.json instead.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np

from gaitflow.config import load_yaml, validate_config
from gaitflow.muscles.stages import run_muscle_geometry, write_muscle_geometry
from gaitflow.muscles.store import load_muscles, save_muscles
from tests.benchmarks.stage_inputs import rajagopal_walk_stages

ROOT = Path(__file__).resolve().parents[2]
TARGET_S = 20.0
SMOKE_MUSCLES = ["gaslat_r", "addlong_r", "recfem_r", "soleus_r"]


def _smoke() -> bool:
    return os.environ.get("GAITFLOW_BENCH_SMOKE", "") not in ("", "0")


def _stage_inputs(workdir: Path, config: dict, smoke: bool) -> dict[str, Path]:
    """model.json, muscles.json, ik.parquet of the Rajagopal walk, as the upstream rules make them
    (smoke: the first 0.3 s and four muscles)."""
    files = rajagopal_walk_stages(workdir, config, end_s=0.3 if smoke else None, inverse_dynamics=False)
    if smoke:
        paths, wraps = load_muscles(files["muscles"])
        save_muscles(files["muscles"], {m: paths[m] for m in SMOKE_MUSCLES}, wraps)
    return files


def test_muscle_geometry_benchmark(tmp_path: Path) -> None:
    smoke = _smoke()
    config = validate_config(load_yaml(ROOT / "config/config.yaml"), ROOT / "workflow/schemas/config.schema.yaml")
    settings = dict(config["muscles"])
    if smoke:
        settings.update(frame_step=6, samples=8, polynomial_order=3)
    files = _stage_inputs(tmp_path, config, smoke)

    load = os.getloadavg()[0]
    wall0, cpu0 = time.perf_counter(), time.process_time()
    status = "ok"
    try:
        result = run_muscle_geometry(files["model"], files["muscles"], files["ik"], settings)
    except Exception as exc:  # recorded in the benchmark file; the assert below fails the test
        status, result = f"failed: {type(exc).__name__}: {exc}", None
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    if result is not None:
        write_muscle_geometry(result, tmp_path / "geometry.parquet", tmp_path / "surrogates.json",
                              tmp_path / "surrogate_fit.parquet")
        values = result.geometry.drop(columns="time").to_numpy()
        if not np.isfinite(values).all():
            status = "failed: non-finite lengths or moment arms"
    record = {
        "problem": "muscle_geometry", "n_intervals": None, "build_s": 0.0, "solve_s": round(wall, 3),
        "wall_s": round(wall, 3), "cpu_s": round(cpu, 3), "iterations": None, "status": status,
        "compiled": False, "cached_build": False, "load_average": round(load, 2), "target_s": TARGET_S,
        "frames": None if result is None else len(result.geometry),
        "muscles": None if result is None else len(result.polynomials),
        "settings": settings, "smoke": smoke,
    }
    out = Path(os.environ.get("GAITFLOW_BENCH_OUT", ROOT / "results/benchmarks"))
    out.mkdir(parents=True, exist_ok=True)
    (out / ("muscle_geometry_smoke.json" if smoke else "muscle_geometry.json")).write_text(
        json.dumps([record], indent=1))
    print(json.dumps(record))
    assert status == "ok", status
    assert record["muscles"] == (len(SMOKE_MUSCLES) if smoke else 80)
    assert math.isfinite(wall) and wall > 0
