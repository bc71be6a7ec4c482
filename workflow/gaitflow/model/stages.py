"""Stage function behind the rule scale_model: the subject's model, scaled as its data allow.

- static trial + ScaleTool setup (measurement set): marker-based scaling (OpenSim Scale semantics);
- otherwise height (and leg length) in the sheet: anthropometric scaling;
- otherwise the model is taken as is (already subject-specific).
In every case the masses are scaled to the sheet's body mass, preserving the mass distribution
(config ``model.preserve_mass_distribution``), and the result is saved as gaitflow's JSON model.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gaitflow.io import read_trc
from gaitflow.model.osim import OsimModel, read_osim
from gaitflow.stages import STAGE_VERSIONS

__all__ = ["build_subject_model"]


def build_subject_model(subject: Mapping[str, Any], settings: Mapping[str, Any], base_dir: str | Path = ".") -> tuple[OsimModel, dict[str, Any]]:
    """The subject's (scaled) model and a metadata record of how it was scaled."""
    base = Path(base_dir)
    generic = read_osim(base / subject["model_file"])
    mass = float(subject["body_mass_kg"])
    meta: dict[str, Any] = {"stage": "model", "stage_version": STAGE_VERSIONS["model"],
                            "subject": subject.get("subject"), "study": subject.get("study"),
                            "generic_model": subject["model_file"], "generic_mass_kg": generic.total_mass,
                            "body_mass_kg": mass, "config": {"model": dict(settings)}}
    preserve = bool(settings["preserve_mass_distribution"])
    if subject.get("static_file") and subject.get("scale_setup_file"):
        from gaitflow.model.scaling import measurement_scale_factors, read_scale_setup, scale_model

        measurements, setup = read_scale_setup(base / subject["scale_setup_file"])
        static = read_trc(base / subject["static_file"])
        factors = measurement_scale_factors(generic, static, measurements, setup.get("time_range"))
        meta["scaling"] = "markers"
    elif subject.get("height_m"):
        from gaitflow.model.scaling import anthropometric_scale_factors, scale_model

        factors = anthropometric_scale_factors(generic, float(subject["height_m"]),
                                               leg_length_m=subject.get("leg_length_m"))
        meta["scaling"] = "anthropometric (height, leg length)"
    else:
        factors = {}
        meta["scaling"] = "none (no static trial or height): mass only"
    if factors:
        model = scale_model(generic, factors, mass=mass, preserve_mass_distribution=preserve)
    else:
        from gaitflow.model.scaling import scale_model

        model = scale_model(generic, {}, mass=mass, preserve_mass_distribution=True)
    meta["scale_factors"] = {body: [float(v) for v in f] for body, f in factors.items()}
    meta["total_mass_kg"] = model.total_mass
    return model, meta
