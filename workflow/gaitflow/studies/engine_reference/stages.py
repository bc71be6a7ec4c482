"""Stage functions behind the engine's reference-problem rules (track_2d, predict_2d, track_3d):
each returns a :class:`gaitflow.stages.StageOutput` stamped by :func:`gaitflow.stages.stage_metadata`."""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gaitflow.errors import DataError
from gaitflow.io import read_ground_reactions, read_parquet, read_storage
from gaitflow.model.osim import read_osim
from gaitflow.ocp.contact import read_smooth_contacts
from gaitflow.ocp.problems import build_track_2d, reference_on_mesh
from gaitflow.stages import StageOutput, stage_metadata
from gaitflow.units import solution_units

__all__ = ["Track3DData", "run_predict_2d", "run_track_2d", "run_track_3d", "track_3d_data", "track_3d_window"]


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
    grf = read_ground_reactions(loads_path, grf_path)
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
        muscle_track_solver=chain.track_solution.report.as_dict(), timings_s=chain.timings, steps=chain.steps,
        average_speed_m_s=chain.speed, gait_quality=gait_quality(problem.gait, table),
        note="pelvis unactuated (residuals constrained to zero); activations are states, excitations controls")
    return StageOutput(table, solution_units(list(table.columns), chain.model), meta)


def track_3d_window(events: pd.DataFrame, settings: Mapping[str, Any]) -> tuple[float, float]:
    """(start, duration) in s of the track_3d window. ``window`` "right_cycle" / "left_cycle": the
    first complete gait cycle of that foot, heel strike to its next heel strike (the trial's events,
    detected from the GRF); "time": [start_s, start_s + duration_s]."""
    window = settings.get("window", "right_cycle")
    if window == "time":
        return float(settings["start_s"]), float(settings["duration_s"])
    if window not in ("right_cycle", "left_cycle"):
        raise DataError(f"engine_reference.track_3d.window must be right_cycle, left_cycle or time, got {window!r}",
                        key="window")
    side = window[0]
    strikes = np.sort(events.loc[(events["side"] == side) & (events["event"] == "heel_strike"), "time"]
                      .to_numpy(float))
    if strikes.size < 2:
        raise DataError(f"track_3d window {window!r}: the trial has {strikes.size} {side} heel strike(s) "
                        f"({', '.join(f'{t:.3f} s' for t in strikes) or 'none'}), a complete cycle needs two; "
                        "choose the other side or window: time with start_s/duration_s", key="window")
    return float(strikes[0]), float(strikes[1] - strikes[0])


@dataclass
class Track3DData:
    """The inputs of track_3d on its window (times shifted so that the window starts at 0)."""

    model: Any
    contacts: dict
    coordinates: pd.DataFrame  # the whole IK table (rad, m), for splines across the window's ends
    grf: pd.DataFrame  # the trial's ground reactions (N)
    forces: pd.DataFrame  # gaitflow's inverse dynamics (N m, N)
    start_s: float  # the window in the trial's time
    final_time: float

    def reference(self, coordinates: list[str], n_intervals: int) -> dict[str, np.ndarray]:
        """:func:`reference_on_mesh` plus ``tau``: the inverse-dynamics generalised forces on the mesh."""
        from gaitflow.kinematics.id import generalized_force_names

        ref = reference_on_mesh(self.coordinates, self.grf, coordinates, n_intervals, self.final_time)
        column = dict(zip(self.model.independent, generalized_force_names(self.model), strict=True))
        ref["tau"] = np.vstack([np.interp(ref["time"], self.forces["time"], self.forces[column[c]])
                                for c in coordinates])
        return ref


def track_3d_data(model_path: str | Path, contact_files: list[str | Path], ik_path: str | Path,
                  id_path: str | Path, trial_path: str | Path, events_path: str | Path,
                  settings: Mapping[str, Any]) -> Track3DData:
    """Model and contact spheres, and the workflow's IK, ID, GRF and events of the trial, on the
    window of :func:`track_3d_window` (an error when the window leaves the IK's time range)."""
    model = read_osim(model_path, extra_files=contact_files[:1])
    contacts = read_smooth_contacts(model_path, extra_files=contact_files)
    coords, _ = read_parquet(ik_path)
    forces, _ = read_parquet(id_path)
    trial, _ = read_parquet(trial_path)
    events, _ = read_parquet(events_path)
    missing = [c for c in model.independent if c not in coords.columns]
    if missing:
        raise DataError(f"{ik_path}: no coordinates {missing} of the model", key=missing[0])
    start, duration = track_3d_window(events, settings)
    t = coords["time"].to_numpy(float)
    if start < t[0] - 1e-9 or start + duration > t[-1] + 1e-9:
        raise DataError(f"track_3d window [{start:.3f}, {start + duration:.3f}] s is outside the coordinates' "
                        f"[{t[0]:.3f}, {t[-1]:.3f}] s", key="window")
    shifted = []
    for table in (coords, trial[["time", *[c for c in trial.columns if c.startswith("grf_")]]], forces):
        table = table.copy()
        table["time"] = table["time"] - start
        shifted.append(table)
    return Track3DData(model, contacts, *shifted, start, duration)


def run_track_3d(model_path: str | Path, contact_files: list[str | Path], ik_path: str | Path, id_path: str | Path,
                 trial_path: str | Path, events_path: str | Path, settings: Mapping[str, Any]) -> StageOutput:
    """Torque-driven tracking of a full-body trial with bounded pelvis residuals over the window of
    :func:`track_3d_window` (default: the first right gait cycle), tracking the workflow's IK and
    the trial's GRF; first guess from them and from the inverse dynamics (torques, residuals).
    (``track_3d_scales``, nominals from the data, is not used: 122 -> 75 iterations on the cycle at
    10 intervals, but at 50 the ID-based dynamics scales of the MTP rows, where the model's toe
    spheres act and the measured GRF applied to calcn does not, start IPOPT far off: > 20 min.)"""
    from gaitflow.ocp.problems import build_track_3d

    data = track_3d_data(model_path, contact_files, ik_path, id_path, trial_path, events_path, settings)
    n = int(settings["n_intervals"])
    reference = data.reference(list(data.model.independent), n)
    clock = time.perf_counter()
    problem = build_track_3d(data.model, data.contacts, n_intervals=n, final_time=data.final_time,
                             residual_force=float(settings["residual_force_n"]),
                             residual_moment=float(settings["residual_moment_nm"]),
                             compiled=None if settings.get("compile", True) else False)
    build_s = time.perf_counter() - clock
    table, report = _solve_tracking(problem, reference, settings, build_s,
                                    pelvis_residual_max=lambda sol: float(np.abs(sol.controls["residual"]).max()))
    table["time"] = table["time"] + data.start_s  # the trial's time
    meta = stage_metadata("engine_reference", {"engine_reference": {"track_3d": dict(settings)}},
                          problem="track_3d", solver=report,
                          window={"start_s": data.start_s, "duration_s": data.final_time, "kind": settings["window"]},
                          build_timings_s=problem.ocp.build_timings,
                          note="pelvis residual forces/moments are bounded controls (N, N m)")
    return StageOutput(table, solution_units(list(table.columns), data.model), meta)
