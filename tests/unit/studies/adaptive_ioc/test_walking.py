"""The four identified walking cost terms against hand computations (Pinocchio kinematics, the
numpy contact law) on a known trajectory: the Moco 2D walking reference on the 2D model; the
signal errors and the cost vector's quadrature by hand."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pandas as pd
import pinocchio as pin
import pytest

from gaitflow.io import ground_reactions, read_external_loads, read_storage
from gaitflow.model.osim import read_osim
from gaitflow.ocp.contact import half_space_plane, read_smooth_contacts, sphere_half_space_force
from gaitflow.ocp.gait import GaitModel
from gaitflow.ocp.problems import reference_on_mesh
from gaitflow.studies.adaptive_ioc.walking import GRAVITY, WalkingTask, signal_errors, walking_terms

DATA = Path(__file__).resolve().parents[4] / "data/opensim_moco_2d_walking"
LEG = 0.87


@pytest.fixture(scope="module")
def setup():
    model = read_osim(DATA / "2D_gait.osim")
    contacts = read_smooth_contacts(DATA / "2D_gait.osim")
    gait = GaitModel(model, contacts, {})
    coords = read_storage(DATA / "referenceCoordinates.sto").data
    grf = ground_reactions(read_external_loads(DATA / "referenceGRF.xml"), read_storage(DATA / "referenceGRF.sto"))
    ref = reference_on_mesh(coords, grf, list(model.independent), 14, float(coords["time"].iloc[-1]))
    nq = gait.nq
    q, qd, qdd = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("qdd", nq)
    phi = walking_terms(LEG)(gait, {"q": q, "qd": qd}, {"qdd": qdd})
    fn = ca.Function("phi", [q, qd, qdd], [ca.vertcat(*phi)])
    return model, contacts, ref, fn


def _hand_terms(model, contacts, q, qd, eps=1e-6):
    pm = model.pin_model
    data = pm.createData()
    qp, vp, _ = model.q_pin_motion(q, qd, np.zeros_like(q))
    pin.forwardKinematics(pm, data, qp, vp)
    pin.updateFramePlacements(pm, data)
    mass = model.total_mass
    # 1: torso angle from upright (planar: pelvis tilt + lumbar extension, both about z)
    i = model.independent
    theta = q[i.index("pelvis_tilt")] + q[i.index("lumbar")]
    # contact forces per foot from the numpy force law at Pinocchio's sphere states
    force = {"l": np.zeros(3), "r": np.zeros(3)}
    vx = {"l": [], "r": []}
    xs = {}
    for c in contacts.values():
        sphere = model.contact_spheres[c.sphere]
        fid = pm.getFrameId(c.sphere)
        pos = data.oMf[fid].translation.copy()
        vel = pin.getFrameVelocity(pm, data, fid, pin.LOCAL_WORLD_ALIGNED)
        point, normal = half_space_plane(model.contact_half_spaces[c.half_space])
        f, _ = sphere_half_space_force(pos, vel.linear, sphere.radius, point, normal, c.parameters,
                                       sphere_angular_velocity=vel.angular, friction_smoothing=1e-4, backend="numpy")
        side = sphere.body[-1]
        force[side] += np.asarray(f)
        vx[side].append(vel.linear[0])
        xs[c.sphere] = pos[0]
    acc = (force["l"] + force["r"]) / mass + np.asarray(model.gravity)
    sliding = sum((force[s][1] / (mass * GRAVITY) * np.mean(vx[s]) / np.sqrt(LEG * GRAVITY)) ** 2 for s in "lr")
    com = pin.centerOfMass(pm, data, qp)
    lead = (xs["front_l"] + xs["front_r"] + np.sqrt((xs["front_l"] - xs["front_r"]) ** 2 + eps)) / 2
    trail = (xs["heel_l"] + xs["heel_r"] - np.sqrt((xs["heel_l"] - xs["heel_r"]) ** 2 + eps)) / 2
    bos = 10 * ((com[0] - (lead + trail) / 2) / LEG) ** 2
    return np.array([10 * theta**2, np.sum(acc[:2] ** 2) / GRAVITY**2, 1e2 * sliding, bos]), force


def test_cost_terms_match_hand_values_on_the_reference(setup) -> None:
    model, contacts, ref, fn = setup
    loaded = 0
    for k in range(ref["q"].shape[1]):
        q, qd, qdd = ref["q"][:, k], ref["qd"][:, k], ref["qdd"][:, k]
        got = np.array(fn(q, qd, qdd)).ravel()
        hand, force = _hand_terms(model, contacts, q, qd)
        np.testing.assert_allclose(got, hand, rtol=1e-9, atol=1e-12)
        loaded += (force["l"][1] > 50) + (force["r"][1] > 50)
    assert loaded > 5  # the trajectory does load the feet (the contact terms are exercised)


def test_trunk_angle_and_base_of_support_at_a_chosen_pose(setup) -> None:
    """Pelvis tilt 0.1 rad, lumbar -0.3 rad: theta = -0.2 rad -> phi_1 = 10 * 0.04; feet in the air
    (pelvis high): no ground reaction, so |a_CoM / g| = 1 and no sliding cost."""
    model, contacts, _, fn = setup
    i = model.independent
    q = np.zeros(len(i))
    q[i.index("pelvis_ty")] = 1.5
    q[i.index("pelvis_tilt")], q[i.index("lumbar")] = 0.1, -0.3
    qd = np.zeros_like(q)
    qd[i.index("pelvis_tx")] = 1.0
    got = np.array(fn(q, qd, np.zeros_like(q))).ravel()
    assert got[0] == pytest.approx(10 * 0.2**2, rel=1e-12)
    assert got[1] == pytest.approx(1.0, abs=1e-12)
    assert got[2] == pytest.approx(0.0, abs=1e-20)
    hand, _ = _hand_terms(model, contacts, q, qd)
    assert got[3] == pytest.approx(hand[3], rel=1e-12)


def test_signal_errors_by_hand() -> None:
    a = pd.DataFrame({s: np.linspace(0, 1, 5) for s in ("hip", "knee", "ankle", "grf_x", "grf_y")})
    b = a.copy()
    b["knee"] = b["knee"] + 0.1  # constant offset: RMSE 0.1, r = 1
    b["grf_y"] = b["grf_y"][::-1].to_numpy()  # reversed: r = -1
    out = signal_errors(a, b)
    assert out["rmse_hip"] == 0 and out["rmse_knee"] == pytest.approx(0.1)
    assert out["r_knee"] == pytest.approx(1.0) and out["r_grf_y"] == pytest.approx(-1.0)
    assert out["rmse_grf_y"] == pytest.approx(np.sqrt(np.mean((np.linspace(0, 1, 5) - np.linspace(1, 0, 5)) ** 2)))
    assert out["rmse_sum"] == pytest.approx(out["rmse_knee"] + out["rmse_grf_y"])


def test_task_distance() -> None:
    assert WalkingTask(60.0, 0.9, 1.2, 0.5).distance == pytest.approx(0.6)


def test_tracking_terms_are_in_degrees_centimetres_and_newtons() -> None:
    """c_t = w_k |q - q_ref|^2 with rotations in deg and translations in cm, + w_f |GRF - GRF_ref|^2
    in N, divided by the distance d. The objective is quadratic in the reference, so for a constant
    offset delta of one reference signal f(+delta) + f(-delta) - 2 f(0) = 2 w s^2 delta^2 T / d
    exactly (cross terms cancel; the quadrature integrates a constant to T), whatever the motion."""
    from gaitflow.studies.adaptive_ioc.participants import load_participant
    from gaitflow.studies.adaptive_ioc.walking import build_walking_ioc

    task = WalkingTask(62.0, LEG, 1.2, 0.5)
    part = load_participant(DATA / "2D_gait.osim", task, surrogate_samples=60, surrogate_order=2)
    ioc = build_walking_ioc(part.model, part.contacts, part.muscles, part.surrogates, task, n_intervals=3)
    coords = read_storage(DATA / "referenceCoordinates.sto").data
    grf = ground_reactions(read_external_loads(DATA / "referenceGRF.xml"), read_storage(DATA / "referenceGRF.sto"))
    ref = reference_on_mesh(coords, grf, ioc.problem.coordinates, 3, task.final_time)
    nm = len(ioc.problem.muscles)
    guess = {"q": ref["q"], "qd": ref["qd"], "qdd": ref["qdd"], "a": np.full(nm, 0.2), "e": np.full(nm, 0.3)}
    base = {"q": ref["q"], "grf": ref["grf"]}
    d, delta = task.distance, 0.01
    names = ioc.problem.coordinates

    def second_difference(key: str, row: int, delta: float = delta) -> float:
        values = []
        for sign in (1.0, -1.0, 0.0):
            shifted = {k: v.copy() for k, v in base.items()}
            shifted[key][row] += sign * delta
            values.append(ioc.ocp.objective(ioc.parameters("track", reference=shifted), guess))
        return values[0] + values[1] - 2 * values[2]

    for name, scale in (("knee_angle_r", 180 / np.pi), ("pelvis_ty", 100.0)):
        expected = 2 * ioc.w_k * scale**2 * delta**2 * task.final_time / d
        assert second_difference("q", names.index(name)) == pytest.approx(expected, rel=1e-8), name
    expected = 2 * ioc.w_f * 1.0**2 * task.final_time / d  # GRF in N: 1 N offset
    assert second_difference("grf", 1, 1.0) == pytest.approx(expected, rel=1e-8)
