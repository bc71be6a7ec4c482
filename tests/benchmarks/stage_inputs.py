"""The per-subject stage outputs of the shipped Rajagopal walk (tracking_formulations'
``rajagopal_walk``), made in a directory by the stage functions the rules call: preprocess_trial,
scale_model, inverse_kinematics and (optionally) inverse_dynamics. The benchmarks of the stages
downstream (muscle_geometry, track_3d, tracking_formulations) start from these."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from gaitflow.config import read_subject_sheet
from gaitflow.io import write_parquet
from gaitflow.kinematics.stages import run_inverse_dynamics, run_inverse_kinematics
from gaitflow.muscles.subject_model import build_subject_model, write_subject_model
from gaitflow.signal.trial import preprocess_trial, write_preprocessed

ROOT = Path(__file__).resolve().parents[2]
STUDY, SUBJECT = "tracking_formulations", "rajagopal_walk"


def rajagopal_walk_stages(workdir: Path, config: dict[str, Any], *, end_s: float | None = None,
                          inverse_dynamics: bool = True) -> dict[str, Path]:
    """Paths (keys trial, events, cycles, grf_unfiltered, model, muscles, parameters, ik, and with
    ``inverse_dynamics`` id, residuals) of the stage outputs under ``workdir``, from the validated
    ``config``; ``end_s`` cuts the trial to [0, end_s] s (the benchmarks' smoke sizes). ID reads the
    ground reactions as the rules choose them: as recorded (OpenSim's convention) or as filtered."""
    sheet = read_subject_sheet(ROOT / config["subjects"], ROOT / "workflow/schemas/subjects.schema.yaml",
                               base_dir=ROOT)
    row = dict(sheet.row(STUDY, SUBJECT))
    if end_s is not None:
        row["start_s"], row["end_s"] = 0.0, float(end_s)
    paths = {k: workdir / f"{k}.parquet" for k in ("trial", "events", "cycles", "grf_unfiltered", "parameters", "ik",
                                                  "id", "residuals")}
    paths["model"], paths["muscles"] = workdir / "model.json", workdir / "muscles.json"
    write_preprocessed(preprocess_trial(row, config["preprocess"], base_dir=ROOT), paths["trial"], paths["events"],
                       paths["cycles"], grf_unfiltered_path=paths["grf_unfiltered"])
    model_settings = copy.deepcopy(config["model"])
    model_settings["max_isometric_force"] = model_settings["max_isometric_force"][STUDY]
    write_subject_model(build_subject_model(row, model_settings, base_dir=ROOT), paths["model"], paths["muscles"],
                        paths["parameters"])
    tasks = ROOT / row["ik_tasks_file"] if row.get("ik_tasks_file") else None
    ik = run_inverse_kinematics(paths["trial"], paths["model"], config["kinematics"]["ik"], tasks)
    write_parquet(paths["ik"], ik.table, units=ik.units, metadata=ik.metadata)
    if not inverse_dynamics:
        return {k: v for k, v in paths.items() if k not in ("id", "residuals")}
    recorded = config["kinematics"]["id"].get("convention", "opensim") == "opensim"
    forces, residuals = run_inverse_dynamics(paths["ik"], paths["trial"], paths["model"], config["kinematics"]["id"],
                                             grf_path=paths["grf_unfiltered"] if recorded else paths["trial"])
    write_parquet(paths["id"], forces.table, units=forces.units, metadata=forces.metadata)
    write_parquet(paths["residuals"], residuals.table, units=residuals.units, metadata=residuals.metadata)
    return paths
