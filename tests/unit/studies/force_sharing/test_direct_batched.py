"""The batched per-frame interior-point method against the all-frames IPOPT NLP: the same
forces, objective, multipliers and sensitivities; warm starts; the IPOPT fallback per frame."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from gaitflow.studies.force_sharing.direct import DirectSolver
from gaitflow.studies.force_sharing.objectives import candidate_objectives, normalised, objective_scales
from gaitflow.studies.force_sharing.synthetic import weight_vector
from tests.unit.studies.force_sharing._data import random_frames

#: IPOPT as tight as it goes, its bounds not relaxed (by default IPOPT relaxes them by 1e-8 of
#: the range, ~1e-5 N here)
TIGHT = {"tol": 1e-12, "bound_relax_factor": 0.0}
WEIGHTS = [
    {"w5": 0.22, "w6": 0.18, "w10": 0.05, "w13": 0.33, "w14": 0.22},  # stance
    {"w7": 0.61, "w12": 0.25, "w13": 0.15},  # swing: one max term
    {"w4": 0.3, "w8": 0.2, "w2": 0.5},  # two max terms
    {"w15": 0.5, "w11": 0.3, "w12": 0.2},
    {"w6": 0.5, "w12": 0.5},
    {"w3": 1.0},
]


@pytest.fixture(scope="module")
def solvers():
    d = random_frames(n_t=10, n_j=4, n_m=35, seed=3)
    terms = normalised(candidate_objectives(d), objective_scales(d, candidate_objectives(d)))
    return d, DirectSolver(d, terms, TIGHT), DirectSolver(d, terms, TIGHT, method="ipopt")


def _stationarity(solver, sol, w):
    """max |grad f + J^T lam_g + lam_x| of the NLP at a solution (CasADi's sign convention)."""
    grad = solver._grad_phi(sol.z).T @ (w / w.sum())
    return float(np.abs(grad + solver._jac_g(sol.z).T @ sol.lam_g + sol.lam_x).max())


@pytest.mark.parametrize("weights", WEIGHTS, ids=lambda w: "+".join(w))
def test_batched_agrees_with_ipopt(solvers, weights):
    d, fast, ref = solvers
    w = weight_vector(weights)
    a, b = fast.solve(w), ref.solve(w)
    assert a.success and a.status == "Solve_Succeeded" and a.frame_status == ["batched"] * d.n_frames
    scale = float(d.f_max.max())
    np.testing.assert_allclose(a.forces, b.forces, rtol=0, atol=1e-6 * scale)
    assert a.objective == pytest.approx(b.objective, rel=1e-10)
    assert a.constraint_violation < 1e-9
    # a KKT point of the NLP itself (variables and multipliers mapped back onto its layout)
    assert _stationarity(fast, a, w) < 1e-9
    n_j = d.moment_arms.shape[1]
    lam_a, lam_b = a.lam_g.reshape(d.n_frames, -1)[:, :n_j], b.lam_g.reshape(d.n_frames, -1)[:, :n_j]
    np.testing.assert_allclose(lam_a, lam_b, rtol=0, atol=1e-6 * np.abs(lam_b).max())
    if len([k for k in weights]) > 1:  # (a single term: the sensitivity along the simplex is 0)
        sa, sb = fast.sensitivity(w, a), ref.sensitivity(w, b)
        np.testing.assert_allclose(sa, sb, rtol=0, atol=1e-3 * np.abs(sb).max())


def test_warm_starts_agree(solvers):
    """Along a path of weights, each solve warm-started from the last (as the bilevel search)."""
    d, fast, ref = solvers
    w0, w1 = weight_vector(WEIGHTS[0]), weight_vector(WEIGHTS[1])
    warm_a = warm_b = None
    for t in np.linspace(0.0, 1.0, 5):
        w = (1 - t) * w0 + t * w1
        warm_a, warm_b = fast.solve(w, warm=warm_a), ref.solve(w, warm=warm_b)
        assert warm_a.success and warm_a.frame_status == ["batched"] * d.n_frames
        np.testing.assert_allclose(warm_a.forces, warm_b.forces, rtol=0, atol=1e-6 * d.f_max.max())


def test_frames_not_solved_go_to_ipopt(solvers, monkeypatch):
    """A frame the batched method does not solve (here: an iteration limit of 3) is solved by
    IPOPT, with its status and the reason recorded; the others keep the batched solution."""
    d, _, ref = solvers
    terms = normalised(candidate_objectives(d), objective_scales(d, candidate_objectives(d)))
    fast = DirectSolver(d, terms, TIGHT)
    monkeypatch.setattr(fast._ipm, "solve", functools.partial(type(fast._ipm).solve, fast._ipm, max_iter=3))
    w = weight_vector(WEIGHTS[1])
    a, b = fast.solve(w), ref.solve(w)
    assert a.success and a.status == "Solve_Succeeded"
    assert set(a.frame_status) == {"ipopt:Solve_Succeeded"} and a.solver.extra["fallback_frames"] == d.n_frames
    assert all("not converged in 3 iterations" in why for why in a.diagnosis.values())
    np.testing.assert_allclose(a.forces, b.forces, rtol=0, atol=1e-6 * d.f_max.max())
    assert _stationarity(fast, a, w) < 1e-8
