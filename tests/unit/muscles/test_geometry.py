"""Muscle lengths and moment arms over the Rajagopal walk, against OpenSim's polynomial paths
(subject_walk_scaled_FunctionBasedPathSet.xml) and OpenSim's own GeometryPath lengths.

Measured (every 20th frame of coordinates.sto, 68 frames): median length RMS vs the polynomial
paths 0.12 mm; 75 of 80 muscles under 2 mm. The five outliers (ehl, fhl: 18-23 mm; edl 12 mm)
cross the MTP joint, which the polynomials ignore (fitted on ankle angle only); for them gaitflow
agrees with OpenSim's GeometryPath, so the difference is the polynomial's. Moment-arm signs
agree in > 98 % of frames where the polynomial's moment arm exceeds 2 mm.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitflow.io import read_storage
from gaitflow.model.osim import read_osim
from gaitflow.muscles.geometry import fit_surrogates, muscle_geometry, spanned_coordinates
from gaitflow.muscles.paths import read_muscle_paths, read_wrap_objects
from gaitflow.muscles.surrogates import read_function_based_paths

DATA = Path(__file__).resolve().parents[3] / "data/opensim_rajagopal_walk"
MODEL = DATA / "subject_walk_scaled.osim"
TOES = {"ehl_r", "ehl_l", "fhl_r", "fhl_l", "edl_r", "edl_l"}


@pytest.fixture(scope="module")
def setup():
    model = read_osim(MODEL)
    paths = read_muscle_paths(MODEL)
    wraps = read_wrap_objects(MODEL)
    coords = read_storage(DATA / "coordinates.sto").data.iloc[::20].reset_index(drop=True)
    coords["mtp_angle_r"] = 0.0
    coords["mtp_angle_l"] = 0.0
    return model, paths, wraps, coords


@pytest.fixture(scope="module")
def geometry(setup):
    model, paths, wraps, coords = setup
    return muscle_geometry(model, paths, wraps, coords)


def test_lengths_match_opensim_polynomial_paths(setup, geometry) -> None:
    _, _, _, coords = setup
    polys = read_function_based_paths(DATA / "subject_walk_scaled_FunctionBasedPathSet.xml")
    rms = {}
    for muscle, poly in polys.items():
        ref = poly(coords[poly.coordinates].to_numpy())
        rms[muscle] = float(np.sqrt(np.mean((geometry.lengths[muscle].to_numpy() - ref) ** 2)))
    ordinary = {m: v for m, v in rms.items() if m not in TOES}
    assert max(ordinary.values()) < 2e-3, sorted(ordinary.items(), key=lambda kv: -kv[1])[:5]
    assert float(np.median(list(rms.values()))) < 5e-4


def test_toe_muscles_match_opensim_geometry_path(setup, geometry, opensim_ref) -> None:
    model, _, _, coords = setup
    frames = [0, 20, 40, 60]
    states = [{"values": model.coordinate_values(coords.loc[f, model.independent].to_numpy(dtype=float))}
              for f in frames]
    ref = opensim_ref("muscle_lengths", model=str(MODEL), states=states, muscles=sorted(TOES))["lengths"]
    for k, f in enumerate(frames):
        for muscle in TOES:
            assert geometry.lengths.loc[f, muscle] == pytest.approx(ref[k][muscle], abs=1e-6), (muscle, f)


def test_moment_arm_signs_agree_with_polynomials(setup, geometry) -> None:
    _, _, _, coords = setup
    polys = read_function_based_paths(DATA / "subject_walk_scaled_FunctionBasedPathSet.xml")
    agree = []
    for muscle, poly in polys.items():
        ref = -poly.gradient(coords[poly.coordinates].to_numpy())
        for j, c in enumerate(poly.coordinates):
            big = np.abs(ref[:, j]) > 2e-3
            if big.any():
                ours = geometry.moment_arms[f"{muscle}.{c}"].to_numpy()[big]
                agree.append(np.mean(np.sign(ours) == np.sign(ref[big, j])))
    assert min(agree) > 0.98 and np.mean(agree) > 0.999


def test_spanned_coordinates(setup) -> None:
    model, paths, wraps, _ = setup
    assert spanned_coordinates(model, paths["soleus_r"], wraps) == ["ankle_angle_r"]
    assert spanned_coordinates(model, paths["recfem_r"], wraps) == [
        "hip_flexion_r", "hip_adduction_r", "hip_rotation_r", "knee_angle_r"]


def test_surrogate_fit_reproduces_geometry(setup) -> None:
    model, paths, wraps, coords = setup
    polys, errors = fit_surrogates(model, paths, wraps, coords.iloc[::4], muscles=["soleus_r", "bflh_r", "glmax1_r"],
                                   samples=80)
    assert (errors["length_rms_m"] < 1e-3).all(), errors
    assert (errors["moment_arm_rms_m"] < 2e-3).all(), errors
    assert polys["soleus_r"].coordinates == ["ankle_angle_r"]


def test_moment_arms_match_opensim(setup, geometry, opensim_ref) -> None:
    """OpenSim's computeMomentArm at four frames for muscles across hip, knee (walker knee + coupled
    patella) and ankle. OpenSim computes it from the path's generalized-force response with the
    coupler constraint enforced, so for the knee it is -dl/dq through the coordinate map, like
    gaitflow's. Measured: paths without wrap objects agree to 1.4e-10 m (recfem_r at the knee, through
    the patella's coupled beta, included); over wrap cylinders up to 1.5e-4 m (addlong_r: OpenSim
    differentiates its wrapped path with cached tangent points). Tolerances 1e-8 m and 5e-4 m."""
    model, paths, _, coords = setup
    pairs = [["recfem_r", "knee_angle_r"], ["recfem_r", "hip_flexion_r"], ["bflh_r", "knee_angle_r"],
             ["soleus_r", "ankle_angle_r"], ["glmax2_l", "hip_flexion_l"], ["vasint_l", "knee_angle_l"],
             ["gasmed_r", "knee_angle_r"], ["addlong_r", "hip_adduction_r"]]
    frames = [0, 25, 50, 67]
    states = [{"values": model.coordinate_values(coords.loc[f, model.independent].to_numpy(dtype=float))}
              for f in frames]
    ref = opensim_ref("moment_arms", model=str(MODEL), states=states, pairs=pairs)["moment_arms"]
    for k, f in enumerate(frames):
        for muscle, coordinate in pairs:
            ours = geometry.moment_arms.loc[f, f"{muscle}.{coordinate}"]
            tol = 5e-4 if paths[muscle].wraps else 1e-8
            assert ours == pytest.approx(ref[k][f"{muscle}.{coordinate}"], abs=tol), (muscle, coordinate, f)
