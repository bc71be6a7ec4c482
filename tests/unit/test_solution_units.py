"""Column units of solution tables (one function for the engine stages and tracking_formulations)."""

from __future__ import annotations

from pathlib import Path

from gaitflow.model.osim import read_osim
from gaitflow.units import solution_units

MODEL = read_osim(Path(__file__).resolve().parents[2] / "data/opensim_moco_2d_walking/2D_gait.osim")


def test_every_kind_of_column() -> None:
    columns = ["time", "pelvis_tx", "knee_angle_r", "knee_angle_r.speed", "pelvis_ty.acceleration", "lumbar.jerk",
               "lumbar.actuator", "pelvis_tilt.residual", "pelvis_tx.residual", "grf_r.fy", "grf_l.mz", "grf_l.px",
               "exp.knee_angle_r", "ref.grf_r.fx", "crutch_r_force", "crutch_r_moment", "vasti_r.activation", "RASI.x"]
    units = solution_units(columns, MODEL)
    assert units == {
        "time": "s", "pelvis_tx": "m", "knee_angle_r": "rad", "knee_angle_r.speed": "rad/s",
        "pelvis_ty.acceleration": "m/s^2", "lumbar.jerk": "rad/s^3", "lumbar.actuator": "1",
        "pelvis_tilt.residual": "N m", "pelvis_tx.residual": "N", "grf_r.fy": "N", "grf_l.mz": "N m", "grf_l.px": "m",
        "exp.knee_angle_r": "rad", "ref.grf_r.fx": "N", "crutch_r_force": "N", "crutch_r_moment": "N m",
        "vasti_r.activation": "1", "RASI.x": "1"}
    assert solution_units(["RASI.x", "exp.RASI.y"], MODEL, other="m") == {"RASI.x": "m", "exp.RASI.y": "m"}
