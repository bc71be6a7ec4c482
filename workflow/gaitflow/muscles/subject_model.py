"""Stage function behind the rule scale_model: the subject's model and its muscles, scaled as
its data allow (here, above both :mod:`gaitflow.model` and the rest of :mod:`gaitflow.muscles`,
because it needs both).

- static trial + ScaleTool setup (measurement set): marker-based scaling (OpenSim Scale semantics);
- otherwise height (and leg length) in the sheet: anthropometric scaling;
- otherwise the model is taken as is (already subject-specific).
In every case the masses are scaled to the sheet's body mass (config
``model.preserve_mass_distribution``). Muscle paths and wrap objects follow the bodies; optimal
fibre and tendon slack lengths scale with the musculotendon length (OpenSim); with
``model.max_isometric_force: handsfield`` and a height in the sheet, maximum isometric forces
come from the Handsfield et al. (2014) volume regressions instead of the generic model.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from gaitflow.io import read_trc, write_parquet
from gaitflow.model.osim import OsimModel, read_osim
from gaitflow.model.scaling import (
    anthropometric_scale_factors,
    measurement_scale_factors,
    read_scale_setup,
    scale_model,
)
from gaitflow.muscles.parameters import UNITS as MUSCLE_PARAMETER_UNITS
from gaitflow.muscles.parameters import read_muscle_parameters
from gaitflow.muscles.paths import read_muscle_paths
from gaitflow.muscles.scaling import handsfield_max_isometric_force, scale_muscles, scale_paths, scale_wrap_objects
from gaitflow.muscles.store import save_muscles
from gaitflow.muscles.wrapping import read_wrap_objects
from gaitflow.stages import stage_metadata

__all__ = ["SubjectModel", "build_subject_model", "write_subject_model"]


@dataclass
class SubjectModel:
    model: OsimModel
    paths: dict[str, Any]
    wraps: dict[str, Any]
    parameters: pd.DataFrame
    metadata: dict[str, Any] = field(default_factory=dict)


def build_subject_model(subject: Mapping[str, Any], settings: Mapping[str, Any],
                        base_dir: str | Path = ".") -> SubjectModel:
    """The subject's (scaled) model, muscles, and a metadata record of how it was scaled."""
    base = Path(base_dir)
    osim_path = base / subject["model_file"]
    generic = read_osim(osim_path)
    paths = read_muscle_paths(osim_path)
    wraps = read_wrap_objects(osim_path)
    parameters = read_muscle_parameters(osim_path)
    mass = float(subject["body_mass_kg"])
    meta = stage_metadata("model", {"model": dict(settings)}, subject=subject.get("subject"),
                          study=subject.get("study"), generic_model=subject["model_file"],
                          generic_mass_kg=generic.total_mass, body_mass_kg=mass)
    if subject.get("static_file") and subject.get("scale_setup_file"):
        measurements, setup = read_scale_setup(base / subject["scale_setup_file"])
        static = read_trc(base / subject["static_file"])
        factors = measurement_scale_factors(generic, static, measurements, setup.get("time_range"))
        meta["scaling"] = "markers (measurement set)"
    elif subject.get("height_m"):
        factors = anthropometric_scale_factors(generic, float(subject["height_m"]),
                                               leg_length_m=subject.get("leg_length_m"))
        meta["scaling"] = "anthropometric (height, leg length)"
    else:
        factors = {}
        meta["scaling"] = "none (no static trial or height): mass only"
    model = scale_model(generic, factors, mass=mass,
                        preserve_mass_distribution=bool(settings["preserve_mass_distribution"]))
    if factors:
        parameters = scale_muscles(generic, model, parameters, paths, factors, wraps)
        paths = scale_paths(paths, factors)
        wraps = scale_wrap_objects(wraps, factors)
    if settings["max_isometric_force"] == "handsfield":
        if not subject.get("height_m"):
            meta["max_isometric_force"] = "generic model (no height for the Handsfield regressions)"
        else:
            parameters = handsfield_max_isometric_force(parameters, float(subject["height_m"]), mass,
                                                        float(settings["specific_tension_pa"]))
            meta["max_isometric_force"] = f"Handsfield 2014, sigma = {settings['specific_tension_pa']} Pa"
    else:
        meta["max_isometric_force"] = "generic model"
    meta["scale_factors"] = {body: [float(v) for v in f] for body, f in factors.items()}
    meta["total_mass_kg"] = model.total_mass
    return SubjectModel(model, paths, wraps, parameters, meta)


def write_subject_model(result: SubjectModel, model_path: str | Path, muscles_path: str | Path,
                        parameters_path: str | Path) -> None:
    result.model.save(model_path)
    save_muscles(muscles_path, result.paths, result.wraps)
    units = {c: MUSCLE_PARAMETER_UNITS.get(c, "1") for c in result.parameters.columns}
    write_parquet(parameters_path, result.parameters.reset_index(drop=True), units=units, metadata=result.metadata)
