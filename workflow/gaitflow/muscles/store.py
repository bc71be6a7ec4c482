"""The muscle sidecar of a saved model: paths, wrap objects and Hill-type parameters.

``muscles.json`` holds every muscle's path (points, conditional and moving points with their
functions, path wraps) and the wrap objects, so the geometry stage never re-parses the .osim;
the Hill-type parameters go to ``muscles.parquet`` (one row per muscle, SI units).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from gaitflow.errors import DataError
from gaitflow.io import atomic_path
from gaitflow.model.functions import Function, from_dict, to_dict
from gaitflow.muscles import paths as _paths
from gaitflow.muscles import wrapping as _wrapping

__all__ = ["load_muscles", "save_muscles"]

FORMAT = "gaitflow.muscles"
FORMAT_VERSION = 1

_POINT_TYPES = {cls.__name__: cls for cls in (_paths.PathPoint, _paths.ConditionalPathPoint, _paths.MovingPathPoint)}
_WRAP_TYPES = {cls.__name__: cls for cls in (_wrapping.WrapCylinder, _wrapping.WrapSphere, _wrapping.WrapEllipsoid,
                                             _wrapping.WrapTorus)}


def _encode(value: Any) -> Any:
    if isinstance(value, Function):
        return {"__function__": to_dict(value)}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return value


def _decode(value: Any) -> Any:
    if isinstance(value, dict) and "__function__" in value:
        return from_dict(value["__function__"])
    return value


def _object_dict(obj: Any) -> dict[str, Any]:
    d = {f.name: _encode(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    d["__type__"] = type(obj).__name__
    return d


def _object(d: Mapping[str, Any], types: Mapping[str, type]) -> Any:
    d = dict(d)
    cls = types.get(d.pop("__type__", ""))
    if cls is None:
        raise DataError(f"unknown object type in muscle sidecar: {d!r:.80}")
    kwargs = {k: _decode(v) for k, v in d.items()}
    for f in dataclasses.fields(cls):
        if f.name in kwargs and f.type in ("tuple[float, float]", "tuple[float, float] | None", "tuple[int, int]"):
            kwargs[f.name] = None if kwargs[f.name] is None else tuple(kwargs[f.name])
        if f.name == "location":
            kwargs[f.name] = np.asarray(kwargs[f.name], dtype=float)
    return cls(**kwargs)


def save_muscles(path: str | Path, paths: Mapping[str, Any], wraps: Mapping[str, Any]) -> None:
    """Write muscle paths and wrap objects as JSON (atomically)."""
    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "paths": [
            {
                "muscle": p.muscle,
                "points": [_object_dict(pt) for pt in p.points],
                "wraps": [dataclasses.asdict(w) for w in p.wraps],
                "coordinates": list(p.coordinates),
            }
            for p in paths.values()
        ],
        "wrap_objects": [_object_dict(w) for w in wraps.values()],
    }
    with atomic_path(path) as tmp:
        Path(tmp).write_text(json.dumps(payload, indent=1))


def load_muscles(path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """(paths, wrap objects) from a sidecar written by :func:`save_muscles`."""
    path = Path(path)
    try:
        payload = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DataError(f"cannot read muscle sidecar: {exc}", path=path) from exc
    if payload.get("format") != FORMAT or payload.get("format_version") != FORMAT_VERSION:
        raise DataError(f"not a gaitflow muscle sidecar (version {FORMAT_VERSION})", path=path)
    paths = {}
    for p in payload["paths"]:
        paths[p["muscle"]] = _paths.MusclePath(
            muscle=p["muscle"],
            points=[_object(pt, _POINT_TYPES) for pt in p["points"]],
            wraps=[_paths.PathWrap(w["wrap_object"], w["method"], tuple(w["range"])) for w in p["wraps"]],
            coordinates=list(p["coordinates"]),
        )
    wraps = {w["name"]: _object(w, _WRAP_TYPES) for w in payload["wrap_objects"]}
    return paths, wraps
