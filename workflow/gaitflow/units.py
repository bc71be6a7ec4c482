"""Units of gaitflow's table columns (OpenSim names, SI units), stamped into the Parquet metadata."""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["coordinate_units", "force_sharing_frame_units", "gait_2d_units", "generalized_force_units", "grf_units",
           "iteration_units", "solution_units"]


def solution_units(table_columns: list[str], model, *, other: str = "1") -> dict[str, str]:
    """Units of a solution table's columns: time (s); coordinates (rad or m) with their speed,
    acceleration and jerk, actuator controls (1) and residuals (N or N m); ground reactions
    ``grf_<side>.f*`` (N), ``.m*``/``.t*`` (N m), ``.p*`` (m); ``*_force`` (N) and ``*_moment``
    (N m); ``exp.``/``ref.`` columns (the experiment or reference beside the solution) like their
    base column; anything else ``other`` ("1" for muscle states and controls, "m" for markers)."""
    units = {}
    for col in table_columns:
        base = col.removeprefix("exp.").removeprefix("ref.")
        name, _, kind = base.partition(".")
        if base == "time":
            units[col] = "s"
        elif name.startswith("grf_"):
            units[col] = _grf_unit(kind)
        elif base.endswith("_force"):
            units[col] = "N"
        elif base.endswith("_moment"):
            units[col] = "N m"
        elif name in model.coordinates:
            lin = model.coordinates[name].motion_type == "translational"
            units[col] = {"": "m" if lin else "rad", "speed": "m/s" if lin else "rad/s",
                          "acceleration": "m/s^2" if lin else "rad/s^2", "jerk": "m/s^3" if lin else "rad/s^3",
                          "actuator": "1", "residual": "N" if lin else "N m"}.get(kind, "1")
        else:
            units[col] = other
    return units


def _grf_unit(component: str) -> str:
    """``f*`` force (N), ``p*`` point of application (m), ``m*``/``t*`` moment or torque (N m)."""
    return {"m": "N m", "t": "N m", "p": "m"}.get(component[:1], "N")


def grf_units(table_columns: list[str]) -> dict[str, str]:
    """Units of ground-reaction columns ``grf_<side>.<component>`` (``time`` left out)."""
    return {c: _grf_unit(c.rsplit(".", 1)[-1]) for c in table_columns if c != "time"}


def coordinate_units(model, names: list[str] | None = None) -> dict[str, str]:
    """Coordinate -> "m" (translational) or "rad"; ``names`` default: the model's independent ones."""
    names = list(model.independent) if names is None else names
    return {n: ("m" if model.coordinates[n].motion_type == "translational" else "rad") for n in names}


def generalized_force_units(table_columns: list[str]) -> dict[str, str]:
    """Units of an inverse-dynamics table: time (s), ``*_force`` (N), any other column (N m)."""
    return {c: ("s" if c == "time" else "N" if c.endswith("_force") else "N m") for c in table_columns}


def force_sharing_frame_units(table_columns: list[str]) -> dict[str, str]:
    """Units of a force_sharing frames table (cycle, phase, percent, time, joint moments, muscle
    lengths/velocities/force bounds/moment arms and their derivatives, EMG; angles otherwise)."""
    return {c: _frame_unit(c) for c in table_columns}


def _frame_unit(column: str) -> str:
    if column in ("cycle", "phase"):
        return "1"
    if column == "percent":
        return "%"
    if column == "time":
        return "s"
    if column.endswith("_moment"):
        return "N m"
    for suffix, unit in ((".lmt", "m"), (".vmt", "m/s"), (".f_min", "N"), (".f_max", "N"), ("_dlmt", "N/m")):
        if column.endswith(suffix):
            return unit
    if ".r." in column:
        return "m"
    if ".dr." in column:
        return "m/rad"
    if column.startswith("emg."):
        return "1"
    return "rad"


def gait_2d_units(table_columns: Iterable[str]) -> dict[str, str]:
    """Units of a 2D gait solution or reference table (the 2D model: pelvis_tx and pelvis_ty
    translate, every other coordinate rotates): time and ``*_s`` (s); ``*.fx/fy/fz`` (N);
    coordinates (rad or m) and their ``.speed``/``.acceleration``, also as ``ref.<coordinate>``;
    any other dotted column (activations, excitations, actuator controls) "1". ``table_columns``
    may be the table itself (a DataFrame iterates its column names)."""
    units = {}
    for c in table_columns:
        base = c.removeprefix("ref.").split(".")[0]
        linear = base in ("pelvis_tx", "pelvis_ty")
        if c == "time" or c.endswith("_s"):
            units[c] = "s"
        elif c.split(".")[-1] in ("fx", "fy", "fz"):
            units[c] = "N"
        elif c.endswith(".speed"):
            units[c] = "m/s" if linear else "rad/s"
        elif c.endswith(".acceleration"):
            units[c] = "m/s^2" if linear else "rad/s^2"
        elif "." in c.removeprefix("ref."):
            units[c] = "1"
        else:
            units[c] = "m" if linear else "rad"
    return units


def iteration_units(table_columns: Iterable[str]) -> dict[str, str]:
    """Units of an IOC iteration log or a GA evaluation log: ``*_s`` (s), ``rmse_hip/knee/ankle``
    (rad), ``rmse_grf_*`` (BW), everything else (weights, costs, counts, errors) "1"."""
    units = {}
    for c in table_columns:
        units[c] = "s" if c.endswith("_s") else "rad" if c.startswith("rmse_") and c[5:] in ("hip", "knee", "ankle") \
            else "BW" if c.startswith("rmse_grf") else "1"
    return units
