"""Rules scale_model, inverse_kinematics and inverse_dynamics for one subject, through Snakemake."""

from __future__ import annotations

import numpy as np
import pytest

from gaitflow.io import read_parquet
from gaitflow.model.osim import load_model
from tests.workflow_copy import Workflow

pytestmark = pytest.mark.snakemake


def test_subject01_model_ik_id(small_workflow: Workflow) -> None:
    root = small_workflow.root
    small_workflow.snakemake("results/kinematics/adaptive_ioc/subject01/id.parquet")
    model = load_model(root / "results/model/adaptive_ioc/subject01/model.json")
    assert model.total_mass == pytest.approx(72.6, rel=1e-9)

    ik, ik_meta = read_parquet(root / "results/kinematics/adaptive_ioc/subject01/ik.parquet")
    assert ik_meta["source"] == "markers" and ik_meta["units"]["knee_angle_r"] == "rad"
    assert list(ik.columns[1:11]) == model.independent
    # planar 10-DoF model on 3D markers: OpenSim 4.6 reaches 28.9 mm mean RMS on this trial
    assert 0.02 < ik["marker_error_rms"].mean() < 0.04
    assert ik_meta["solver"]["frames_not_converged"] == 0

    forces, id_meta = read_parquet(root / "results/kinematics/adaptive_ioc/subject01/id.parquet")
    assert id_meta["units"]["knee_angle_r_moment"] == "N m" and id_meta["units"]["pelvis_ty_force"] == "N"
    assert np.isfinite(forces.drop(columns="time").to_numpy()).all()
    residuals, res_meta = read_parquet(root / "results/kinematics/adaptive_ioc/subject01/residuals.parquet")
    assert list(residuals.columns) == ["time", "pelvis_tilt_moment", "pelvis_tx_force", "pelvis_ty_force"]
    # the vertical residual is far below body weight (the force plates carry the subject)
    assert res_meta["residual_rms"]["pelvis_ty_force"] < 0.25 * 72.6 * 9.81


def test_ceinms_ik_comes_from_the_supplied_coordinates(small_workflow: Workflow) -> None:
    root = small_workflow.root
    small_workflow.snakemake("results/kinematics/force_sharing/ceinms_s06/ik.parquet")
    ik, meta = read_parquet(root / "results/kinematics/force_sharing/ceinms_s06/ik.parquet")
    trial, _ = read_parquet(root / "results/preprocess/force_sharing/ceinms_s06/trial.parquet")
    assert meta["source"].startswith("coordinates_file")
    np.testing.assert_array_equal(ik["hip_flexion_r"].to_numpy(), trial["hip_flexion_r"].to_numpy())
