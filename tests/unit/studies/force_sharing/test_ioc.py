"""Bilevel IOC, max-bilevel and inverse KKT of force sharing: the simplex grid, the inner
solution's sensitivity against finite differences, and recovery of known weights from
consistent SYNTHETIC forces."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaitflow.ioc.bilevel import bilevel, project_simplex, simplex_grid
from gaitflow.ioc.inverse_kkt import inverse_kkt, kkt_residual, simplex_lstsq
from gaitflow.studies.force_sharing.counterexample import counterexample_problem
from gaitflow.studies.force_sharing.direct import DirectSolver
from gaitflow.studies.force_sharing.objectives import candidate_objectives, normalised, objective_scales
from gaitflow.studies.force_sharing.synthetic import perturb, weight_vector
from tests.unit.studies.force_sharing._data import random_frames

STANCE = {"w5": 0.22, "w6": 0.18, "w10": 0.05, "w13": 0.33, "w14": 0.22}


@pytest.fixture(scope="module")
def problem():
    d = random_frames(n_t=8, n_j=2, n_m=8, seed=0)
    terms = normalised(candidate_objectives(d), objective_scales(d, candidate_objectives(d)))
    return d, DirectSolver(d, terms, {"tol": 1e-10})


def test_simplex_grid_and_projection():
    grid = simplex_grid(15, 2)
    assert grid.shape == (math.comb(16, 14), 15) == (120, 15)
    np.testing.assert_allclose(grid.sum(axis=1), 1.0)
    assert len({tuple(r) for r in grid}) == 120 and set(np.unique(grid)) == {0.0, 0.5, 1.0}
    assert np.all(grid[:15].max(axis=1) == 1.0) and np.all(grid[15:].max(axis=1) == 0.5)
    assert simplex_grid(3, 4).shape == (15, 3)
    # projection: a point already on the simplex stays; others land on the closest point
    w = np.array([0.2, 0.3, 0.5])
    np.testing.assert_allclose(project_simplex(w), w)
    np.testing.assert_allclose(project_simplex(np.array([2.0, 0.0, 0.0])), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(project_simplex(np.array([0.5, 0.5, 0.5])), [1 / 3] * 3)


def test_simplex_lstsq_matches_enumeration():
    """min ||M w - b|| on the 3-simplex against a fine brute-force grid."""
    rng = np.random.default_rng(2)
    m, b = rng.normal(size=(6, 3)), rng.normal(size=6)
    w, resid, report = simplex_lstsq(m, b, 3)
    assert report["success"]
    grid = simplex_grid(3, 200)
    best = np.min(np.linalg.norm(grid @ m.T - b, axis=1))
    assert resid <= best + 1e-9 and resid == pytest.approx(np.linalg.norm(m @ w - b))


def test_sensitivity_matches_finite_differences(problem):
    d, solver = problem
    w = weight_vector(STANCE)
    sol = solver.solve(w)
    jac = solver.sensitivity(w, sol)
    for i, j in ((4, 5), (12, 13), (9, 4)):
        direction = np.zeros(15)
        direction[i], direction[j] = 1.0, -1.0
        e = 1e-4
        fd = (solver.solve(w + e * direction).forces - solver.solve(w - e * direction).forces).ravel() / (2 * e)
        np.testing.assert_allclose(jac @ direction, fd, atol=2e-4 * np.abs(fd).max())


def test_sensitivity_of_the_counterexample_is_exact():
    """f_i(w_1) = (1/d_i) / sum_j (1/d_j), d = (1.25 + 3.75 w_1, 5 - 3.75 w_1, 1): its derivative."""
    solver = counterexample_problem()
    w1 = 0.3
    sol = solver.solve([w1, 1 - w1])
    jac = solver.sensitivity([w1, 1 - w1], sol)
    d = np.array([1.25 + 3.75 * w1, 5 - 3.75 * w1, 1.0])
    dd = np.array([3.75, -3.75, 0.0])
    inv, dinv = 1 / d, -dd / d**2
    exact = dinv / inv.sum() - inv * dinv.sum() / inv.sum() ** 2
    np.testing.assert_allclose(jac @ np.array([1.0, -1.0]), exact, atol=1e-8)
    np.testing.assert_allclose(sol.forces[0], inv / inv.sum(), atol=1e-9)


def test_consistent_data_bilevel_and_ikkt_recover_the_weights(problem):
    d, solver = problem
    w_true = weight_vector(STANCE)
    ref = solver.solve(w_true).forces
    ik = inverse_kkt(solver, ref)
    assert np.max(np.abs(ik.weights - w_true)) < 1e-3
    assert ik.residual < 1e-4 and kkt_residual(solver, ref, w_true) < 1e-4
    res = bilevel(solver, ref, resolution=1, n_starts=1, max_iter=30, tol=1e-10)
    assert np.max(np.abs(res.weights - w_true)) < 1e-3
    assert np.sqrt(res.loss / ref.size) < 1e-2  # N
    assert res.report["grid_points"] == 15


def test_inconsistent_data_ikkt_still_on_the_simplex(problem):
    d, solver = problem
    ref = solver.solve(weight_vector(STANCE)).forces
    noisy = perturb(d, ref, d.labels["cycle"], sigma_cycle=0.2, sigma_frame=0.05, seed=1)
    assert np.all(noisy >= d.f_min) and np.all(noisy <= d.f_max) and not np.allclose(noisy, ref)
    ik = inverse_kkt(solver, noisy)
    assert ik.weights.min() >= 0 and ik.weights.sum() == pytest.approx(1.0)
    # the identified weights make the data at least as stationary as the true ones
    assert ik.residual <= kkt_residual(solver, noisy, weight_vector(STANCE)) + 1e-9
