"""Stage functions behind the engine's reference-problem rules (track_2d, predict_2d, track_3d):
each returns a :class:`gaitflow.stages.StageOutput` stamped by :func:`gaitflow.stages.stage_metadata`."""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gaitflow.io import ground_reactions, read_external_loads, read_storage
from gaitflow.model.osim import read_osim
from gaitflow.ocp.contact import read_smooth_contacts
from gaitflow.ocp.problems import build_track_2d, reference_on_mesh
from gaitflow.stages import StageOutput, stage_metadata
from gaitflow.units import solution_units

__all__ = ["run_predict_2d", "run_track_2d", "run_track_3d"]


def _solve_tracking(problem, reference: Mapping[str, np.ndarray], settings: Mapping[str, Any],
                    build_s: float, pelvis_residual_max) -> tuple[Any, dict[str, Any]]:
    """Solve a built tracking problem from the reference guess: its table and the solver report
    with the build time, the largest pelvis residual and the coordinate RMS errors (rad, m)."""
    solution = problem.ocp.solve(problem.parameters(reference, dict(settings["weights"])), problem.guess(reference))
    table = problem.solution_table(solution)
    rms = np.sqrt(np.mean((solution.states["q"] - reference["q"]) ** 2, axis=1))
    report = solution.report.as_dict()
    report.update({"build_s": build_s, "pelvis_residual_max": pelvis_residual_max(solution),
                   "coordinate_rms": dict(zip(problem.coordinates, map(float, rms), strict=True))})
    return table, report


def run_track_2d(model_path: str | Path, coordinates_path: str | Path, grf_path: str | Path,
                 loads_path: str | Path, settings: Mapping[str, Any]) -> StageOutput:
    """Torque-driven tracking of the 2D reference; the solver report goes into the metadata
    (a failed solve is recorded with its status, not raised)."""
    model = read_osim(model_path)
    coords = read_storage(coordinates_path).data
    grf = ground_reactions(read_external_loads(loads_path), read_storage(grf_path))
    final_time = float(coords["time"].iloc[-1])
    n = int(settings["n_intervals"])
    start = time.perf_counter()
    problem = build_track_2d(model, read_smooth_contacts(model_path), n_intervals=n, scheme=settings["scheme"],
                             final_time=final_time, optimal_torque=float(settings["optimal_torque"]))
    build_s = time.perf_counter() - start
    reference = reference_on_mesh(coords, grf, problem.coordinates, n, final_time)
    table, report = _solve_tracking(problem, reference, settings, build_s, pelvis_residual_max=lambda sol: 0.0)
    meta = stage_metadata("engine_reference", {"engine_reference": {"track_2d": dict(settings)}},
                          problem="track_2d", solver=report,
                          note="pelvis residuals are constrained to zero (pelvis unactuated)")
    return StageOutput(table, solution_units(list(table.columns), model), meta)


def run_predict_2d(model_path: str | Path, coordinates_path: str | Path, grf_path: str | Path,
                   loads_path: str | Path, settings: Mapping[str, Any]) -> StageOutput:
    """Predictive muscle-driven half gait cycle (cubed excitations, fixed average speed and time),
    warm-started from the torque- then muscle-driven tracking of the 2D reference. The metadata
    carries the reports of the tracking and prediction solves, the timings and the gait-quality
    measures (mean vertical GRF in body weights, support pattern, foot sliding)."""
    from gaitflow.ocp.problems import predict_2d_chain
    from gaitflow.ocp.quality import gait_quality

    chain = predict_2d_chain(model_path, coordinates_path, grf_path, loads_path,
                             n_intervals=int(settings["n_intervals"]))
    problem, solution = chain.predict, chain.predict_solution
    table = problem.solution_table(solution)
    report = solution.report.as_dict()
    report["pelvis_residual_max"] = 0.0
    meta = stage_metadata(
        "engine_reference", {"engine_reference": {"predict_2d": dict(settings)}}, problem="predict_2d", solver=report,
        muscle_track_solver=chain.track_solution.report.as_dict(), timings_s=chain.timings,
        average_speed_m_s=chain.speed, gait_quality=gait_quality(problem.gait, table),
        note="pelvis unactuated (residuals constrained to zero); activations are states, excitations controls")
    return StageOutput(table, solution_units(list(table.columns), chain.model), meta)


def run_track_3d(model_path: str | Path, contact_files: list[str | Path], coordinates_path: str | Path,
                 grf_path: str | Path, loads_path: str | Path, settings: Mapping[str, Any]) -> StageOutput:
    """Torque-driven tracking of a full-body trial with bounded pelvis residuals over the window
    [start_s, start_s + duration_s] of the coordinates; unlisted model coordinates (pins such as
    the MTP joints) are tracked at zero."""
    from gaitflow.ocp.problems import build_track_3d

    model = read_osim(model_path, extra_files=contact_files[:1])
    contacts = read_smooth_contacts(model_path, extra_files=contact_files)
    coords = read_storage(coordinates_path).data
    for c in model.independent:
        if c not in coords.columns:
            coords[c] = 0.0
    start_s, duration = float(settings["start_s"]), float(settings["duration_s"])
    coords = coords[(coords["time"] >= start_s - 1e-9) & (coords["time"] <= start_s + duration + 1e-9)]
    coords = coords.reset_index(drop=True)
    coords["time"] -= start_s
    grf = ground_reactions(read_external_loads(loads_path), read_storage(grf_path))
    grf["time"] -= start_s
    final_time = float(coords["time"].iloc[-1])
    n = int(settings["n_intervals"])
    clock = time.perf_counter()
    problem = build_track_3d(model, contacts, n_intervals=n, final_time=final_time,
                             residual_force=float(settings["residual_force_n"]),
                             residual_moment=float(settings["residual_moment_nm"]))
    build_s = time.perf_counter() - clock
    reference = reference_on_mesh(coords, grf, problem.coordinates, n, final_time)
    table, report = _solve_tracking(problem, reference, settings, build_s,
                                    pelvis_residual_max=lambda sol: float(np.abs(sol.controls["residual"]).max()))
    meta = stage_metadata("engine_reference", {"engine_reference": {"track_3d": dict(settings)}},
                          problem="track_3d", solver=report,
                          note="pelvis residual forces/moments are bounded controls (N, N m)")
    return StageOutput(table, solution_units(list(table.columns), model), meta)
