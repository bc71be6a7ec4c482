"""Units of gaitflow's table columns (OpenSim names, SI units), stamped into the Parquet metadata."""

from __future__ import annotations

__all__ = ["solution_units"]


def solution_units(table_columns: list[str], model, *, other: str = "1") -> dict[str, str]:  # noqa: ANN001 - OsimModel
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
            units[col] = {"m": "N m", "t": "N m", "p": "m"}.get(kind[:1], "N")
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
