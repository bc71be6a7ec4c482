"""Benchmark: the tracking_formulations study (Febrer-Nafría et al. 2020) at the full preset's size:
formulations D1 (joint coordinates + ground reactions) and C1 (markers + ground reactions) over the
shipped Rajagopal walk's whole right gait cycle, 50 Hermite-Simpson intervals
-> results/benchmarks/tracking_formulations.json (a list of records).

As the study does it: one build per formulation (the study's settings of config/config.yaml with the
full preset's window and mesh, the solver's IPOPT options), then solves from the data guess at both
residual tolerances (``half``: half the initial residual RMS; ``full``: 0.1 N / 0.01 N m, the tolerance
of the paper's headline numbers). The trial's inputs (preprocessed trial, scaled model, IK, ID, pelvis
residuals) are made by the workflow's own stage functions into a temporary directory.

Record fields: problem (``formulation_D1`` / ``formulation_C1``), n_intervals, tolerance, guess,
build_s (the whole build: symbolic model, derivatives, compile or cached library), solve_s (IPOPT's
wall time), cpu_s, wall_s (build + solve, the first solve of a build only), iterations, status,
compiled, cached_build, load_average (1-minute load when the record's solve started; the machine is
shared), target_s (30 s D1, 60 s C1 per solve, engine issue). The targets are checked by `make bench`'s
table, not asserted here: a loaded machine must not fail the benchmark.

``GAITFLOW_BENCH_SMOKE=1``: a 0.1 s window and 3 trapezoidal intervals in CasADi's virtual machine
(no compile), so that `make test` runs it in seconds. ``GAITFLOW_BENCH_OUT``: the output directory
(default results/benchmarks).
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

from gaitflow.config import load_yaml, validate_config
from gaitflow.io import read_parquet
from gaitflow.model.osim import load_model
from gaitflow.studies.tracking_formulations import formulations as F
from gaitflow.studies.tracking_formulations.crutches import prepare_model
from tests.benchmarks.stage_inputs import rajagopal_walk_stages

ROOT = Path(__file__).resolve().parents[2]
STUDY = "tracking_formulations"
TARGET_S = {"D1": 30.0, "C1": 60.0}
FULL = {"window_s": None, "n_intervals": 50}  # config/full.yaml: the whole cycle, 50 intervals
SMOKE = {"window_s": 0.1, "n_intervals": 3, "scheme": "trapezoidal"}


def smoke() -> bool:
    return os.environ.get("GAITFLOW_BENCH_SMOKE", "").strip().lower() in ("1", "true", "yes", "on")


def study_inputs(directory: Path) -> tuple[dict[str, Any], dict[str, Any], Any, F.TrialReference]:
    """(study settings, solver settings, model, reference) of the shipped walk, through the stages."""
    config = validate_config(load_yaml(ROOT / "config/config.yaml"), ROOT / "workflow/schemas/config.schema.yaml")
    paths = rajagopal_walk_stages(directory, config)

    settings = {**config["studies"][STUDY], **(SMOKE if smoke() else FULL)}
    model = prepare_model(load_model(paths["model"]), settings, crutches=settings["crutches"]["enabled"],
                          orthoses=settings["orthoses"]["enabled"])
    trial, trial_meta = read_parquet(paths["trial"])
    events, _ = read_parquet(paths["events"])
    frames = {k: read_parquet(paths[k])[0] for k in ("ik", "id", "residuals")}
    reference = F.subject_reference(model, trial, trial_meta, events, frames["ik"], frames["id"], frames["residuals"],
                                    settings, source=str(paths["trial"]))
    return settings, config["solver"], model, reference


def benchmark_records() -> list[dict[str, Any]]:
    with tempfile.TemporaryDirectory() as tmp:
        settings, solver, model, reference = study_inputs(Path(tmp))
    tolerances = F.study_tolerances(model, reference, settings)
    records = []
    for formulation in ("D1", "C1"):
        load = os.getloadavg()[0]
        problem = F.build_from_settings(model, reference, formulation, settings, solver,
                                        compiled=False if smoke() else None)
        guess = F.study_guesses(problem, reference, settings)["data"]
        for k, tolerance in enumerate(("full", "half")):
            if k:
                load = os.getloadavg()[0]
            sol = problem.ocp.solve(problem.parameters(reference, tolerances[tolerance]), guess)
            rep = sol.report
            records.append({
                "problem": f"formulation_{formulation}", "n_intervals": int(settings["n_intervals"]),
                "scheme": settings["scheme"], "window_s": [float(reference.time[0]), float(reference.time[-1])],
                "tolerance": tolerance, "guess": "data", "build_s": problem.build_s, "solve_s": rep.wall_time_s,
                "cpu_s": rep.extra["cpu_time_s"], "wall_s": (problem.build_s if k == 0 else 0.0) + rep.wall_time_s,
                "iterations": rep.iterations, "status": rep.status, "success": rep.success,
                "compiled": problem.ocp.compiled, "cached_build": problem.ocp.cached_build, "load_average": load,
                "target_s": TARGET_S[formulation], "smoke": smoke(),
                "build_timings": dict(getattr(problem.ocp, "build_timings", {})),
            })
            print(json.dumps({k: v for k, v in records[-1].items() if k != "build_timings"}), flush=True)
    return records


def test_tracking_formulations_benchmark() -> None:
    records = benchmark_records()
    out = Path(os.environ.get("GAITFLOW_BENCH_OUT") or ROOT / "results/benchmarks")
    out.mkdir(parents=True, exist_ok=True)
    (out / "tracking_formulations.json").write_text(json.dumps(records, indent=1))
    assert {r["problem"] for r in records} == {"formulation_D1", "formulation_C1"}
    assert all(r["success"] for r in records), [(r["problem"], r["tolerance"], r["status"]) for r in records]
