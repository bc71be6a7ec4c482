"""The 15 candidate objectives against the table of Becanovic et al. (2022) written out in numpy,
and the vectorised direct problem's feasibility and optimality."""

from __future__ import annotations

import numpy as np
import pytest

from gaitflow.errors import DataError
from gaitflow.studies.force_sharing.direct import DirectSolver, feasible_frames
from gaitflow.studies.force_sharing.objectives import candidate_objectives, evaluate_terms, normalised, objective_scales
from gaitflow.studies.force_sharing.synthetic import weight_vector
from tests.unit.studies.force_sharing._data import random_frames


def reference_phis(d, f):
    """phi_1..phi_15 per frame straight from the issue's table (independent of the Term code)."""
    act = (f - d.f_min) / (d.f_max - d.f_min)
    fp = f / d.pcsa
    tau_max = np.abs(d.moment_arms).sum(axis=1) * d.f_max  # ||A_t e_i f_max,i||_1
    out = []
    for g in (f, act, fp):
        out += [g.mean(1), np.sqrt((g**2).mean(1)), np.cbrt((g**3).mean(1)), g.max(1)]
    out.append(np.sqrt(((f * d.vmt) ** 2).mean(1)))
    out.append(np.sqrt(((f / tau_max) ** 2).mean(1)))
    out.append(np.sqrt((d.mass / 2 * ((f - d.f_min) / d.f0 + ((f - d.f_min) / d.pcsa) ** 2)).mean(1)))
    return np.column_stack(out)


def test_each_phi_matches_numpy():
    d = random_frames()
    rng = np.random.default_rng(3)
    f = d.f_min + rng.uniform(0, 1, d.f_min.shape) * (d.f_max - d.f_min)
    got = evaluate_terms(candidate_objectives(d), f)
    np.testing.assert_allclose(got, reference_phis(d, f), rtol=1e-12)


def test_solver_phi_values_equal_numpy_normalised():
    """The CasADi expressions inside the solver (epigraph variables at their values) give the
    normalised phis summed over frames."""
    d = random_frames(n_t=4)
    terms = candidate_objectives(d)
    scales = objective_scales(d, terms)
    solver = DirectSolver(d, normalised(terms, scales))
    f = d.f_min + 0.3 * (d.f_max - d.f_min)
    np.testing.assert_allclose(solver.phi_values(f), (reference_phis(d, f) / scales).sum(axis=0), rtol=1e-10)
    # the scale is the mean of phi at mid-range force
    np.testing.assert_allclose(scales, reference_phis(d, 0.5 * (d.f_min + d.f_max)).mean(0), rtol=1e-12)


@pytest.mark.parametrize("weights", [{"w5": 0.22, "w6": 0.18, "w10": 0.05, "w13": 0.33, "w14": 0.22},
                                     {"w7": 0.61, "w12": 0.25, "w13": 0.15}, {"w4": 1.0}])
def test_direct_solve_is_feasible_and_optimal(weights):
    d = random_frames(n_t=6, n_j=2, n_m=12)
    terms = normalised(candidate_objectives(d), objective_scales(d, candidate_objectives(d)))
    solver = DirectSolver(d, terms, {"tol": 1e-10})
    w = weight_vector(weights)
    sol = solver.solve(w)
    assert sol.success, sol.status
    f = sol.forces
    torque = np.einsum("tjm,tm->tj", d.moment_arms, f)
    np.testing.assert_allclose(torque, d.torques, atol=1e-8 * np.abs(d.torques).max())
    assert np.all(f >= d.f_min - 1e-8 * d.f0) and np.all(f <= d.f_max + 1e-8 * d.f0)
    # optimal: the normalised objective at f is not above that at random feasible points near it
    f = np.clip(f, d.f_min, d.f_max)  # IPOPT relaxes bounds by 1e-8
    scales = objective_scales(d, candidate_objectives(d))
    value = (w * (reference_phis(d, f) / scales)).sum()
    rng = np.random.default_rng(1)
    free = (f > d.f_min + 1e-3 * d.f0) & (f < d.f_max - 1e-3 * d.f0)
    checked = 0
    for _ in range(20):
        step = rng.normal(0, 1, f.shape) * (d.f_max - d.f_min) * 1e-4 * free
        for t in range(d.n_frames):  # keep A_t f = tau_t: project onto the null space over the free muscles
            a = d.moment_arms[t][:, free[t]]
            if free[t].sum() > a.shape[0]:
                step[t, free[t]] -= a.T @ np.linalg.solve(a @ a.T, a @ step[t, free[t]])
            else:
                step[t] = 0.0
        outside = np.any((f + step < d.f_min) | (f + step > d.f_max), axis=1)
        step[outside] = 0.0  # frames where the step leaves the box keep their optimum
        trial = f + step
        if np.any(step):
            checked += 1
            assert (w * (reference_phis(d, trial) / scales)).sum() >= value - 1e-9 * abs(value)
    assert checked > 0


def test_zero_weight_max_terms_left_out_give_the_full_problem_solution():
    """solve() leaves out the epigraph rows of max terms of weight 0 (they constrain only their
    own epigraph variable): the forces equal those of the full problem with every row, and the
    epigraph variables put back sit at max_i g_i (feasible, rows with multiplier 0)."""
    d = random_frames(n_t=6, n_j=2, n_m=12)
    terms = normalised(candidate_objectives(d), objective_scales(d, candidate_objectives(d)))
    solver = DirectSolver(d, terms, {"tol": 1e-10})
    w = weight_vector({"w5": 0.22, "w6": 0.18, "w10": 0.05, "w13": 0.33, "w14": 0.22})  # no max term
    sol = solver.solve(w)
    full, rows = solver._nlp(tuple(solver._max_rows))  # every row: the problem as written
    assert rows.all()
    out = full(x0=solver.x0, p=w / w.sum(), lbx=solver.lbx, ubx=solver.ubx, lbg=solver.lbg, ubg=solver.ubg)
    assert sol.success and full.stats()["success"]
    np.testing.assert_allclose(sol.forces, solver.forces_of(np.asarray(out["x"]).ravel()), atol=1e-6 * d.f0.max())
    assert sol.constraint_violation < 1e-8
    s4 = sol.z.reshape(d.n_frames, -1)[:, d.n_muscles + solver._extra_terms.index(3)]
    np.testing.assert_allclose(s4, terms[3].inner(sol.forces), rtol=1e-12)


def test_infeasible_frames_are_found():
    d = random_frames(n_t=5)
    torques = d.torques.copy()
    torques[2] *= 1e4  # far beyond what the muscles can produce
    from dataclasses import replace

    bad = replace(d, torques=torques)
    np.testing.assert_array_equal(feasible_frames(bad), [True, True, False, True, True])


def test_bad_weights_and_shapes():
    d = random_frames(n_t=3)
    solver = DirectSolver(d, candidate_objectives(d)[:2])
    with pytest.raises(DataError, match="non-negative"):
        solver.solve([-1.0, 2.0])
    from dataclasses import replace

    with pytest.raises(DataError, match="torques must have shape"):
        replace(d, torques=d.torques[:, :1])
    with pytest.raises(DataError, match="f_max <= f_min"):
        replace(d, f_max=d.f_min.copy())
