"""Initial guesses: shapes, exact reproduction of data on matching meshes, bounds, seeding."""

from __future__ import annotations

import numpy as np

from gaitflow.ocp.guess import decimated, from_data, from_solution, mean_values, random_sinusoids
from gaitflow.ocp.transcription import OCP


def test_data_guesses() -> None:
    t = np.linspace(0, 2, 201)
    q = np.vstack([np.sin(t), t**2])
    g = from_data(t, {"q": q}, 200)
    np.testing.assert_allclose(g["q"], q, atol=1e-12)  # same grid: exact
    d = decimated(t, {"q": q}, 20, every=10)
    np.testing.assert_allclose(d["q"], q[:, ::10], atol=1e-12)  # mesh = the kept frames
    m = mean_values({"q": q}, 10)
    assert m["q"].shape == (2, 11) and np.allclose(m["q"][:, 0], q.mean(axis=1))


def test_random_sinusoids_are_bounded_and_seeded() -> None:
    g1 = random_sinusoids({"q": np.zeros(3)}, {"q": [0.35, 0.35, 5.0]}, 100, seed=4)
    g2 = random_sinusoids({"q": np.zeros(3)}, {"q": [0.35, 0.35, 5.0]}, 100, seed=4)
    np.testing.assert_array_equal(g1["q"], g2["q"])
    assert np.abs(g1["q"][:2]).max() <= 0.35 and np.abs(g1["q"][2]).max() <= 5.0
    assert not np.allclose(g1["q"], random_sinusoids({"q": np.zeros(3)}, {"q": 1.0}, 100, seed=5)["q"])


def _minimum_effort_transfer(n: int) -> OCP:
    """x'' = u from rest at 0 to rest at 1 in 1 s, min int u^2 (u* = 6 - 12 t)."""
    ocp = OCP(n, "hermite-simpson", final_time=1.0)
    ocp.state("x", 1)
    ocp.state("v", 1)
    ocp.control("u", 1)
    ocp.dynamics(lambda x, u, t: {"x": x["v"], "v": u["u"]})
    ocp.endpoint_constraint(lambda x0, x1, tf: [x0["x"], x0["v"], x1["x"] - 1.0, x1["v"]], 0.0, 0.0)
    ocp.integral(lambda x, u, t: u["u"] ** 2)
    return ocp


def test_previous_solution_on_a_new_mesh() -> None:
    sol = _minimum_effort_transfer(10).solve()
    fine = from_solution(sol, 40)
    assert fine["u"].shape == (1, 41)
    np.testing.assert_allclose(fine["u"][0], 6 - 12 * np.linspace(0, 1, 41), atol=1e-5)  # u* is linear
    warm = _minimum_effort_transfer(40).solve(guess=fine)
    assert warm.report.success and warm.report.iterations <= 3


def test_previous_solution_from_its_collocation_points() -> None:
    """collocation_values unscales the decision vector (midpoints included); from_solution with the
    solution's OCP interpolates them onto the 2 N + 1 points of the new mesh."""
    from gaitflow.ocp.guess import collocation_values

    coarse = _minimum_effort_transfer(10)
    sol = coarse.solve()
    time, values = collocation_values(coarse, sol)
    assert time.size == 21 and values["x"].shape == (1, 21) and values["u"].shape == (1, 21)
    np.testing.assert_allclose(values["x"][:, ::2], sol.states["x"], atol=1e-12)
    np.testing.assert_allclose(values["u"][:, ::2], sol.controls["u"], atol=1e-12)
    fine = from_solution(sol, 40, ocp=coarse)
    assert fine["x"].shape == (1, 81)
    np.testing.assert_allclose(fine["u"][0], 6 - 12 * np.linspace(0, 1, 81), atol=1e-5)
    warm = _minimum_effort_transfer(40).solve(guess=fine)
    assert warm.report.success and warm.report.iterations <= 3
