"""The engine's NLP functions: per-node derivative blocks, compiled C and the on-disk cache.

Every variant is the same NLP: the former engine (``expand=True``: the whole NLP as one SX graph,
derived as a whole), the per-node derivative blocks in CasADi's virtual machine, the graph
derivatives of the mapped node function, and the compiled library agree on the objective,
constraints, gradient, Jacobian and Lagrangian Hessian (values, and sparsity up to entries that
are zero at these points) to 1e-12 at random points (random states and controls within wide
ranges, random multipliers).
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from gaitflow.ocp import compiled as cmod
from gaitflow.ocp.transcription import OCP

DATA = Path(__file__).resolve().parents[3] / "data/opensim_moco_2d_walking"
FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("GAITFLOW_CACHE_DIR", str(tmp_path / "casadi"))
    monkeypatch.delenv("GAITFLOW_COMPILE", raising=False)
    return tmp_path / "casadi"


def _nonlinear(scheme: str, n: int, *, free_time: bool, stiffness: float = 3.0) -> OCP:
    """A pendulum-like problem with every kind of term: nonlinear dynamics and path constraint,
    a node parameter, an NLP parameter, a mesh-only integral, endpoint cost and constraints,
    controls free at the Hermite-Simpson midpoints, and (optionally) a free final time."""
    ocp = OCP(n, scheme, final_time=(0.5, 3.0) if free_time else 1.2, final_time_guess=1.3)
    w = ocp.parameter("w")
    ref = ocp.node_parameter("ref", 2)
    ocp.state("q", 2, lower=-3, upper=3, nominal=[1.5, 0.5])
    ocp.state("v", 2, nominal=4.0)
    ocp.control("u", 2, lower=-10, upper=10, nominal=5.0)
    ocp.control("a", 1, nominal=2.0, interpolate_midpoint=False)
    ocp.dynamics(lambda x, u, t: {"q": x["v"], "v": ca.vertcat(u["u"][0] - stiffness * ca.sin(x["q"][0]) * x["v"][1],
                                                            u["u"][1] * ca.cos(x["q"][1] * x["q"][0]) + u["a"] * t)})
    ocp.path_constraint(lambda x, u, t: ca.vertcat(x["q"][0] ** 2 * x["v"][1] - u["a"], ca.exp(0.1 * x["q"][1]) * t),
                        [-5.0, 0.0], [5.0, 10.0], name="mixed")
    ocp.integral(lambda x, u, t: w * ca.sumsqr(x["q"] - ref) + ca.sumsqr(u["u"]) * ca.cosh(0.1 * x["v"][0])
                 + t * u["a"] ** 2)
    ocp.integral(lambda x, u, t: ca.sin(x["q"][0] * x["v"][0]) ** 2 + (t * x["q"][1]) ** 2, mesh_only=True)
    ocp.endpoint_cost(lambda x0, x1, tf: tf ** 2 + ca.sumsqr(x1["v"]) * x0["q"][0] ** 2)
    ocp.endpoint_constraint(lambda x0, x1, tf: ca.vertcat(x0["q"], x1["q"][0] - 1.0, x1["v"][1] * tf), 0.0, 0.0)
    return ocp


def _functions(ocp: OCP) -> dict[str, ca.Function]:
    return {name: ocp._solver.get_function(name) for name in FUNCTIONS}


def _assert_same_functions(reference: OCP, others: dict[str, OCP], points: list[tuple], tol: float = 1e-12) -> None:
    ref_fns = _functions(reference)
    for label, ocp in others.items():
        fns = _functions(ocp)
        for x, pvec, lam_f, lam_g in points:
            for name in FUNCTIONS:
                args = [x, pvec, lam_f, lam_g] if name == "nlp_hess_l" else [x, pvec]
                expected = ref_fns[name].call(args)
                actual = fns[name].call(args)
                for e, a in zip(expected, actual, strict=True):
                    # the same pattern, or a few more structural entries that are zero here (the
                    # expanded graph folds t = 0 at the first point into constants; a node function
                    # of t cannot)
                    assert e.sparsity().is_subset(a.sparsity()), (label, name, e.nnz(), a.nnz())
                    e, a = np.array(ca.densify(e)), np.array(ca.densify(a))
                    scale = max(1.0, float(np.max(np.abs(e))))
                    np.testing.assert_allclose(a, e, rtol=0, atol=tol * scale, err_msg=f"{label} {name}")


def _random_points(ocp: OCP, parameters: dict, rng: np.random.Generator, count: int = 3) -> list[tuple]:
    pvec = ocp._pack_parameters(parameters)
    n_g = ocp._lbg.size
    points = []
    for _ in range(count):
        x = rng.uniform(-1.5, 1.5, ocp._lbx.size)
        if ocp.free_time:
            x[-1] = rng.uniform(0.6, 2.5)
        points.append((x, pvec, float(rng.uniform(0.1, 2.0)), rng.standard_normal(n_g)))
    return points


@pytest.mark.parametrize("scheme", ["hermite-simpson", "trapezoidal"])
@pytest.mark.parametrize("free_time", [False, True])
def test_every_variant_is_the_same_nlp(cache: Path, scheme: str, free_time: bool) -> None:
    n = 4
    variants = {}
    for label, kw in {"expanded": {"expand": True}, "blocks": {"compiled": False},
                      "graph": {"compiled": False, "derivatives": "graph"}, "compiled": {"compiled": True}}.items():
        ocp = _nonlinear(scheme, n, free_time=free_time)
        ocp.build(**kw)
        variants[label] = ocp
    assert variants["compiled"].compiled and not variants["blocks"].compiled and not variants["expanded"].compiled
    n_pts = 2 * n + 1 if scheme == "hermite-simpson" else n + 1
    rng = np.random.default_rng(1)
    params = {"w": 2.5, "ref": rng.standard_normal((2, n_pts))}
    reference = variants.pop("expanded")
    _assert_same_functions(reference, variants, _random_points(reference, params, rng))


def test_compiled_solution_is_the_expanded_one(cache: Path) -> None:
    """Same NLP, same IPOPT: the same iterates up to rounding, so the same solution."""
    sols = {}
    for label, kw in {"expanded": {"expand": True}, "compiled": {}}.items():
        ocp = _nonlinear("hermite-simpson", 10, free_time=True)
        ocp.build(**kw)
        sols[label] = ocp.solve({"w": 1.0, "ref": np.zeros((2, 11))})
        assert sols[label].report.success, sols[label].report
    a, b = sols["expanded"], sols["compiled"]
    assert b.report.extra["compiled"] and not a.report.extra["compiled"]
    assert b.report.objective == pytest.approx(a.report.objective, rel=1e-8)
    np.testing.assert_allclose(b.raw["x"], a.raw["x"], atol=1e-6)


def _track_2d(n: int, **build):
    from gaitflow.model.osim import read_osim
    from gaitflow.ocp.contact import read_smooth_contacts
    from gaitflow.ocp.problems import build_track_2d

    model = read_osim(DATA / "2D_gait.osim")
    problem = build_track_2d(model, read_smooth_contacts(DATA / "2D_gait.osim"), n_intervals=n, final_time=0.47)
    if build:
        problem.ocp.build(**build)
    return problem


def test_track_2d_compiled_matches_expanded_at_random_states(cache: Path) -> None:
    """The gait model (contact spheres, inverse dynamics, GRF tracking): random coordinates
    within their ranges, speeds, accelerations and torques (Pinocchio-style random states)."""
    n = 2
    problems = {"expanded": _track_2d(n, expand=True), "blocks": _track_2d(n, compiled=False), "compiled": _track_2d(n)}
    ocp = problems["expanded"].ocp
    rng = np.random.default_rng(7)
    n_pts = 2 * n + 1
    nq = len(problems["expanded"].coordinates)
    params = {"q_ref": rng.standard_normal((nq, n_pts)) * 0.3, "grf_ref": rng.standard_normal((6, n_pts)) * 300,
              "w_q": 10.0, "w_grf": 1.0, "w_effort": 0.1}
    pvec = ocp._pack_parameters(params)
    lo, hi = ocp._lbx.copy(), ocp._ubx.copy()
    lo, hi = np.where(np.isfinite(lo), lo, -2.0), np.where(np.isfinite(hi), hi, 2.0)
    points = [(rng.uniform(np.maximum(lo, -2.0), np.minimum(hi, 2.0)), pvec, float(rng.uniform(0.5, 2)),
               rng.standard_normal(ocp._lbg.size)) for _ in range(3)]
    assert problems["compiled"].ocp.compiled
    _assert_same_functions(ocp, {k: v.ocp for k, v in problems.items() if k != "expanded"}, points)


def test_cache_is_reused_and_rebuilt_when_the_problem_changes(cache: Path) -> None:
    first = _nonlinear("hermite-simpson", 6, free_time=False)
    first.build()
    assert first.compiled and not first.cached_build
    assert first.library.parent == cache and first.library.exists()
    again = _nonlinear("hermite-simpson", 6, free_time=False)
    again.build()
    assert again.cached_build and again.library == first.library and again.cache_key == first.cache_key
    assert "compile_s" not in again.build_timings and "derive_s" not in again.build_timings
    sol = again.solve({"w": 1.0, "ref": np.zeros((2, 7))})
    assert sol.report.extra["cached_build"] and sol.report.extra["compiled"] and sol.report.extra["build_s"] > 0
    # a changed model (a constant inside the dynamics), mesh, scheme or nominal: a new key and library
    changed = {
        "dynamics": _nonlinear("hermite-simpson", 6, free_time=False, stiffness=3.5),
        "mesh": _nonlinear("hermite-simpson", 7, free_time=False),
        "scheme": _nonlinear("trapezoidal", 6, free_time=False),
    }
    nominal = _nonlinear("hermite-simpson", 6, free_time=False)
    nominal._states[0].nominal = np.array([1.0, 1.0])
    changed["nominal"] = nominal
    keys = {first.cache_key}
    for label, ocp in changed.items():
        ocp.build()
        assert not ocp.cached_build, label
        assert ocp.cache_key not in keys, label
        assert ocp.library.exists() and ocp.library != first.library, label
        keys.add(ocp.cache_key)
    # nothing half-written left behind
    assert sorted(p.suffix for p in cache.iterdir()) == [".so"] * len(keys)


def test_cache_key_is_the_same_in_another_process(cache: Path) -> None:
    """The key is a content hash (deterministic serialization), so reruns and parallel jobs share
    the library; a second process loads it instead of compiling."""
    ocp = _track_2d(3, compiled=True).ocp
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); from test_compiled import _track_2d; "
            "o = _track_2d(3, compiled=True).ocp; print(o.cache_key, o.cached_build, o.build_s)")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    key, cached, build_s = out.stdout.split()[-3:]
    assert key == ocp.cache_key
    assert cached == "True"
    assert float(build_s) < 5.0


def test_cached_build_of_track_2d_is_fast(cache: Path) -> None:
    start = time.perf_counter()
    cold = _track_2d(25).ocp
    cold_s = time.perf_counter() - start
    start = time.perf_counter()
    warm = _track_2d(25).ocp
    warm_s = time.perf_counter() - start
    assert cold.compiled and not cold.cached_build and warm.cached_build
    assert warm_s < 5.0 and warm_s < cold_s


def test_without_a_compiler_the_virtual_machine_with_a_warning(cache: Path, monkeypatch: pytest.MonkeyPatch,
                                                               caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setenv("GAITFLOW_COMPILE", "0")
    assert cmod.compiler() is None
    ocp = _nonlinear("hermite-simpson", 5, free_time=False)
    with caplog.at_level(logging.WARNING, logger="gaitflow.ocp.transcription"):
        ocp.build()
    assert not ocp.compiled and ocp.library is None
    assert any("virtual machine" in r.getMessage() for r in caplog.records)
    sol = ocp.solve({"w": 1.0, "ref": np.zeros((2, 6))})
    assert sol.report.success and sol.report.extra["compiled"] is False
    assert not cache.exists() or not any(cache.iterdir())


def test_warm_resolve_uses_the_same_library(cache: Path) -> None:
    ocp = _nonlinear("hermite-simpson", 8, free_time=False)
    ocp.build()
    params = {"w": 1.0, "ref": np.zeros((2, 9))}
    cold = ocp.solve(params)
    warm = ocp.solve({**params, "w": 1.5}, warm_start=cold)
    assert cold.report.success and warm.report.success
    assert warm.report.iterations < cold.report.iterations
    assert ocp.objective(params, cold) == pytest.approx(cold.report.objective, rel=1e-10)


def test_a_damaged_cached_library_is_rebuilt(cache: Path, caplog: pytest.LogCaptureFixture) -> None:
    """A cached file that does not load is rebuilt (the first build in another process: a process
    that has loaded a library keeps its mapping, so the damage has to happen outside it)."""
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); from test_compiled import _nonlinear; "
            "o = _nonlinear('trapezoidal', 5, free_time=False); o.build(); print(o.library)")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    library = Path(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                                  check=True).stdout.split()[-1])
    damaged = library.with_suffix(".tmp")
    damaged.write_bytes(b"not a shared library")
    damaged.replace(library)  # a new file (never overwrite a loaded library in place)
    again = _nonlinear("trapezoidal", 5, free_time=False)
    with caplog.at_level(logging.WARNING, logger="gaitflow.ocp.transcription"):
        again.build()
    assert again.compiled and not again.cached_build and again.library == library
    assert any("rebuilding" in r.getMessage() for r in caplog.records)
    assert again.solve({"w": 1.0, "ref": np.zeros((2, 6))}).report.success
