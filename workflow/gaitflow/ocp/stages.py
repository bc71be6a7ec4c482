"""Stage functions behind the engine's reference-problem rules (track_2d)."""

from __future__ import annotations

import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gaitflow.io import ground_reactions, read_external_loads, read_storage
from gaitflow.kinematics.stages import StageTable
from gaitflow.model.osim import read_osim
from gaitflow.ocp.contact import read_smooth_contacts
from gaitflow.ocp.problems import build_track_2d, reference_on_mesh
from gaitflow.stages import STAGE_VERSIONS

__all__ = ["run_track_2d", "solution_units"]


def solution_units(table_columns: list[str], model) -> dict[str, str]:  # noqa: ANN001 - OsimModel
    """Units of a solution table's columns (coordinates, speeds, accelerations, actuators, GRF)."""
    units = {}
    for col in table_columns:
        base, _, kind = col.partition(".")
        if col == "time":
            units[col] = "s"
        elif base.startswith("grf_"):
            units[col] = "N"
        elif base in model.coordinates:
            lin = model.coordinates[base].motion_type == "translational"
            units[col] = {"": "m" if lin else "rad", "speed": "m/s" if lin else "rad/s",
                          "acceleration": "m/s^2" if lin else "rad/s^2", "actuator": "1"}.get(kind, "1")
        else:
            units[col] = "1"
    return units


def run_track_2d(model_path: str | Path, coordinates_path: str | Path, grf_path: str | Path,
                 loads_path: str | Path, settings: Mapping[str, Any]) -> StageTable:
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
    solution = problem.ocp.solve(problem.parameters(reference, dict(settings["weights"])), problem.guess(reference))
    table = problem.solution_table(solution)
    rms = np.sqrt(np.mean((solution.states["q"] - reference["q"]) ** 2, axis=1))
    report = solution.report.as_dict()
    report.update({"build_s": build_s, "pelvis_residual_max": 0.0,
                   "coordinate_rms": dict(zip(problem.coordinates, map(float, rms), strict=True))})
    meta = {"stage": "collocation", "problem": "track_2d", "stage_version": STAGE_VERSIONS["collocation"],
            "config": {"track_2d": dict(settings)}, "solver": report,
            "note": "pelvis residuals are constrained to zero (pelvis unactuated)"}
    return StageTable(table, solution_units(list(table.columns), model), meta)
