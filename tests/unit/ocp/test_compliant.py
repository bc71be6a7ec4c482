"""Compliant tendons inside the OCP: muscle-driven tracking of the 2D reference with the
normalised tendon force as state and the fibre-tendon equilibrium as an implicit path
constraint (build_gait_2d(tendon="compliant")).

Independent check: the equilibrium residual recomputed with the numpy backend of
gaitflow.muscles.degroote (itself held against OpenSim 4.6 in test_muscles_degroote) from the
saved trajectories (activations, tendon forces and their derivatives, lengths and speeds from the
surrogates) is zero at every mesh point, and the equilibrium tendon force at the solution's
activations (bisection, numpy) equals the state. The tracked kinematics stay within 2 deg RMS.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitflow.io import ground_reactions, read_external_loads, read_storage
from gaitflow.model.osim import read_osim
from gaitflow.muscles.degroote import MuscleSet, compliant_tendon_force, equilibrium_normalized_tendon_force
from gaitflow.muscles.paths import read_muscle_paths
from gaitflow.muscles.wrapping import read_wrap_objects
from gaitflow.ocp.contact import read_smooth_contacts
from gaitflow.ocp.problems import BOUNDS_2D, build_gait_2d, build_track_2d, fit_muscle_surrogates, reference_on_mesh

DATA = Path(__file__).resolve().parents[3] / "data/opensim_moco_2d_walking"
N = 10


@pytest.fixture(scope="module")
def solved():
    path = DATA / "2D_gait.osim"
    model = read_osim(path)
    contacts = read_smooth_contacts(path)
    coords = read_storage(DATA / "referenceCoordinates.sto").data
    grf = ground_reactions(read_external_loads(DATA / "referenceGRF.xml"), read_storage(DATA / "referenceGRF.sto"))
    final_time = float(coords["time"].iloc[-1])
    lo = np.array([BOUNDS_2D.get(c, model.coordinates[c].range)[0] for c in model.independent])
    hi = np.array([BOUNDS_2D.get(c, model.coordinates[c].range)[1] for c in model.independent])
    polys, _ = fit_muscle_surrogates(model, read_muscle_paths(path), read_wrap_objects(path), lo, hi,
                                     samples=300, order=4)
    muscles = MuscleSet.from_osim(path, activation_dynamics_smoothing=10.0)
    torque = build_track_2d(model, contacts, n_intervals=N, final_time=final_time)
    ref = reference_on_mesh(coords, grf, torque.coordinates, N, final_time)
    tsol = torque.ocp.solve(torque.parameters(ref, {"w_q": 10.0, "w_grf": 1.0, "w_effort": 0.1}), torque.guess(ref))
    problem = build_gait_2d(model, contacts, muscles, polys, mode="track", n_intervals=N, final_time=final_time,
                            bounds=BOUNDS_2D, tendon="compliant")
    nm = len(muscles.names)
    params = {"q_ref": ref["q"], "grf_ref": ref["grf"], "w_q": 10.0, "w_grf": 1.0, "w_effort": 0.1, "w_reserve": 0.1}
    sol = problem.ocp.solve(params, {"q": tsol.states["q"], "qd": tsol.states["qd"], "qdd": tsol.controls["qdd"],
                                     "a": np.full(nm, 0.2), "e": np.full(nm, 0.2), "ft": np.full(nm, 0.2),
                                     "dft": np.zeros(nm)})
    return model, polys, muscles, ref, problem, sol


def _lengths_and_speeds(problem, polys, sol) -> tuple[np.ndarray, np.ndarray]:
    index = {c: i for i, c in enumerate(problem.coordinates)}
    q, qd = sol.states["q"], sol.states["qd"]
    lmt, vmt = [], []
    for m in problem.muscles:
        poly = polys[m]
        rows = [index[c] for c in poly.coordinates]
        lmt.append(poly(q[rows].T))
        vmt.append(np.sum(poly.gradient(q[rows].T) * qd[rows].T, axis=1))
    return np.array(lmt), np.array(vmt)


def test_compliant_tracking_converges_within_2_degrees(solved) -> None:
    _, _, _, ref, _, sol = solved
    assert sol.report.success, sol.report
    rms = np.degrees(np.sqrt(np.mean((sol.states["q"] - ref["q"]) ** 2, axis=1)))
    assert rms.max() < 2.0


def test_equilibrium_holds_on_the_saved_trajectories(solved) -> None:
    _, polys, muscles, _, problem, sol = solved
    lmt, vmt = _lengths_and_speeds(problem, polys, sol)
    # numpy backend: frames x muscles (parameters broadcast along the last axis)
    lmt, vmt = lmt.T, vmt.T
    a, ft, dft = sol.states["a"].T, sol.states["ft"].T, sol.controls["dft"].T
    residual = compliant_tendon_force(a, lmt, ft, muscles, vmt=vmt, normalized_tendon_force_derivative=dft,
                                      mode="implicit")["residual"]
    assert np.abs(residual).max() < 1e-6
    # the bisection equilibrium at the solution's activations, speeds and df/dt is the state
    direct = equilibrium_normalized_tendon_force(a, lmt, muscles, vmt=vmt, normalized_tendon_force_derivative=dft)
    assert direct == pytest.approx(ft, abs=1e-5)


def test_tendon_forces_are_mirrored_across_the_half_cycle(solved) -> None:
    from gaitflow.ocp.gait import mirror_permutation

    *_, problem, sol = solved
    perm, _ = mirror_permutation(problem.muscles)
    ft = sol.states["ft"]
    assert ft[:, -1] == pytest.approx(ft[perm, 0], abs=1e-6)
