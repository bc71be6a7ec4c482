"""track_2d: torque-driven tracking of the Moco 2D walking reference (half cycle, symmetry).

Measured (25 Hermite-Simpson intervals, this machine): 32 IPOPT iterations, ~2 s cold (after a
5 s build), 11 iterations / 0.5 s warm; coordinate RMS error < 0.35 deg; mean total vertical GRF
606 N for a 62 kg model (body weight 608 N).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitflow.io import ground_reactions, read_external_loads, read_storage
from gaitflow.model.osim import read_osim
from gaitflow.ocp.contact import read_smooth_contacts
from gaitflow.ocp.gait import mirror_permutation
from gaitflow.ocp.problems import build_track_2d, reference_on_mesh

DATA = Path(__file__).resolve().parents[3] / "data/opensim_moco_2d_walking"
N = 25


@pytest.fixture(scope="module")
def solved():
    model = read_osim(DATA / "2D_gait.osim")
    coords = read_storage(DATA / "referenceCoordinates.sto").data
    loads = read_external_loads(DATA / "referenceGRF.xml")
    grf = ground_reactions(loads, read_storage(DATA / "referenceGRF.sto"))
    final_time = float(coords["time"].iloc[-1])
    problem = build_track_2d(model, read_smooth_contacts(DATA / "2D_gait.osim"), n_intervals=N, final_time=final_time)
    reference = reference_on_mesh(coords, grf, problem.coordinates, N, final_time)
    params = problem.parameters(reference, {"w_q": 10.0, "w_grf": 1.0, "w_effort": 0.1})
    cold = problem.ocp.solve(params, problem.guess(reference))
    warm = problem.ocp.solve(params, warm_start=cold)
    return model, problem, reference, cold, warm


def test_converges_and_tracks_within_2_degrees(solved) -> None:
    model, problem, reference, cold, _ = solved
    assert cold.report.success, cold.report
    assert cold.report.max_constraint_violation < 1e-5
    rms = np.sqrt(np.mean((cold.states["q"] - reference["q"]) ** 2, axis=1))
    angles = [i for i, c in enumerate(problem.coordinates) if model.coordinates[c].motion_type == "rotational"]
    assert np.degrees(rms[angles]).max() < 2.0, dict(zip(problem.coordinates, np.degrees(rms)))


def test_ground_reactions_carry_the_body_weight(solved) -> None:
    model, problem, _, cold, _ = solved
    table = problem.solution_table(cold)
    total = (table["grf_l.fy"] + table["grf_r.fy"]).to_numpy()
    mean = np.sum((total[1:] + total[:-1]) / 2) / N  # trapezoid over the equal intervals
    assert mean == pytest.approx(model.total_mass * 9.80665, rel=0.05)
    assert (total >= -1e-6).all()


def test_symmetry_holds(solved) -> None:
    _, problem, _, cold, _ = solved
    perm, sign = mirror_permutation(problem.coordinates)
    q, qd = cold.states["q"], cold.states["qd"]
    for i, c in enumerate(problem.coordinates):
        if c != "pelvis_tx":
            assert q[i, -1] == pytest.approx(sign[i] * q[perm[i], 0], abs=1e-6), c
        assert qd[i, -1] == pytest.approx(sign[i] * qd[perm[i], 0], abs=1e-6), c


def test_warm_start_reuses_the_solver(solved) -> None:
    _, _, _, cold, warm = solved
    assert warm.report.success and warm.report.iterations < cold.report.iterations
    assert warm.report.objective == pytest.approx(cold.report.objective, rel=1e-6)
