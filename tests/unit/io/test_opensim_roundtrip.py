"""Files gaitflow writes open in OpenSim 4.6 (the independent reference) with the same numbers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from gaitflow.io import read_storage, read_trc, write_storage, write_trc
from gaitflow.model.coordinates import read_coordinate_motion_types

DATA = Path(__file__).resolve().parents[3] / "data"


def test_sto_export_reads_in_opensim(tmp_path: Path, opensim_ref) -> None:
    rng = np.random.default_rng(0)
    frame = pd.DataFrame({"time": np.linspace(0, 1, 11), "knee_angle_r": rng.uniform(-1, 0, 11),
                          "pelvis_tx": rng.uniform(0, 2, 11), "soleus_r.activation": rng.uniform(0, 1, 11)})
    path = tmp_path / "out.sto"
    write_storage(path, frame, name="gaitflow_test")
    table = opensim_ref("read_table", path=str(path))
    assert table["labels"] == ["knee_angle_r", "pelvis_tx", "soleus_r.activation"]
    np.testing.assert_allclose(table["time"], frame["time"], rtol=1e-12)
    np.testing.assert_allclose(table["values"], frame.iloc[:, 1:].to_numpy(), rtol=1e-9)


def test_mot_in_degrees_matches_opensim_conversion(tmp_path: Path, opensim_ref) -> None:
    """Write an IK result in degrees; OpenSim's own Storage converts rotational columns back."""
    model_path = DATA / "opensim_gait10dof18musc/moco/walk_gait1018_subject01.osim"
    types = read_coordinate_motion_types(model_path)
    ik = read_storage(DATA / "opensim_gait10dof18musc/reference/subject01_walk_IK.mot", motion_types=types)
    path = tmp_path / "ik.mot"
    write_storage(path, ik.data, name="ik", in_degrees=True, motion_types=types)
    names = ["knee_angle_r", "pelvis_tx", "hip_flexion_l"]
    ref = opensim_ref("read_storage_in_radians", path=str(path), model=str(model_path), columns=names)
    assert ref["in_degrees"]
    for name in names:
        np.testing.assert_allclose(ref["columns"][name], ik.data[name].to_numpy(), atol=1e-9, err_msg=name)


def test_trc_export_reads_in_opensim(tmp_path: Path, opensim_ref) -> None:
    markers = read_trc(DATA / "opensim_subject01_walk/subject01_walk1.trc")
    path = tmp_path / "markers.trc"
    write_trc(path, markers, units="mm")
    ref = opensim_ref("read_trc", path=str(path))
    assert ref["rows"] == 151 and ref["columns"] == 41
    np.testing.assert_allclose(ref["first"], markers.positions[0, 0] * 1000.0, rtol=1e-9)
