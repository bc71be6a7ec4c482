"""Hill-type muscle parameters of an OpenSim model, one row per muscle.

Values are SI as in the .osim file: forces in N, lengths in m, angles in rad, the maximum
contraction velocity in optimal fibre lengths per second, time constants in s. A property a
muscle does not give takes, as in OpenSim, the value of the ``<defaults>`` template of its
type in the same file, else OpenSim's default for the type:

=============================  =====  ====  ====  =====  ====  ======  ======
type                           F_max  l_o   l_ts  alpha  v_max  tau_a   tau_d
=============================  =====  ====  ====  =====  ====  ======  ======
any Muscle                     1000   0.1   0.2   0      10
Millard2012EquilibriumMuscle                                   0.010   0.040
Thelen2003Muscle                                               0.015   0.050
DeGrooteFregly2016Muscle                                       0.015   0.060
=============================  =====  ====  ====  =====  ====  ======  ======

Types without first-order activation dynamics (e.g. RigidTendonMuscle) get NaN time
constants. ``side`` is "r" / "l" from a ``_r`` / ``_l`` name suffix, else None.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd

from gaitflow.errors import DataError
from gaitflow.io.files import parse_xml, xml_text
from gaitflow.muscles.muscle_set import osim_muscles

__all__ = ["read_muscle_parameters", "COLUMNS", "UNITS"]

COLUMNS = [
    "muscle",
    "type",
    "max_isometric_force",
    "optimal_fiber_length",
    "tendon_slack_length",
    "pennation_angle_at_optimal",
    "max_contraction_velocity",
    "activation_time_constant",
    "deactivation_time_constant",
    "side",
]
UNITS = {
    "max_isometric_force": "N",
    "optimal_fiber_length": "m",
    "tendon_slack_length": "m",
    "pennation_angle_at_optimal": "rad",
    "max_contraction_velocity": "optimal fiber lengths/s",
    "activation_time_constant": "s",
    "deactivation_time_constant": "s",
}

_MUSCLE_DEFAULTS = {
    "max_isometric_force": 1000.0,
    "optimal_fiber_length": 0.1,
    "tendon_slack_length": 0.2,
    "pennation_angle_at_optimal": 0.0,
    "max_contraction_velocity": 10.0,
}
_TIME_CONSTANTS = {  # OpenSim defaults (activation, deactivation), s
    "Millard2012EquilibriumMuscle": (0.010, 0.040),
    "Thelen2003Muscle": (0.015, 0.050),
    "DeGrooteFregly2016Muscle": (0.015, 0.060),
}
_NAN = math.nan


def _number(elements: list[ET.Element | None], tag: str, muscle: str, path: Path) -> float | None:
    """First value of ``tag`` found among ``elements`` (the muscle, then its template)."""
    for element in elements:
        if element is None:
            continue
        child = element.find(tag)
        if child is None:
            # OpenSim 3 Millard files keep the time constants in an activation sub-object
            child = element.find(f"MuscleFirstOrderActivationDynamicModel/{tag}")
        if child is not None and xml_text(child):
            try:
                return float(xml_text(child))
            except ValueError as exc:
                raise DataError(
                    f"muscle {muscle!r}: <{tag}> is not a number: {xml_text(child)!r}", path=path
                ) from exc
    return None


def _side(name: str) -> str | None:
    lowered = name.lower()
    if lowered.endswith("_r"):
        return "r"
    if lowered.endswith("_l"):
        return "l"
    return None


def read_muscle_parameters(osim_path: str | os.PathLike[str]) -> pd.DataFrame:
    """Hill-type parameters of every muscle of an .osim model (columns :data:`COLUMNS`).

    Raises :class:`DataError` for an unreadable or malformed file. Units are in
    ``DataFrame.attrs["units"]``.
    """
    path = Path(osim_path)
    model = parse_xml(path, "Model", "an OpenSim model file")
    rows = []
    for muscle in osim_muscles(model):
        name, kind, sources = muscle.name, muscle.kind, muscle.sources
        row: dict[str, object] = {"muscle": name, "type": kind}
        for tag, default in _MUSCLE_DEFAULTS.items():
            value = _number(sources, tag, name, path)
            row[tag] = default if value is None else value
        tau_a, tau_d = _TIME_CONSTANTS.get(kind, (_NAN, _NAN))
        value = _number(sources, "activation_time_constant", name, path)
        row["activation_time_constant"] = tau_a if value is None else value
        value = _number(sources, "deactivation_time_constant", name, path)
        row["deactivation_time_constant"] = tau_d if value is None else value
        row["side"] = _side(name)
        rows.append(row)
    table = pd.DataFrame(rows, columns=COLUMNS)
    table["side"] = pd.Series([row["side"] for row in rows], index=table.index, dtype=object)  # keep None
    table.attrs["units"] = dict(UNITS)
    table.attrs["source"] = str(path)
    return table
