"""Files gaitflow writes open in OpenSim 4.6 (the independent reference) with the same numbers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gaitflow.io import read_storage, read_trc, write_storage, write_trc
from gaitflow.model.coordinates import read_coordinate_motion_types

osim = pytest.importorskip("opensim", reason="OpenSim 4.6 (pip install opensim) is the test-only reference")

DATA = Path(__file__).resolve().parents[2] / "data"


def test_sto_export_reads_in_opensim(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    frame = pd.DataFrame({"time": np.linspace(0, 1, 11), "knee_angle_r": rng.uniform(-1, 0, 11),
                          "pelvis_tx": rng.uniform(0, 2, 11), "soleus_r.activation": rng.uniform(0, 1, 11)})
    path = tmp_path / "out.sto"
    write_storage(path, frame, name="gaitflow_test")
    table = osim.TimeSeriesTable(str(path))
    assert list(table.getColumnLabels()) == ["knee_angle_r", "pelvis_tx", "soleus_r.activation"]
    assert table.getNumRows() == 11
    values = np.array([[table.getRowAtIndex(i)[j] for j in range(3)] for i in range(11)])
    np.testing.assert_allclose(values, frame.iloc[:, 1:].to_numpy(), rtol=1e-9)


def test_mot_in_degrees_matches_opensim_conversion(tmp_path: Path) -> None:
    """Write an IK result in degrees; OpenSim's own Storage converts rotational columns back."""
    model_path = DATA / "opensim_gait10dof18musc/moco/walk_gait1018_subject01.osim"
    types = read_coordinate_motion_types(model_path)
    ik = read_storage(DATA / "opensim_gait10dof18musc/reference/subject01_walk_IK.mot", motion_types=types)
    path = tmp_path / "ik.mot"
    write_storage(path, ik.data, name="ik", in_degrees=True, motion_types=types)
    model = osim.Model(str(model_path))
    model.initSystem()
    storage = osim.Storage(str(path))
    assert storage.isInDegrees()
    model.getSimbodyEngine().convertDegreesToRadians(storage)
    array = storage.getColumnLabels()
    labels = [array.get(i) for i in range(array.getSize())]
    for name in ("knee_angle_r", "pelvis_tx", "hip_flexion_l"):
        column = osim.ArrayDouble()
        storage.getDataColumn(name, column)
        got = np.array([column.get(i) for i in range(column.getSize())])
        np.testing.assert_allclose(got, ik.data[name].to_numpy(), atol=1e-9, err_msg=name)
    assert "time" in labels


def test_trc_export_reads_in_opensim(tmp_path: Path) -> None:
    markers = read_trc(DATA / "opensim_subject01_walk/subject01_walk1.trc")
    path = tmp_path / "markers.trc"
    write_trc(path, markers, units="mm")
    table = osim.TimeSeriesTableVec3(str(path))
    assert table.getNumRows() == 151 and table.getNumColumns() == 41
    first = table.getRowAtIndex(0)[0]
    np.testing.assert_allclose([first.get(i) for i in range(3)], markers.positions[0, 0] * 1000.0, rtol=1e-9)
