"""The extension points of build_gait_2d (extra NLP parameters, a replaced cost, extra integrals on
the scheme's quadrature or on the mesh points) against the objective by hand, on a standing-still
motion (q constant, qd = qdd = 0, constant activations and excitations): a constant integrand
integrates to itself times T by either quadrature."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gaitflow.model.osim import read_osim
from gaitflow.muscles.degroote import MuscleSet
from gaitflow.muscles.paths import read_muscle_paths
from gaitflow.muscles.wrapping import read_wrap_objects
from gaitflow.ocp.contact import read_smooth_contacts
from gaitflow.ocp.problems import BOUNDS_2D, CostTerm, build_gait_2d, fit_muscle_surrogates

DATA = Path(__file__).resolve().parents[3] / "data/opensim_moco_2d_walking"
N, T, SPEED = 2, 0.5, 1.2


@pytest.fixture(scope="module")
def pieces():
    path = DATA / "2D_gait.osim"
    model = read_osim(path)
    lo = np.array([BOUNDS_2D.get(c, model.coordinates[c].range)[0] for c in model.independent])
    hi = np.array([BOUNDS_2D.get(c, model.coordinates[c].range)[1] for c in model.independent])
    polys, _ = fit_muscle_surrogates(model, read_muscle_paths(path), read_wrap_objects(path), lo, hi,
                                     samples=60, order=2)
    muscles = MuscleSet.from_osim(path, activation_dynamics_smoothing=10.0)
    return model, read_smooth_contacts(path), muscles, polys


def _motion(problem, excitation: float = 0.3) -> dict[str, np.ndarray]:
    names = problem.coordinates
    q = np.zeros(len(names))
    q[names.index("pelvis_ty")], q[names.index("knee_angle_r")] = 0.95, -0.2
    nm = len(problem.muscles)
    return {"q": q, "qd": np.zeros_like(q), "qdd": np.zeros_like(q), "a": np.full(nm, 0.1),
            "e": np.full(nm, excitation), "torque": np.full(len(problem.torques), 0.2)}


def test_predict_mode_objective_by_hand(pieces) -> None:
    problem = build_gait_2d(*pieces, mode="predict", n_intervals=N, final_time=T)
    motion = _motion(problem)
    effort = 10 * 0.3**3 + 1e-2 * 0.2**2 * len(problem.torques)  # 10 mean(e^3) + 1e-2 |torque|^2
    assert problem.ocp.objective({"speed": SPEED}, motion) == pytest.approx(effort * T / (SPEED * T), rel=1e-12)


def test_extra_parameters_cost_and_mesh_integral(pieces) -> None:
    """cost = s (10 mean(e^3) + 1e-2 |torque|^2) / d and a mesh-point integral w |q - c|^2, both
    with parameters declared by extra_parameters, and a scheme-quadrature integral of a constant."""

    def declare(ocp) -> dict:
        return {"s": ocp.parameter("s"), "w": ocp.parameter("w"), "c": ocp.node_parameter("c", 2)}

    def cost(terms, x, u):
        return terms.parameters["s"] * terms.effort(x, u) / terms.distance

    def mesh(terms, x, u):
        return terms.parameters["w"] * ca.sumsqr(x["q"][:2] - terms.parameters["c"])

    problem = build_gait_2d(*pieces, mode="predict", n_intervals=N, final_time=T, extra_parameters=declare,
                            cost=cost, extra_cost=[CostTerm(mesh, mesh_only=True), lambda terms, x, u: 0.25])
    motion = _motion(problem)
    effort = 10 * 0.3**3 + 1e-2 * 0.2**2 * len(problem.torques)
    q = motion["q"]
    c = np.array([[0.1, 0.1, 0.1], [0.0, 0.3, 0.0]])  # per mesh point: a kink the trapezoid weighs 1/4-1/2-1/4

    def objective(s: float, w: float) -> float:
        return problem.ocp.objective({"speed": SPEED, "s": s, "w": w, "c": c}, motion)

    assert objective(0.0, 0.0) == pytest.approx(0.25 * T, rel=1e-12)
    assert objective(2.0, 0.0) - objective(0.0, 0.0) == pytest.approx(2.0 * effort / SPEED, rel=1e-12)
    err = np.sum((q[:2, None] - c) ** 2, axis=0)  # at the 3 mesh points
    trapezoid = T / N * (err[0] / 2 + err[1] + err[2] / 2)
    assert objective(0.0, 3.0) - objective(0.0, 0.0) == pytest.approx(3.0 * trapezoid, rel=1e-12)


def test_study_modes_are_gone_and_the_distance_needs_predict(pieces) -> None:
    with pytest.raises(ValueError, match="mode must be 'track' or 'predict'"):
        build_gait_2d(*pieces, mode="ioc", n_intervals=N, final_time=T)

    def cost(terms, x, u):
        return terms.effort(x, u) / terms.distance

    with pytest.raises(ValueError, match="needs mode 'predict'"):
        build_gait_2d(*pieces, mode="track", n_intervals=N, final_time=T, cost=cost)
