"""CasADi dynamics generated from Pinocchio held against Pinocchio itself (random states, 1e-9)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from gaitflow.model.osim import read_osim
from gaitflow.symbolic.dynamics import SymbolicModel, center_of_mass, frame_placements, rnea, world_force_to_local
from tests.models import SHIPPED_MODELS

MODELS = SHIPPED_MODELS


@pytest.fixture(scope="module", params=sorted(MODELS))
def model(request):
    return read_osim(MODELS[request.param])


@pytest.fixture(scope="module")
def functions(model):
    pm = model.pin_model
    q, v, a = (ca.SX.sym(n, pm.nq) for n in "qva")
    feet = [b for b in ("calcn_r", "calcn_l") if b in model.body_placements]
    forces = {b: (ca.SX.sym(f"F_{b}", 3), ca.SX.sym(f"p_{b}", 3)) for b in feet}
    placements = _joint_placements_sym(pm, q)
    fext = {}
    for b, (force, point) in forces.items():
        jid = model.body_placements[b][0]
        fext[jid] = world_force_to_local(placements[jid], force, point)
    extra = [x for b in feet for x in forces[b]]
    tau = ca.Function("rnea", [q, v, a, *extra], [rnea(pm, q, v, a, fext)])
    markers = list(model.markers) + list(model.contact_spheres)  # every OP_FRAME
    frames = frame_placements(pm, q, markers)
    fk = ca.Function("fk", [q], [ca.horzcat(*[frames[m].translation for m in markers])])
    com = ca.Function("com", [q], [center_of_mass(pm, q)])
    return tau, fk, com, feet, markers


def _joint_placements_sym(pm, q):
    from gaitflow.symbolic.dynamics import joint_placements

    return joint_placements(pm, q)


def test_rnea_with_and_without_external_forces(model, functions) -> None:
    tau, _, _, feet, _ = functions
    pm = model.pin_model
    data = pm.createData()
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v, a = rng.uniform(-1, 1, pm.nq), rng.uniform(-2, 2, pm.nv), rng.uniform(-5, 5, pm.nv)
        loads = [(rng.uniform(-200, 800, 3), rng.uniform(-1, 1, 3)) for _ in feet]
        fext = pin.StdVec_Force()
        for _ in range(pm.njoints):
            fext.append(pin.Force.Zero())
        pin.forwardKinematics(pm, data, q)
        for b, (force, point) in zip(feet, loads, strict=True):
            jid = model.body_placements[b][0]
            fext[jid] = fext[jid] + data.oMi[jid].actInv(pin.Force(force, np.cross(point, force)))
        ref = pin.rnea(pm, data, q, v, a, fext)
        args = [x for pair in loads for x in pair]
        got = np.array(tau(q, v, a, *args)).ravel()
        np.testing.assert_allclose(got, ref, atol=1e-9 * max(1.0, np.abs(ref).max()))
        if not feet:
            continue
        zero = [np.zeros(3)] * (2 * len(feet))
        np.testing.assert_allclose(np.array(tau(q, v, a, *zero)).ravel(), pin.rnea(pm, data, q, v, a), atol=1e-9 * 1e3)


def test_frames_and_com(model, functions) -> None:
    _, fk, com, _, markers = functions
    pm = model.pin_model
    data = pm.createData()
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(-1, 1, pm.nq)
        pin.framesForwardKinematics(pm, data, q)
        if markers:  # the armless 18-muscle model has neither markers nor contact spheres
            ref = np.column_stack([data.oMf[pm.getFrameId(m, pin.OP_FRAME)].translation for m in markers])
            np.testing.assert_allclose(np.array(fk(q)), ref, atol=1e-9)
        np.testing.assert_allclose(np.array(com(q)).ravel(), pin.centerOfMass(pm, data, q), atol=1e-9)


def test_symbolic_model_inverse_dynamics_matches_numeric_map() -> None:
    """Through the coordinate map (walker knee polynomials, patella coupler): J^T RNEA in CasADi
    equals the numeric q_pin_motion + pin.rnea + Jacobian path."""
    model = read_osim(MODELS["rajagopal"])
    sym = SymbolicModel(model)
    q, qd, qdd = (ca.SX.sym(n, sym.nq) for n in ("q", "qd", "qdd"))
    f = ca.Function("id", [q, qd, qdd], [sym.inverse_dynamics(q, qd, qdd)])
    rng = np.random.default_rng(2)
    pm = model.pin_model
    data = pm.createData()
    for _ in range(3):
        x = model.default_q() + rng.uniform(-0.3, 0.3, sym.nq)
        xd, xdd = rng.uniform(-2, 2, sym.nq), rng.uniform(-5, 5, sym.nq)
        qp, vp, ap = model.q_pin_motion(x, xd, xdd)
        ref = model.q_pin_jacobian(x).T @ pin.rnea(pm, data, qp, vp, ap)
        np.testing.assert_allclose(np.array(f(x, xd, xdd)).ravel(), ref, atol=1e-9 * np.abs(ref).max())
