"""How the muscles follow a scaled model (OpenSim 4's ScaleTool), and muscle strength from
Handsfield et al. (2014).

* path points (:func:`scale_paths`): ``location * s`` of their body; a MovingPathPoint's x/y/z
  functions that have a coordinate are multiplied by s_x/s_y/s_z (``MultiplierFunction``);
* wrap objects (:func:`scale_wrap_objects`): translation ``* s``; cylinder radius times the mean
  of ``|R e_x * s|`` and ``|R e_y * s|``, length times ``|R e_z * s|`` (R the wrap frame in the
  body); sphere radius times ``mean(s)``; ellipsoid dimension i times ``|R e_i * s|``; torus
  radii times the cylinder's radius factor;
* muscles (``Muscle::extendPostScale``, :func:`scale_muscles`): optimal fiber length and tendon
  slack length times (musculotendon length of the scaled model in its default pose) /
  (length of the generic model in its default pose); max isometric force unchanged;
* strength (:func:`handsfield_max_isometric_force`): ``F_max = sigma V / l_opt`` from the
  Handsfield volume regressions.

The body scale factors and the scaled model come from :mod:`gaitflow.model.scaling`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import pandas as pd

from gaitflow.errors import DataError, ModelError
from gaitflow.model.osim import GROUND, OsimModel
from gaitflow.model.scaling import default_pose, multiply_function
from gaitflow.muscles.paths import MovingPathPoint, path_length
from gaitflow.muscles.wrapping import WrapCylinder, WrapEllipsoid, WrapSphere, WrapTorus

__all__ = [
    "HANDSFIELD_2014",
    "HANDSFIELD_GROUPS",
    "handsfield_max_isometric_force",
    "handsfield_total_volume",
    "musculotendon_length_ratios",
    "scale_muscles",
    "scale_paths",
    "scale_wrap_objects",
]


# --------------------------------------------------------------------------------------------
# muscle geometry and parameters
# --------------------------------------------------------------------------------------------


def _factor_of(factors: Mapping[str, Sequence[float]], body: str) -> np.ndarray:
    if body == GROUND or body not in factors:
        return np.ones(3)
    return np.asarray(factors[body], dtype=float)


def scale_paths(paths: Mapping[str, Any], factors: Mapping[str, Sequence[float]]) -> dict[str, Any]:
    """Muscle paths (:func:`gaitflow.muscles.paths.read_muscle_paths`) of the scaled model: point
    locations times their body's factors; MovingPathPoint functions with a coordinate times
    the factor of their axis (OpenSim's MultiplierFunction). The input is not changed."""
    out = {}
    for name, path in paths.items():
        points = []
        for p in path.points:
            f = _factor_of(factors, p.body)
            q = replace(p, location=np.asarray(p.location, dtype=float) * f)
            if isinstance(p, MovingPathPoint):
                changes = {}
                for k, axis in enumerate("xyz"):
                    function = getattr(p, axis)
                    if getattr(p, f"{axis}_coordinate") and function is not None:
                        changes[axis] = multiply_function(function, float(f[k]))
                q = replace(q, **changes)
            points.append(q)
        out[name] = replace(path, points=points, wraps=list(path.wraps), coordinates=list(path.coordinates))
    return out


def scale_wrap_objects(wraps: Mapping[str, Any], factors: Mapping[str, Sequence[float]]) -> dict[str, Any]:
    """Wrap objects (:func:`gaitflow.muscles.wrapping.read_wrap_objects`) of the scaled model
    (rules in the module docstring). The input is not changed."""
    out = {}
    for name, w in wraps.items():
        f = _factor_of(factors, w.body)
        r = np.asarray(w.rotation, dtype=float)
        local = [float(np.linalg.norm(r[:, i] * f)) for i in range(3)]
        common = {"translation": np.asarray(w.translation, dtype=float) * f, "rotation": r.copy()}
        if isinstance(w, WrapCylinder):
            out[name] = replace(w, **common, radius=w.radius * (local[0] + local[1]) * 0.5,
                                length=w.length * local[2])
        elif isinstance(w, WrapSphere):
            out[name] = replace(w, **common, radius=w.radius * float(np.sum(f)) / 3.0)
        elif isinstance(w, WrapEllipsoid):
            out[name] = replace(w, **common, dimensions=np.asarray(w.dimensions, dtype=float) * np.array(local))
        elif isinstance(w, WrapTorus):
            k = (local[0] + local[1]) * 0.5
            out[name] = replace(w, **common, inner_radius=w.inner_radius * k, outer_radius=w.outer_radius * k)
        else:
            raise ModelError(f"wrap object {name!r} has type {type(w).__name__}, which cannot be scaled")
    return out


def musculotendon_length_ratios(original: OsimModel, scaled: OsimModel, paths: Mapping[str, Any],
                                factors: Mapping[str, Sequence[float]], wraps: Mapping[str, Any] | None = None,
                                ) -> dict[str, float]:
    """Muscle -> (length in the scaled model's default pose) / (length in the generic model's
    default pose), with the paths and wrap objects of the scaled model from ``factors``."""
    wraps = dict(wraps or {})
    scaled_paths = scale_paths(paths, factors)
    scaled_wraps = scale_wrap_objects(wraps, factors)
    pose0, values0 = default_pose(original)
    pose1, values1 = default_pose(scaled)
    out = {}
    for name, path in paths.items():
        before = path_length(path, wraps, pose0, values0)
        after = path_length(scaled_paths[name], scaled_wraps, pose1, values1)
        out[name] = after / before if before > 0.0 else 1.0
    return out


def scale_muscles(original: OsimModel, scaled: OsimModel, parameters: pd.DataFrame, paths: Mapping[str, Any],
                  factors: Mapping[str, Sequence[float]], wraps: Mapping[str, Any] | None = None) -> pd.DataFrame:
    """Muscle parameters of the scaled model (OpenSim's Muscle::extendPostScale): a copy of
    ``parameters`` (indexed by muscle name, or with a ``muscle`` column) whose
    ``optimal_fiber_length`` and ``tendon_slack_length`` are multiplied by the musculotendon
    length ratio at the default pose (:func:`musculotendon_length_ratios`); a muscle whose
    generic length is 0 keeps its values (OpenSim skips it). ``max_isometric_force`` is
    unchanged. ``paths``/``wraps`` are the *generic* model's (from its .osim); ``factors`` the
    body factors ``scaled`` was made with. A muscle in ``parameters`` without a path is a
    :class:`ModelError`."""
    out = parameters.copy()
    names = out["muscle"].tolist() if "muscle" in out.columns else list(out.index)
    missing = [n for n in names if n not in paths]
    if missing:
        raise ModelError(f"muscles {missing} have parameters but no path")
    ratios = musculotendon_length_ratios(original, scaled, {n: paths[n] for n in names}, factors, wraps)
    r = np.array([ratios[n] for n in names])
    for column in ("optimal_fiber_length", "tendon_slack_length"):
        if column not in out.columns:
            raise DataError(f"muscle parameters have no {column!r} column", key=column)
        out[column] = out[column].to_numpy(dtype=float) * r
    return out


# --------------------------------------------------------------------------------------------
# muscle strength from Handsfield et al. (2014)
# --------------------------------------------------------------------------------------------

#: Handsfield, Meyer, Hart, Abel, Blemker (2014) J Biomech 47:631-638, "Relationships of 35
#: lower limb muscles to height and body mass quantified using MRI": per-muscle linear
#: regressions of muscle volume on total lower-limb muscle volume, V_i = b1 * V_total + b2
#: (cm^3). Coefficients as transcribed in public code (``muscle_volume_calculator.py``, an
#: OpenSim max-isometric-force scaling tool); the paper itself was not available to check them.
#: At V_total = 7053 cm^3 (70 kg, 1.75 m) they give volume fractions that agree to 1-3% with the
#: mean fractions of the paper's Appendix A as used by Akhundov's computeHandsfieldMaxIsoForces
#: (e.g. glut max 0.1194 vs 0.1193, add mag 0.0786 vs 0.0786, psoas 0.0384 vs 0.0380).
HANDSFIELD_2014: dict[str, tuple[float, float]] = {
    "gluteus_maximus": (0.123, -25.4), "adductor_magnus": (0.0793, -4.7),
    "gluteus_medius": (0.0478, -16.9), "psoas": (0.055, -117.0), "iliacus": (0.0248, 0.383),
    "sartorius": (0.0256, -18.2), "adductor_longus": (0.0259, -21.9), "gluteus_minimus": (0.0129, 12.6),
    "adductor_brevis": (0.0137, 6.2), "gracilis": (0.0138, 6.07), "pectineus": (0.0107, -9.94),
    "tensor_fasciae_latae": (0.0136, -31.5), "obturator_externus": (0.00349, 28.3),
    "piriformis": (0.00372, 16.2), "quadratus_femoris": (0.00475, -1.45),
    "obturator_internus": (0.00252, 8.68), "small_external_rotators": (0.00172, 3.85),
    "vastus_lateralis": (0.125, -55.7), "vastus_medialis": (0.0631, -16.3),
    "vastus_intermedius": (0.0273, 76.5), "rectus_femoris": (0.0371, 4.97),
    "semimembranosus": (0.0319, 18.2), "biceps_femoris_long_head": (0.0256, 24.3),
    "semitendinosus": (0.0285, -16.8), "biceps_femoris_short_head": (0.016, -13.8),
    "popliteus": (0.00298, 2.11), "soleus": (0.0507, 78.2), "medial_gastrocnemius": (0.0348, 9.42),
    "lateral_gastrocnemius": (0.0199, 8.21), "tibialis_anterior": (0.0161, 20.3),
    "peroneals": (0.0194, -7.43), "tibialis_posterior": (0.0104, 30.8),
    "extensors": (0.0132, 8.7), "flexor_hallucis_longus": (0.0137, -18.9),
    "flexor_digitorum_longus": (0.00259, 11.6),
}

# OpenSim muscle names (side suffix removed) -> the Handsfield muscles whose volumes they hold.
# Model muscles with the same tuple share that volume in proportion to their generic volumes.
_G = {
    "glmax": ("gluteus_maximus",), "glmed": ("gluteus_medius",), "glmin": ("gluteus_minimus",),
    "addmag": ("adductor_magnus",), "addlong": ("adductor_longus",), "addbrev": ("adductor_brevis",),
    "psoas": ("psoas",), "iliacus": ("iliacus",), "sart": ("sartorius",), "grac": ("gracilis",),
    "pect": ("pectineus",), "tfl": ("tensor_fasciae_latae",), "piri": ("piriformis",),
    "quadfem": ("quadratus_femoris",), "gem": ("small_external_rotators",),
    "vaslat": ("vastus_lateralis",), "vasmed": ("vastus_medialis",), "vasint": ("vastus_intermedius",),
    "recfem": ("rectus_femoris",), "semimem": ("semimembranosus",), "semiten": ("semitendinosus",),
    "bflh": ("biceps_femoris_long_head",), "bfsh": ("biceps_femoris_short_head",),
    "soleus": ("soleus",), "gasmed": ("medial_gastrocnemius",), "gaslat": ("lateral_gastrocnemius",),
    "tibant": ("tibialis_anterior",), "tibpost": ("tibialis_posterior",), "per": ("peroneals",),
    "ext": ("extensors",), "fhl": ("flexor_hallucis_longus",), "fdl": ("flexor_digitorum_longus",),
    "hamstrings": ("semimembranosus", "semitendinosus", "biceps_femoris_long_head"),
    "vasti": ("vastus_lateralis", "vastus_medialis", "vastus_intermedius"),
    "gastroc": ("medial_gastrocnemius", "lateral_gastrocnemius"),
    "iliopsoas": ("psoas", "iliacus"),
}
#: muscle base name (lower case, digits/compartment words and the side suffix removed) -> group
HANDSFIELD_GROUPS: dict[str, tuple[str, ...]] = {
    # Rajagopal 2015 / 2016
    **_G,
    "addmagdist": _G["addmag"], "addmagisch": _G["addmag"], "addmagmid": _G["addmag"],
    "addmagprox": _G["addmag"], "gaslat": _G["gaslat"], "gasmed": _G["gasmed"],
    "perbrev": _G["per"], "perlong": _G["per"], "pertert": _G["per"],
    "edl": _G["ext"], "ehl": _G["ext"],
    # gait2392 / gait2354 / gait10dof18musc
    "glutmax": _G["glmax"], "glutmed": _G["glmed"], "glutmin": _G["glmin"], "addmagnus": _G["addmag"],
    "sar": _G["sart"], "quadfemoris": _G["quadfem"], "peri": _G["piri"], "rectfem": _G["recfem"],
    "bifemlh": _G["bflh"], "bifemsh": _G["bfsh"], "medgas": _G["gasmed"], "latgas": _G["gaslat"],
    "tibpost": _G["tibpost"], "flexdig": _G["fdl"], "flexhal": _G["fhl"], "extdig": _G["ext"],
    "exthal": _G["ext"],
}


def handsfield_total_volume(height_m: float, mass_kg: float) -> float:
    """Total muscle volume of one lower limb (cm^3), Handsfield et al. 2014:
    ``47.05 * mass[kg] * height[m] + 1289.6``."""
    return 47.05 * float(mass_kg) * float(height_m) + 1289.6


def _base_name(muscle: str) -> tuple[str, str]:
    """(base, side) of an OpenSim muscle name: 'glmax1_r' -> ('glmax', 'r')."""
    name = muscle.lower()
    side = ""
    for suffix in ("_r", "_l"):
        if name.endswith(suffix):
            name, side = name[: -len(suffix)], suffix[1]
            break
    return "".join(ch for ch in name if ch.isalpha()), side


def handsfield_max_isometric_force(parameters: pd.DataFrame, height_m: float, mass_kg: float,
                                   specific_tension_pa: float = 60e4, *,
                                   method: str = "regression") -> pd.DataFrame:
    """Max isometric forces from muscle volumes (Handsfield et al. 2014): ``F_max = sigma V / l_opt``.

    Total volume of one limb ``V_total = 47.05 m h + 1289.6`` cm^3 (:func:`handsfield_total_volume`).
    ``method="regression"``: each Handsfield muscle's volume from its regression on V_total
    (:data:`HANDSFIELD_2014`); a model muscle maps to Handsfield muscles by its name
    (:data:`HANDSFIELD_GROUPS`, e.g. ``hamstrings_r`` = semimembranosus + semitendinosus + biceps
    femoris long head); model muscles of one side mapping to the same Handsfield muscles (e.g.
    ``glmax1_r``..``glmax3_r``) share that volume in proportion to their generic volumes
    ``F0 l_opt``. Muscles with no mapping keep their force. ``method="model_fractions"``:
    every muscle of a side (``_r``/``_l`` suffix; unsuffixed muscles are their own group) gets
    ``V_total`` times its share of that side's generic volume ``F0 l_opt`` (the fallback when
    the per-muscle data do not fit the model).

    ``sigma = specific_tension_pa`` defaults to 60 N/cm^2 = 6e5 Pa, the value Rajagopal et al.
    (2016) used with Handsfield's volumes. ``parameters``: indexed by muscle name (or a
    ``muscle`` column) with ``optimal_fiber_length`` (m; use the scaled values) and
    ``max_isometric_force`` (N). Returns a copy with ``max_isometric_force`` replaced and
    ``volume`` (m^3, NaN where unchanged) and ``volume_source`` columns added."""
    if method not in ("regression", "model_fractions"):
        raise ValueError(f"method must be 'regression' or 'model_fractions', got {method!r}")
    for key, value in (("height_m", height_m), ("mass_kg", mass_kg), ("specific_tension_pa", specific_tension_pa)):
        if not (np.isfinite(value) and value > 0):
            raise DataError(f"{key} must be positive, got {value}", key=key)
    out = parameters.copy()
    names = out["muscle"].tolist() if "muscle" in out.columns else [str(n) for n in out.index]
    for column in ("optimal_fiber_length", "max_isometric_force"):
        if column not in out.columns:
            raise DataError(f"muscle parameters have no {column!r} column", key=column)
    lopt = out["optimal_fiber_length"].to_numpy(dtype=float)
    f0 = out["max_isometric_force"].to_numpy(dtype=float)
    if np.any(~np.isfinite(lopt)) or np.any(lopt <= 0):
        raise DataError("optimal_fiber_length must be positive for every muscle", key="optimal_fiber_length")
    generic_volume = f0 * lopt  # proportional to the model's own volumes (sigma cancels)
    v_total = handsfield_total_volume(height_m, mass_kg) * 1e-6  # m^3
    volume = np.full(len(names), np.nan)
    source = np.array(["unchanged"] * len(names), dtype=object)

    groups: dict[tuple, list[int]] = {}
    for i, name in enumerate(names):
        base, side = _base_name(name)
        if method == "regression":
            keys = HANDSFIELD_GROUPS.get(base)
            if keys is None:
                continue
            groups.setdefault((side, keys), []).append(i)
        else:
            groups.setdefault((side or name,), []).append(i)
    for key, members in groups.items():
        if method == "regression":
            group_volume = sum(b1 * v_total * 1e6 + b2 for b1, b2 in (HANDSFIELD_2014[k] for k in key[1])) * 1e-6
        else:
            group_volume = v_total
        weights = generic_volume[members]
        total = float(np.sum(weights))
        share = weights / total if total > 0 else np.full(len(members), 1.0 / len(members))
        volume[members] = group_volume * share
        source[members] = "handsfield" if method == "regression" else "model_fractions"
    changed = ~np.isnan(volume)
    force = f0.copy()
    force[changed] = specific_tension_pa * volume[changed] / lopt[changed]
    out["max_isometric_force"] = force
    out["volume"] = volume
    out["volume_source"] = source
    return out
