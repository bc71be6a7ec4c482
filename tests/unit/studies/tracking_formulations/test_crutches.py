"""Orthoses and crutches (gaitflow.studies.tracking_formulations.crutches): welded bodies, crutch pose from markers, the
prescribed crutch load, and the synthetic lab trial re-imported through the ordinary readers."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pinocchio as pin
import pytest

from gaitflow.io import read_external_loads, read_storage, read_trc
from gaitflow.model.osim import body_fixed_xyz, read_osim
from gaitflow.studies.tracking_formulations import crutches as C
from tests.models import SHIPPED_MODELS

CRUTCHES = {"parent": "radius_{side}", "mass_kg": 0.6, "length_m": 0.85, "translation_m": [0.0, -0.24, 0.0],
            "rotation_deg": [0.0, 0.0, 15.0]}


@pytest.fixture(scope="module")
def rajagopal():
    return read_osim(SHIPPED_MODELS["rajagopal"])


def test_welded_crutches_add_mass_at_the_right_place(rajagopal) -> None:
    crutched = C.attach_rigid_bodies(rajagopal, C.crutch_bodies(CRUTCHES))
    assert crutched.total_mass == pytest.approx(rajagopal.total_mass + 1.2, abs=1e-12)
    assert crutched.independent == rajagopal.independent  # welds add no coordinates
    q = np.random.default_rng(2).uniform(-0.4, 0.4, len(rajagopal.independent))
    com0 = pin.centerOfMass(rajagopal.pin_model, rajagopal.pin_model.createData(), rajagopal.q_pin(q))
    com1 = pin.centerOfMass(crutched.pin_model, crutched.pin_model.createData(), crutched.q_pin(q))
    # hand computation: each crutch's COM = radius pose * handle pose * (0, -L/2, 0)
    parts = [rajagopal.total_mass * com0]
    for side in ("r", "l"):
        radius = C.body_pose_in_ground(rajagopal, q, f"radius_{side}")
        t = np.array(CRUTCHES["translation_m"], float)
        r = np.array(CRUTCHES["rotation_deg"], float)
        if side == "l":
            t[2], r[0], r[1] = -t[2], -r[0], -r[1]
        handle = pin.SE3(body_fixed_xyz(np.radians(r)), t)
        parts.append(0.6 * (radius * handle).act(np.array([0.0, -0.425, 0.0])))
        # the tip marker is where crutch_tips says the tip is
        tip_body, tip = C.crutch_tips(CRUTCHES)[C.CRUTCH_LOAD[side]]
        tip_world = C.body_pose_in_ground(crutched, q, tip_body).act(np.asarray(tip))
        marker = C.body_positions(crutched, q[None, :], [f"{tip_body}.tip"])[0, 0]
        np.testing.assert_allclose(marker, tip_world, atol=1e-12)
        np.testing.assert_allclose(tip_world, (radius * handle).act(np.array([0.0, -0.85, 0.0])), atol=1e-12)
    np.testing.assert_allclose(com1, sum(parts) / crutched.total_mass, atol=1e-12)


def test_orthoses_on_thigh_shank_foot(rajagopal) -> None:
    segments = [{"body": b, "mass_kg": 0.5, "com_m": [0, 0, 0], "inertia_kgm2": [0.01, 0.01, 0.01, 0, 0, 0]}
                for b in ("femur_r", "tibia_r", "calcn_r")]
    braced = C.attach_rigid_bodies(rajagopal, C.orthosis_bodies({"segments": segments}))
    assert braced.total_mass == pytest.approx(rajagopal.total_mass + 1.5)
    # welded with the anatomical frame: the orthosis frame is the segment frame at any pose
    q = np.random.default_rng(3).uniform(-0.4, 0.4, len(rajagopal.independent))
    for b in ("femur_r", "tibia_r", "calcn_r"):
        a, o = C.body_pose_in_ground(braced, q, b), C.body_pose_in_ground(braced, q, f"orthosis_{b}")
        np.testing.assert_allclose(o.homogeneous, a.homogeneous, atol=1e-12)


def test_crutch_pose_from_markers_recovers_a_known_pose() -> None:
    rng = np.random.default_rng(4)
    local = np.array([[0, 0, 0], [0, -0.85, 0], [0.06, 0, 0], [0, -0.4, 0.02]], float)
    true_r, true_t = body_fixed_xyz(np.radians([5, -10, 20])), np.array([0.01, -0.24, 0.02])
    n = 7
    parent_r = np.stack([pin.utils.rpyToMatrix(*rng.uniform(-1, 1, 3)) for _ in range(n)])
    parent_o = rng.normal(size=(n, 3))
    markers = np.stack([(parent_r[f] @ (true_r @ local.T + true_t[:, None])).T + parent_o[f] for f in range(n)])
    rot, trans = C.estimate_crutch_pose(parent_r, parent_o, markers, local)
    np.testing.assert_allclose(rot, true_r, atol=1e-12)
    np.testing.assert_allclose(trans, true_t, atol=1e-12)


def test_crutch_load_during_the_opposite_swing() -> None:
    t = np.linspace(0, 1, 1001)
    loads = C.crutch_load_profile(t, {"l": [(0.2, 0.6)], "r": [(float("-inf"), 0.1)]}, 800.0, 0.1, ramp_s=0.05)
    fy_r, fy_l = loads["r"][1], loads["l"][1]
    assert fy_r[(t > 0.25) & (t < 0.55)] == pytest.approx(80.0)  # left swings -> right crutch
    assert (fy_r[(t < 0.2) | (t > 0.6)] == 0).all()
    assert fy_r[np.searchsorted(t, 0.225)] == pytest.approx(40.0)  # half-way up the smooth ramp
    assert fy_l[t < 0.05] == pytest.approx(80.0) and (fy_l[t >= 0.1] == 0).all()
    assert (loads["r"][[0, 2]] == 0).all()


def test_lab_trial_reimports_through_the_ordinary_readers(tmp_path) -> None:
    rng = np.random.default_rng(5)
    n, rate = 21, 100.0
    t = np.arange(n) / rate
    markers = pd.DataFrame({"time": t, **{f"M{k}.{a}": rng.normal(size=n) for k in range(3) for a in "xyz"}})
    reactions = pd.DataFrame({"time": t})
    points = {"grf_r": np.array([0.8, 0.0, 0.1]), "grf_l": np.array([0.3, 0.0, -0.1])}
    for side in ("r", "l"):
        reactions[f"grf_{side}.fx"] = rng.normal(0, 30, n)
        reactions[f"grf_{side}.fy"] = np.where(np.arange(n) < 5, 0.0, rng.uniform(100, 800, n))  # unloaded start
        reactions[f"grf_{side}.fz"] = rng.normal(0, 30, n)
        for a in "xyz":
            reactions[f"grf_{side}.m{a}"] = rng.normal(0, 20, n)
        reactions[f"grf_crutch_{side}.fx"] = 0.0
        reactions[f"grf_crutch_{side}.fy"] = rng.uniform(0, 80, n)
        reactions[f"grf_crutch_{side}.fz"] = 0.0
        points[f"grf_crutch_{side}"] = rng.normal(size=(n, 3))
    paths = C.write_lab_trial(tmp_path / "trial", markers, reactions, points, rate)
    # the ordinary readers
    trc = read_trc(paths["markers"])
    assert trc.names == ["M0", "M1", "M2"] and trc.units_in_file == "mm" and trc.rate_hz == rate
    np.testing.assert_allclose(trc.to_frame()[markers.columns].to_numpy(), markers.to_numpy(), atol=1e-12)
    loads = read_external_loads(paths["loads"])
    assert {f.applied_to_body for f in loads.forces} == {"calcn_r", "calcn_l", "crutch_right", "crutch_left"}
    assert read_storage(paths["grf"]).data.shape == (n, 1 + 4 * 9)
    table, bodies = C.read_lab_trial(paths["markers"], paths["grf"], paths["loads"])
    assert bodies == {"grf_r": "calcn_r", "grf_l": "calcn_l",
                      "grf_crutch_r": "crutch_right", "grf_crutch_l": "crutch_left"}
    for side in ("r", "l"):
        p = f"grf_{side}"
        f = table[[f"{p}.f{a}" for a in "xyz"]].to_numpy()
        cop = table[[f"{p}.p{a}" for a in "xyz"]].to_numpy()
        tq = table[[f"{p}.m{a}" for a in "xyz"]].to_numpy()
        np.testing.assert_allclose(f, reactions[[f"{p}.f{a}" for a in "xyz"]].to_numpy(), atol=1e-9)
        loaded = f[:, 1] > 20
        np.testing.assert_allclose(cop[loaded, 1], 0.0, atol=1e-12)  # COP on the floor
        np.testing.assert_allclose(tq[loaded][:, [0, 2]], 0.0, atol=1e-9)  # free torque about vertical only
        # same wrench: (cop - p_ref) x F + T = M about the reference point
        moment = np.cross(cop - points[p], f) + tq
        np.testing.assert_allclose(moment, reactions[[f"{p}.m{a}" for a in "xyz"]].to_numpy(), atol=1e-8)
        c = f"grf_crutch_{side}"
        np.testing.assert_allclose(table[[f"{c}.p{a}" for a in "xyz"]].to_numpy(), points[c], atol=1e-12)
