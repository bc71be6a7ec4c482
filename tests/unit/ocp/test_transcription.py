"""Direct collocation on problems with analytic optima (rockit-style), both transcriptions."""

from __future__ import annotations

import numpy as np
import pytest

from gaitflow.ocp.transcription import OCP


def _point_mass(scheme: str, n: int, free_time: bool = False) -> OCP:
    """x'' = u from rest at 0 to rest at 1. Minimum effort over T = 1: u = 6 - 12 t, J = 12."""
    ocp = OCP(n, scheme, final_time=(0.1, 10.0) if free_time else 1.0, final_time_guess=1.5)
    ocp.state("x", 1, labels=["x"])
    ocp.state("v", 1, labels=["v"])
    ocp.control("u", 1, lower=-1.0 if free_time else None, upper=1.0 if free_time else None, labels=["u"])
    ocp.dynamics(lambda x, u, t: {"x": x["v"], "v": u["u"]})
    ocp.endpoint_constraint(lambda x0, x1, tf: [x0["x"], x0["v"], x1["x"] - 1.0, x1["v"]], 0.0, 0.0)
    if free_time:
        ocp.endpoint_cost(lambda x0, x1, tf: tf)
    else:
        ocp.integral(lambda x, u, t: u["u"] ** 2)
    return ocp


def test_hermite_simpson_minimum_effort_is_exact() -> None:
    """u* is linear, x* cubic: Simpson's rule integrates both exactly, so the discrete optimum is
    the continuous one (J = 12) to solver tolerance, on any mesh."""
    sol = _point_mass("hermite-simpson", 10).solve()
    assert sol.report.success, sol.report
    assert sol.report.objective == pytest.approx(12.0, abs=1e-6)
    np.testing.assert_allclose(sol.controls["u"][0], 6 - 12 * sol.time, atol=1e-6)


def test_trapezoidal_minimum_effort_converges_at_second_order() -> None:
    errors = []
    for n in (20, 40, 80):
        sol = _point_mass("trapezoidal", n).solve()
        assert sol.report.success
        errors.append(abs(sol.report.objective - 12.0))
    assert errors[-1] < 1e-2
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.8), (errors, orders)


@pytest.mark.parametrize("scheme", ["trapezoidal", "hermite-simpson"])
def test_minimum_time_bang_bang(scheme: str) -> None:
    """|u| <= 1, rest to rest over distance 1: T* = 2 (accelerate for 1 s, brake for 1 s). The
    piecewise-linear control needs one interval to switch from +1 to -1, so T exceeds 2 by O(h):
    measured 1.3e-3 (trapezoidal) and 8e-4 (Hermite-Simpson) with 40 intervals."""
    sol = _point_mass(scheme, 40, free_time=True).solve()
    assert sol.report.success
    assert sol.final_time == pytest.approx(2.0, abs=2e-3)
    assert sol.final_time >= 2.0 - 1e-8


def test_parameters_resolve_without_rebuild_and_warm_start() -> None:
    """A tracking weight as NLP parameter: min w * int (x - 1)^2 + int u^2 with free end state."""
    ocp = OCP(20, "hermite-simpson", final_time=1.0)
    w = ocp.parameter("w")
    ocp.state("x", 1)
    ocp.state("v", 1)
    ocp.control("u", 1)
    ocp.dynamics(lambda x, u, t: {"x": x["v"], "v": u["u"]})
    ocp.endpoint_constraint(lambda x0, x1, tf: [x0["x"], x0["v"]], 0.0, 0.0)
    ocp.integral(lambda x, u, t: w * (x["x"] - 1.0) ** 2 + u["u"] ** 2)
    ocp.build()
    solver = ocp._solver
    cold = ocp.solve({"w": 100.0})
    warm = ocp.solve({"w": 100.0}, warm_start=cold)
    assert ocp._solver is solver  # built once
    assert warm.report.iterations < cold.report.iterations
    assert warm.report.objective == pytest.approx(cold.report.objective, rel=1e-8)
    heavier = ocp.solve({"w": 1000.0}, warm_start=cold)
    error = lambda sol: float(np.mean((sol.states["x"][0] - 1.0) ** 2))  # noqa: E731
    assert heavier.report.success and error(heavier) < error(cold)  # tracks x = 1 harder


def test_infeasible_problem_reports_failure() -> None:
    """Bounds that make the transfer impossible: a report with a non-success status, no exception."""
    ocp = _point_mass("hermite-simpson", 10)
    ocp.build(ipopt={"ipopt.max_iter": 200})
    ocp.set_bounds("x", upper=0.5)  # must reach x = 1 but x <= 0.5
    sol = ocp.solve()
    assert not sol.report.success
    assert sol.report.status != "Solve_Succeeded"
    assert sol.report.max_constraint_violation > 1e-3


def test_node_parameter_reference_tracking() -> None:
    """A reference given per mesh point is tracked: x'' = u, min int 1e4 (x - r)^2 + u^2 with
    r(t) = sin(2 pi t) / (2 pi)^2; the optimum follows r closely (weighted least squares)."""
    ocp = OCP(40, "hermite-simpson", final_time=1.0)
    ref = ocp.node_parameter("ref")
    ocp.state("x", 1)
    ocp.state("v", 1)
    ocp.control("u", 1)
    ocp.dynamics(lambda x, u, t: {"x": x["v"], "v": u["u"]})
    ocp.integral(lambda x, u, t: 1e4 * (x["x"] - ref) ** 2 + 1e-4 * u["u"] ** 2)
    t = np.linspace(0, 1, 41)
    r = np.sin(2 * np.pi * t) / (2 * np.pi) ** 2
    sol = ocp.solve({"ref": r[None, :]})
    assert sol.report.success
    np.testing.assert_allclose(sol.states["x"][0], r, atol=2e-4)


@pytest.mark.parametrize("scheme", ["hermite-simpson", "trapezoidal"])
def test_mesh_only_integral_is_the_trapezoid_on_the_mesh_points(scheme: str) -> None:
    """integral(l, mesh_only=True) adds h (l_0/2 + l_1 + ... + l_N/2) over the mesh points only:
    for l = t^2 on N = 4 intervals of T = 1 that is 0.34375 (the exact 1/3 plus T h^2 / 6), on
    both schemes, and nothing of the midpoints (a motion whose midpoint values are far off)."""
    ocp = OCP(4, scheme, final_time=1.0)
    ocp.state("x", 1)
    ocp.control("u", 1)
    ocp.dynamics(lambda x, u, t: {"x": u["u"]})
    ocp.integral(lambda x, u, t: t**2 + (x["x"] - 1.0) ** 2, mesh_only=True)
    ocp.build()
    h = 0.25
    expected = h * (sum((k * h) ** 2 for k in range(5)) - 0.5 * (0.0 + 1.0))
    assert expected == pytest.approx(1 / 3 + h**2 / 6)  # trapezoid error T h^2 f'' / 12 with f'' = 2
    n_pts = 9 if scheme == "hermite-simpson" else 5
    x = np.ones(n_pts)
    x[1::2] = 5.0 if scheme == "hermite-simpson" else 1.0  # midpoints off the reference x = 1
    motion = {"x": x[None, :], "u": np.zeros((1, n_pts))}
    assert ocp.objective({}, motion) == pytest.approx(expected, rel=1e-12)
