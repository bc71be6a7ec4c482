"""Passive joint torques in the adaptive-IOC study's 2D gait OCP (dynamics residual and the fixed
cost term, by hand) and the study's config mapping of them onto both sides."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitflow.errors import ModelError
from gaitflow.model.passive import mapped_torque, read_expression_forces
from gaitflow.studies.adaptive_ioc.participants import load_participant, passive_joint_torques
from gaitflow.studies.adaptive_ioc.walking import GRAVITY, WalkingTask, build_walking_ioc

DATA = Path(__file__).resolve().parents[4] / "data"
RAJAGOPAL_FORCES = DATA / "opensim_rajagopal_walk/subject_walk_scaled_ExpressionBasedCoordinateForceSet.xml"


def _knee(q: float, qd: float) -> float:  # the Rajagopal file's knee_angle_r, written out by hand
    return 6.09 * np.exp(33.94 * (-q - 0.13)) - 11.03 * np.exp(-11.33 * (-q + 2.40)) - 0.1 * qd


def test_passive_torques_in_the_2d_ocp_dynamics_and_cost() -> None:
    """With the knee torque on (sign -1), at a standing-still motion (q constant, qd = qdd = 0):
    the dynamics residual rows of knee_angle_r/l change by -tau/(m g) and nothing else changes;
    the predict-mode objective grows by 1e-2 sum (tau / (m g l))^2 T / d (constant integrand)."""
    osim = DATA / "opensim_moco_2d_walking/2D_gait.osim"
    task = WalkingTask(62.0, 0.87, 1.2, 0.5)
    part = load_participant(osim, task, surrogate_samples=60, surrogate_order=2)
    forces = read_expression_forces(RAJAGOPAL_FORCES)
    passive = {f"knee_angle_{s}": mapped_torque(forces[f"knee_angle_{s}"].function(), -1.0) for s in "rl"}
    plain = build_walking_ioc(part.model, part.contacts, part.muscles, part.surrogates, task, n_intervals=2)
    with_passive = build_walking_ioc(part.model, part.contacts, part.muscles, part.surrogates, task, n_intervals=2,
                                     passive=passive)
    names = plain.problem.coordinates
    q = np.zeros(len(names))
    q[names.index("pelvis_ty")] = 0.95
    q[names.index("knee_angle_r")], q[names.index("knee_angle_l")] = -0.2, 0.1  # 0.1 rad: hyperextended
    nm = len(plain.problem.muscles)
    motion = {"q": q, "qd": np.zeros_like(q), "qdd": np.zeros_like(q), "a": np.full(nm, 0.1), "e": np.full(nm, 0.1)}
    params = plain.parameters("predict", [0.5] * 4)
    x = plain.ocp.initial_guess(motion)
    g0 = np.array(plain.ocp._g_fn(x, plain.ocp._pack_parameters(params))).ravel()
    g1 = np.array(with_passive.ocp._g_fn(x, with_passive.ocp._pack_parameters(params))).ravel()
    tau = {c: float(passive[c](q[names.index(c)], 0.0)) for c in passive}
    assert abs(tau["knee_angle_l"]) > 1.0  # the hyperextension limit torque is engaged
    weight = plain.problem.gait.weight
    changed = np.flatnonzero(np.abs(g1 - g0) > 1e-12)
    expected = sorted(-tau[c] / weight for c in passive for _ in range(5))  # 5 collocation points
    np.testing.assert_allclose(sorted(g1[changed] - g0[changed]), expected, rtol=1e-9)
    extra = 1e-2 * sum((t / (task.mass * GRAVITY * task.leg_length)) ** 2 for t in tau.values())
    df = with_passive.ocp.objective(params, motion) - plain.ocp.objective(params, motion)
    assert df == pytest.approx(extra * task.final_time / task.distance, rel=1e-9)


def test_study_config_maps_hip_knee_ankle_of_both_sides() -> None:
    cfg = {"enabled": True, "signs": {"hip_flexion": 1, "knee_angle": -1, "ankle_angle": 1}}
    torques = passive_joint_torques(str(RAJAGOPAL_FORCES), cfg)
    assert sorted(torques) == sorted(f"{j}_{s}" for j in cfg["signs"] for s in "rl")
    assert torques["knee_angle_l"](0.1, 0.0) == pytest.approx(-_knee(-0.1, 0.0), rel=1e-14)
    assert passive_joint_torques(str(RAJAGOPAL_FORCES), {**cfg, "enabled": False}) is None
    with pytest.raises(ModelError, match="passive_torques.signs.lumbar"):
        passive_joint_torques(str(RAJAGOPAL_FORCES), {"enabled": True, "signs": {"lumbar": 1}})
