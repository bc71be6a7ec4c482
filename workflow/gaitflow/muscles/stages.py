"""Stage function behind the rule muscle_geometry."""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from gaitflow.io import atomic_path, read_parquet, write_parquet
from gaitflow.model.osim import load_model
from gaitflow.muscles.geometry import fit_surrogates, muscle_geometry
from gaitflow.muscles.store import load_muscles
from gaitflow.muscles.surrogates import MultivariatePolynomial
from gaitflow.stages import stage_metadata

__all__ = ["MuscleGeometryResult", "run_muscle_geometry", "write_muscle_geometry"]


@dataclass
class MuscleGeometryResult:
    geometry: pd.DataFrame  # time, <muscle>.length, <muscle>.moment_arm.<coordinate>
    polynomials: dict[str, MultivariatePolynomial]
    fit: pd.DataFrame  # per muscle: coordinates, order, length/moment-arm RMS and max error (m)
    metadata: dict[str, Any] = field(default_factory=dict)


def run_muscle_geometry(model_path: str | Path, muscles_path: str | Path, ik_path: str | Path,
                        settings: Mapping[str, Any]) -> MuscleGeometryResult:
    model = load_model(model_path)
    paths, wraps = load_muscles(muscles_path)
    ik, ik_meta = read_parquet(ik_path)
    coords = ik[["time", *model.independent]].iloc[:: int(settings["frame_step"])].reset_index(drop=True)
    start = time.perf_counter()
    geo = muscle_geometry(model, paths, wraps, coords)
    polys, fit = fit_surrogates(model, paths, wraps, coords, order=int(settings["polynomial_order"]),
                                samples=int(settings["samples"]), margin=float(settings["margin"]),
                                seed=int(settings["seed"]), geometry=geo)
    meta = stage_metadata("muscle_geometry", {"muscles": dict(settings)}, subject=ik_meta.get("subject"),
                          study=ik_meta.get("study"), wall_time_s=time.perf_counter() - start, spans=geo.spans,
                          moment_arm="r = -dl/dq (central differences through the coordinate map)")
    return MuscleGeometryResult(geo.wide(), polys, fit, meta)


def write_muscle_geometry(result: MuscleGeometryResult, geometry_path: str | Path, surrogates_path: str | Path,
                          fit_path: str | Path) -> None:
    units = {c: ("s" if c == "time" else "m") for c in result.geometry.columns}
    write_parquet(geometry_path, result.geometry, units=units, metadata=result.metadata)
    with atomic_path(surrogates_path) as tmp:
        Path(tmp).write_text(json.dumps({m: p.to_dict() for m, p in result.polynomials.items()}, indent=1))
    fit_units = {c: ("m" if c.endswith("_m") else "1") for c in result.fit.columns}
    write_parquet(fit_path, result.fit, units=fit_units, metadata=result.metadata)
