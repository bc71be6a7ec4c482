"""Inverse kinematics on the subject01 walk with the gait10dof18musc model.

References: (1) OpenSim 4.6's InverseKinematicsTool run here on the same model, markers and
(unit) weights: coordinates must agree to 0.1 deg / 0.1 mm RMS and per-frame marker RMS error to
0.05 mm; (2) the OpenSim 3.x IK result shipped in data/ (unknown task weights): gaitflow's
weighted marker error at its own solution must be no worse than at OpenSim's coordinates by more
than 2 mm RMS in any frame (it is a least-squares optimum), and the coordinates are reported.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from gaitflow.errors import DataError
from gaitflow.io import read_storage, read_trc
from gaitflow.kinematics.ik import IKTasks, inverse_kinematics, read_ik_tasks
from gaitflow.model.coordinates import read_coordinate_motion_types
from gaitflow.model.osim import read_osim

DATA = Path(__file__).resolve().parents[3] / "data"
MODEL = DATA / "opensim_gait10dof18musc/moco/walk_gait1018_subject01.osim"
TRC = DATA / "opensim_subject01_walk/subject01_walk1.trc"


@pytest.fixture(scope="module")
def model():
    return read_osim(MODEL)


@pytest.fixture(scope="module")
def trial():
    markers = read_trc(TRC)
    return markers.time, {n: markers.positions[:, i] for i, n in enumerate(markers.names)}


@pytest.fixture(scope="module")
def ours(model, trial):
    return inverse_kinematics(model, trial[0], trial[1])


def _angle_or_length_rms(model, name: str, a: np.ndarray, b: np.ndarray) -> float:
    """RMS difference in deg (rotational) or mm (translational)."""
    scale = 1000.0 if model.coordinates[name].motion_type == "translational" else 180.0 / np.pi
    return float(np.sqrt(np.mean((a - b) ** 2)) * scale)


def test_matches_opensim_ik_tool(model, ours, tmp_path: Path, opensim_ref) -> None:
    out = opensim_ref("inverse_kinematics_tool", model=str(MODEL), markers=str(TRC), start=0.0, end=2.5,
                      results_dir=str(tmp_path))
    assert out["ok"]
    ref = read_storage(out["motion"], motion_types=read_coordinate_motion_types(MODEL)).data
    rms = {c: _angle_or_length_rms(model, c, ours.coordinates[c].to_numpy(), ref[c].to_numpy())
           for c in model.independent}
    assert max(rms.values()) < 0.1, rms
    errors = read_storage(out["errors"]).data
    assert np.abs(ours.marker_rms - errors["marker_error_RMS"].to_numpy()).max() < 5e-5
    assert ours.converged.all()


def test_no_worse_than_shipped_opensim_result(model, ours, trial) -> None:
    ref = read_storage(DATA / "opensim_gait10dof18musc/reference/subject01_walk_IK.mot",
                       motion_types=read_coordinate_motion_types(MODEL)).data
    pm = model.pin_model
    data = pm.createData()
    ids = [pm.getFrameId(m, pin.OP_FRAME) for m in ours.markers_used]
    target = np.stack([trial[1][m] for m in ours.markers_used], axis=1)
    theirs_rms = []
    for f in range(len(ref)):
        pin.framesForwardKinematics(pm, data, model.q_pin(ref.loc[f, model.independent].to_numpy(dtype=float)))
        err = np.linalg.norm(np.array([data.oMf[i].translation for i in ids]) - target[f], axis=1)
        theirs_rms.append(np.sqrt(np.mean(err**2)))
    theirs_rms = np.array(theirs_rms)
    assert (ours.marker_rms <= theirs_rms + 2e-3).all()
    assert ours.marker_rms.mean() <= theirs_rms.mean()
    rms = {c: _angle_or_length_rms(model, c, ours.coordinates[c].to_numpy(), ref[c].to_numpy())
           for c in model.independent}
    # different (unknown) task weights in the 3.x run: knees and ankles agree closely, the planar
    # model's pelvis/hip/lumbar absorb the out-of-plane marker error differently
    for joint in ("knee_angle_r", "knee_angle_l", "ankle_angle_r", "ankle_angle_l"):
        assert rms[joint] < 2.0, rms


def test_weights_from_setup_file(model) -> None:
    tasks = read_ik_tasks(DATA / "opensim_gait2354/subject01_Setup_IK.xml", model)
    assert tasks.marker_weights["R.ASIS"] == 10.0 and tasks.marker_weights["Top.Head"] == 0.1
    assert "subtalar_angle_r" not in tasks.coordinate_tasks  # not a coordinate of this model


def test_exact_recovery_of_a_known_pose(model) -> None:
    """Markers generated from a known pose (within bounds) are fitted back to that pose."""
    rng = np.random.default_rng(2)
    q_true = model.default_q() + rng.uniform(-0.3, 0.3, len(model.independent))
    pm = model.pin_model
    data = pm.createData()
    pin.framesForwardKinematics(pm, data, model.q_pin(q_true))
    markers = {m: data.oMf[pm.getFrameId(m, pin.OP_FRAME)].translation[None, :] for m in model.markers}
    res = inverse_kinematics(model, np.array([0.0]), markers)
    np.testing.assert_allclose(res.coordinates[model.independent].to_numpy()[0], q_true, atol=1e-7)
    assert res.marker_rms[0] < 1e-9


def test_missing_markers_are_skipped_and_no_common_marker_is_an_error(model, trial) -> None:
    time, markers = trial
    holed = dict(markers)
    holed["R.ASIS"] = markers["R.ASIS"].copy()
    holed["R.ASIS"][3:5] = np.nan
    res = inverse_kinematics(model, time[:8], {k: v[:8] for k, v in holed.items()})
    assert res.converged.all()
    with pytest.raises(DataError, match="no marker is both in the trial and on the model"):
        inverse_kinematics(model, time[:2], {"X": np.zeros((2, 3))}, IKTasks())
