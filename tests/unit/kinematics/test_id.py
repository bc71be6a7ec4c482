"""Inverse dynamics against OpenSim's ID result and against virtual work through the coordinate map."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest

from gaitflow.errors import DataError
from gaitflow.io import ground_reactions, read_external_loads, read_storage
from gaitflow.kinematics.id import generalized_force_names, inverse_dynamics, root_coordinates
from gaitflow.model.osim import read_osim
from gaitflow.signal import resample_frame

DATA = Path(__file__).resolve().parents[3] / "data"
RAJAGOPAL = DATA / "opensim_rajagopal_walk"


@pytest.fixture(scope="module")
def rajagopal():
    return read_osim(RAJAGOPAL / "subject_walk_scaled.osim")


@pytest.fixture(scope="module")
def walk(rajagopal):
    coords = read_storage(RAJAGOPAL / "coordinates.sto").data
    # the MTP joints are pins in this model but were not tracked (OpenSim held them at 0)
    coords["mtp_angle_r"] = 0.0
    coords["mtp_angle_l"] = 0.0
    loads = read_external_loads(RAJAGOPAL / "grf_walk.xml")
    grf = ground_reactions(loads, read_storage(RAJAGOPAL / "grf_walk.mot"))
    bodies = grf.attrs["applied_to_body"]
    grf = resample_frame(grf, coords["time"].to_numpy(), kind="linear")
    return coords, grf, bodies


def test_rajagopal_walk_matches_opensim_id(rajagopal, walk) -> None:
    """id_walk.sto (OpenSim) from the same RRA coordinates and GRF. The RRA coordinates are already
    smooth at 1 kHz, so no extra filtering. OpenSim reports knee_angle_*_beta_force separately;
    gaitflow folds it into the knee (d beta / d knee = 1). Measured RMS (N m), trimmed 0.1 s at each
    end: hip flexion 2.6, hip adduction 1.2, knee 1.3-1.6, ankle 0.3-0.4; target < 5."""
    coords, grf, bodies = walk
    result = inverse_dynamics(rajagopal, coords, grf, bodies, lowpass_hz=None)
    ref = read_storage(RAJAGOPAL / "id_walk.sto").data
    inner = slice(100, -100)
    rms = {}
    for side in ("r", "l"):
        for name in (f"hip_flexion_{side}", f"hip_adduction_{side}", f"hip_rotation_{side}", f"knee_angle_{side}",
                     f"ankle_angle_{side}"):
            ours = result.forces[f"{name}_moment"].to_numpy()
            theirs = ref[f"{name}_moment"].to_numpy()
            if name.startswith("knee"):
                theirs = theirs + ref[f"{name}_beta_force"].to_numpy()
            rms[name] = float(np.sqrt(np.mean((ours - theirs)[inner] ** 2)))
    assert max(rms.values()) < 5.0, rms
    assert list(result.residuals.columns) == ["time", "pelvis_tilt_moment", "pelvis_list_moment",
                                              "pelvis_rotation_moment", "pelvis_tx_force", "pelvis_ty_force",
                                              "pelvis_tz_force"]


def test_static_forces_are_the_gradient_of_potential_energy(rajagopal) -> None:
    """At rest without external loads, tau(q) = dU/dq with U the gravitational potential energy of
    the Pinocchio configuration q_pin(q): virtual work through the coupled/spline map."""
    pm = rajagopal.pin_model
    data = pm.createData()
    rng = np.random.default_rng(4)
    q = rajagopal.default_q() + rng.uniform(-0.2, 0.2, len(rajagopal.independent))
    frame = pd.DataFrame(np.tile(q, (7, 1)), columns=rajagopal.independent)
    frame.insert(0, "time", np.arange(7) * 0.01)
    tau = inverse_dynamics(rajagopal, frame, lowpass_hz=None).forces.iloc[3, 1:].to_numpy()

    def energy(qi: np.ndarray) -> float:
        return float(pin.computePotentialEnergy(pm, data, rajagopal.q_pin(qi)))

    h = 1e-6
    grad = np.array([(energy(q + h * e) - energy(q - h * e)) / (2 * h) for e in np.eye(len(q))])
    np.testing.assert_allclose(tau, grad, atol=1e-6 * max(1.0, np.abs(grad).max()))


def test_names_and_roots(rajagopal) -> None:
    names = generalized_force_names(rajagopal)
    assert "pelvis_tx_force" in names and "knee_angle_r_moment" in names
    assert "knee_angle_r_beta_moment" not in names  # coupled: folded into the knee
    assert root_coordinates(rajagopal)[:3] == ["pelvis_tilt", "pelvis_list", "pelvis_rotation"]


def test_bad_inputs(rajagopal, walk) -> None:
    coords, grf, bodies = walk
    with pytest.raises(DataError, match="lacks model coordinates .*knee_angle_r"):
        inverse_dynamics(rajagopal, coords.drop(columns="knee_angle_r"), lowpass_hz=None)
    with pytest.raises(DataError, match="applied to 'nobody'"):
        inverse_dynamics(rajagopal, coords, grf, {"grf_r": "nobody", "grf_l": "calcn_l"}, lowpass_hz=None)
