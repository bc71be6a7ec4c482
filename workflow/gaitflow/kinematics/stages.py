"""Stage functions behind the rules inverse_kinematics and inverse_dynamics.

Each takes file paths and settings (what the rule's params carry), computes, and returns
:class:`gaitflow.stages.StageOutput` (table, units, metadata stamped by
:func:`gaitflow.stages.stage_metadata`); writing is the caller's (atomic) job.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gaitflow.errors import DataError
from gaitflow.io import read_parquet
from gaitflow.kinematics.id import inverse_dynamics
from gaitflow.kinematics.ik import IKTasks, inverse_kinematics, read_ik_tasks
from gaitflow.model.osim import load_model
from gaitflow.stages import StageOutput, stage_metadata
from gaitflow.units import coordinate_units, generalized_force_units

__all__ = ["run_inverse_dynamics", "run_inverse_kinematics"]


def run_inverse_kinematics(
    trial_path: str | Path, model_path: str | Path, settings: Mapping[str, Any], tasks_file: str | Path | None = None
) -> StageOutput:
    """IK of a preprocessed trial: from its markers, or, for a trial without markers, the
    coordinates of an earlier IK carried in trial.parquet (recorded as such in the metadata)."""
    trial, trial_meta = read_parquet(trial_path)
    model = load_model(model_path)
    marker_names = sorted({c[: -len(".x")] for c in trial.columns if c.endswith(".x") and not c.startswith("grf_")})
    on_model = [m for m in marker_names if m in model.markers]
    start = time.perf_counter()
    units = {"time": "s", **coordinate_units(model)}
    meta = stage_metadata("inverse_kinematics", {"kinematics": {"ik": dict(settings)}},
                          subject=trial_meta.get("subject"), study=trial_meta.get("study"), model=str(model_path))
    if on_model:
        tasks = read_ik_tasks(tasks_file, model) if tasks_file else IKTasks()
        markers = {m: trial[[f"{m}.x", f"{m}.y", f"{m}.z"]].to_numpy() for m in on_model}
        result = inverse_kinematics(model, trial["time"].to_numpy(), markers, tasks,
                                    tolerance=float(settings["tolerance"]),
                                    max_iterations=int(settings["max_iterations"]))
        table = result.coordinates.copy()
        table["marker_error_rms"] = result.marker_rms
        table["marker_error_max"] = result.marker_max
        units.update({"marker_error_rms": "m", "marker_error_max": "m"})
        meta.update({
            "source": "markers",
            "markers_used": result.markers_used,
            "tasks_file": None if tasks_file is None else str(tasks_file),
            "solver": {"method": "scipy least_squares trf, Pinocchio Jacobians",
                       "frames_not_converged": int((~result.converged).sum()),
                       "wall_time_s": time.perf_counter() - start,
                       "marker_error_rms_mean_m": float(result.marker_rms.mean()),
                       "marker_error_max_m": float(result.marker_max.max())},
        })
        if not result.converged.all():
            meta["solver"]["status"] = "some frames stopped at max_iterations"
        else:
            meta["solver"]["status"] = "converged"
    else:
        missing = [n for n in model.independent if n not in trial.columns]
        if missing:
            raise DataError(
                f"trial has no markers of the model and no coordinates for {missing}: nothing to run IK on",
                path=trial_path,
            )
        table = trial[["time", *model.independent]].copy()
        meta.update({"source": "coordinates_file (IK supplied with the trial)"})
    return StageOutput(table, units, meta)


def run_inverse_dynamics(
    ik_path: str | Path, trial_path: str | Path, model_path: str | Path, settings: Mapping[str, Any]
) -> tuple[StageOutput, StageOutput]:
    """ID from ik.parquet and the trial's ground reactions -> (id table, pelvis residuals)."""
    coords, ik_meta = read_parquet(ik_path)
    trial, trial_meta = read_parquet(trial_path)
    model = load_model(model_path)
    loads = trial[["time", *[c for c in trial.columns if c.startswith("grf_")]]]
    bodies = trial_meta.get("applied_to_body") or {}
    start = time.perf_counter()
    result = inverse_dynamics(model, coords, loads if loads.shape[1] > 1 else None, bodies,
                              lowpass_hz=settings["lowpass_hz"], order=int(settings["order"]))
    units = generalized_force_units(list(result.forces.columns))
    meta = stage_metadata(
        "inverse_dynamics", {"kinematics": {"id": dict(settings)}}, subject=trial_meta.get("subject"),
        study=trial_meta.get("study"), model=str(model_path), wall_time_s=time.perf_counter() - start,
        external_loads=bodies,
        coupled_coordinates={c.name: c.coupled_to for c in model.coordinates.values() if c.role == "dependent"})
    residual_meta = dict(meta)
    res = result.residuals
    residual_meta["residual_rms"] = {c: float(np.sqrt(np.mean(res[c] ** 2))) for c in res.columns if c != "time"}
    residual_meta["residual_max"] = {c: float(np.abs(res[c]).max()) for c in res.columns if c != "time"}
    return (StageOutput(result.forces, units, meta),
            StageOutput(res, {c: units[c] for c in res.columns}, residual_meta))
