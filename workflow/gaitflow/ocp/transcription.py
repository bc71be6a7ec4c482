"""Direct collocation (trapezoidal, Hermite-Simpson) of optimal control problems with CasADi/IPOPT.

An :class:`OCP` collects named states and controls (with bounds and nominal scales), explicit
state equations x' = f(x, u, p), path constraints, integral (Lagrange) and endpoint (Mayer)
terms, endpoint constraints, fixed or free final time, and NLP parameters (weights, references,
task values). :meth:`OCP.build` transcribes it once into an ``nlpsol``; :meth:`OCP.solve` can be
called many times with new parameter values and warm starts, reusing the built solver.

Transcriptions (h = T / N):

- trapezoidal: x_{k+1} = x_k + h/2 (f_k + f_{k+1}); integrals by the trapezoid rule; path
  constraints at the N + 1 mesh points.
- Hermite-Simpson (separated, as Moco): midpoint states x_m = (x_k + x_{k+1})/2 + h/8 (f_k - f_{k+1}),
  x_{k+1} = x_k + h/6 (f_k + 4 f_m + f_{k+1}); integrals by Simpson's rule; midpoint controls equal
  the mean of their neighbours; path constraints at mesh points and midpoints.

Variables are scaled by their nominal values (x = nominal * x~) and defects by the state
nominals, so IPOPT works on quantities of order one.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
import pandas as pd

__all__ = ["OCP", "SolveReport", "Solution"]

SCHEMES = ("trapezoidal", "hermite-simpson")


def _column(value: Any) -> ca.SX:
    """A column of an expression or a list of expressions."""
    if isinstance(value, (list, tuple)):
        return ca.vertcat(*[ca.vec(ca.SX(v)) if not isinstance(v, ca.SX) else ca.vec(v) for v in value])
    return ca.vec(ca.SX(value) if not isinstance(value, ca.SX) else value)


@dataclass
class _Block:
    name: str
    size: int
    lower: np.ndarray
    upper: np.ndarray
    nominal: np.ndarray
    labels: list[str]
    interpolate_midpoint: bool = True


@dataclass
class SolveReport:
    """Outcome of one solve: data, not an exception (DESIGN: solver outcomes are data)."""

    status: str
    success: bool
    iterations: int
    wall_time_s: float
    objective: float
    max_constraint_violation: float
    extra: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in ("status", "success", "iterations", "wall_time_s", "objective",
                                              "max_constraint_violation")}
        d.update(self.extra)
        return d


@dataclass
class Solution:
    """Trajectories on the mesh points (midpoints dropped) and the report."""

    time: np.ndarray
    states: dict[str, np.ndarray]  # name -> (size, N + 1)
    controls: dict[str, np.ndarray]
    final_time: float
    report: SolveReport
    labels: dict[str, list[str]]
    raw: dict[str, np.ndarray] = field(default_factory=dict)  # x, lam_g, lam_x for warm starts

    def table(self) -> pd.DataFrame:
        """Wide table: time + one column per state/control label."""
        cols: dict[str, np.ndarray] = {"time": self.time}
        for group in (self.states, self.controls):
            for name, values in group.items():
                for label, row in zip(self.labels[name], values, strict=True):
                    cols[label] = row
        return pd.DataFrame(cols)


class OCP:
    """A collocation problem on ``n_intervals`` equal intervals."""

    def __init__(self, n_intervals: int, scheme: str = "hermite-simpson",
                 final_time: float | tuple[float, float] = 1.0, final_time_guess: float | None = None) -> None:
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        if n_intervals < 1:
            raise ValueError("n_intervals must be >= 1")
        self.n = n_intervals
        self.scheme = scheme
        self.free_time = isinstance(final_time, tuple)
        self.final_time = final_time
        self.final_time_guess = final_time_guess if final_time_guess is not None else (
            float(np.mean(final_time)) if self.free_time else float(final_time))
        self._states: list[_Block] = []
        self._controls: list[_Block] = []
        self._params: dict[str, ca.SX] = {}
        self._param_order: list[str] = []
        self._node_params: dict[str, ca.SX] = {}
        self._node_param_order: list[str] = []
        self._dynamics: Callable | None = None
        self._path: list[tuple[Callable, np.ndarray, np.ndarray, str]] = []
        self._integrals: list[Callable] = []
        self._mesh_integrals: list[Callable] = []
        self._endpoint_costs: list[Callable] = []
        self._endpoint_constraints: list[tuple[Callable, np.ndarray, np.ndarray, str]] = []
        self._solver = None

    # ---- declaration ----------------------------------------------------------------------

    def _block(self, name: str, size: int, lower, upper, nominal, labels) -> _Block:  # noqa: ANN001
        def full(v, default):  # noqa: ANN001, ANN202
            v = default if v is None else v
            return np.broadcast_to(np.asarray(v, dtype=float), (size,)).copy()

        labels = list(labels) if labels is not None else [f"{name}[{i}]" for i in range(size)]
        if len(labels) != size:
            raise ValueError(f"{name}: {len(labels)} labels for size {size}")
        return _Block(name, size, full(lower, -np.inf), full(upper, np.inf), full(nominal, 1.0), labels)

    def state(self, name: str, size: int, *, lower=None, upper=None, nominal=None, labels=None) -> None:  # noqa: ANN001
        self._states.append(self._block(name, size, lower, upper, nominal, labels))

    def control(self, name: str, size: int, *, lower=None, upper=None, nominal=None, labels=None,  # noqa: ANN001
                interpolate_midpoint: bool = True) -> None:
        """A control. Hermite-Simpson ties its midpoint value to the mean of its neighbours unless
        ``interpolate_midpoint`` is False (accelerations of implicit dynamics, as in Moco)."""
        block = self._block(name, size, lower, upper, nominal, labels)
        block.interpolate_midpoint = interpolate_midpoint
        self._controls.append(block)

    def parameter(self, name: str, size: int = 1) -> ca.SX:
        """An NLP parameter (set at solve time, e.g. weights or a reference); returns its symbol."""
        sym = ca.SX.sym(name, size)
        self._params[name] = sym
        self._param_order.append(name)
        return sym

    def node_parameter(self, name: str, size: int = 1) -> ca.SX:
        """A per-collocation-point NLP parameter (e.g. a tracking reference): inside dynamics, path
        and integral terms its symbol stands for the value at the current point; at solve time give a
        (size, n_points) array, or (size, N + 1) on the mesh (midpoints interpolated)."""
        sym = ca.SX.sym(name, size)
        self._node_params[name] = sym
        self._node_param_order.append(name)
        return sym

    def dynamics(self, f: Callable[[dict, dict, float], dict]) -> None:
        """x' = f(x, u, t): dicts of named state/control symbols -> dict state name -> derivative."""
        self._dynamics = f

    def path_constraint(self, g: Callable[[dict, dict, float], Any], lower, upper, name: str = "path") -> None:  # noqa: ANN001
        """lower <= g(x, u, t) <= upper at every mesh point (and midpoint, Hermite-Simpson)."""
        self._path.append((g, np.atleast_1d(np.asarray(lower, float)), np.atleast_1d(np.asarray(upper, float)), name))

    def integral(self, l: Callable[[dict, dict, float], Any], *, mesh_only: bool = False) -> None:  # noqa: E741
        """Add the integral of l(x, u, t) over the horizon to the objective: by the scheme's
        quadrature, or with ``mesh_only`` by the trapezoid rule on the N + 1 mesh points (for
        tracking a reference that is given on the mesh points: Hermite-Simpson midpoints would
        track its linear interpolation instead)."""
        (self._mesh_integrals if mesh_only else self._integrals).append(l)

    def endpoint_cost(self, m: Callable[[dict, dict, Any], Any]) -> None:
        """Add m(x(0), x(T), T) to the objective."""
        self._endpoint_costs.append(m)

    def endpoint_constraint(self, g: Callable[[dict, dict, Any], Any], lower, upper, name: str = "endpoint") -> None:  # noqa: ANN001
        """lower <= g(x(0), x(T), T) <= upper (periodicity, symmetry, average speed...)."""
        self._endpoint_constraints.append((g, np.atleast_1d(np.asarray(lower, float)),
                                           np.atleast_1d(np.asarray(upper, float)), name))

    # ---- helpers ---------------------------------------------------------------------------

    @property
    def nx(self) -> int:
        return sum(b.size for b in self._states)

    @property
    def nu(self) -> int:
        return sum(b.size for b in self._controls)

    def _split(self, blocks: Sequence[_Block], vec) -> dict[str, Any]:  # noqa: ANN001
        out, k = {}, 0
        for b in blocks:
            out[b.name] = vec[k:k + b.size]
            k += b.size
        return out

    def _cat(self, blocks: Sequence[_Block], values: Mapping[str, Any]) -> Any:
        return ca.vertcat(*[values[b.name] for b in blocks])

    @property
    def parameter_vector(self) -> ca.SX:
        return ca.vertcat(*[self._params[n] for n in self._param_order]) if self._param_order else ca.SX(0, 1)

    @property
    def node_parameter_vector(self) -> ca.SX:
        return (ca.vertcat(*[self._node_params[n] for n in self._node_param_order]) if self._node_param_order
                else ca.SX(0, 1))

    # ---- build -----------------------------------------------------------------------------

    def build(self, *, ipopt: Mapping[str, Any] | None = None, expand: bool = True) -> None:
        """Transcribe once into an IPOPT solver (reused by every :meth:`solve`); ``ipopt`` options
        override the defaults (tol 1e-6, adaptive barrier, MUMPS, quiet)."""
        if self._dynamics is None:
            raise ValueError("no dynamics declared")
        nx, nu, n = self.nx, self.nu, self.n
        x_nom = np.concatenate([b.nominal for b in self._states])
        u_nom = np.concatenate([b.nominal for b in self._controls]) if self._controls else np.zeros(0)
        xs, us, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), self.parameter_vector
        r = self.node_parameter_vector
        t = ca.SX.sym("t")
        xd, ud = self._split(self._states, xs), self._split(self._controls, us)
        fdict = self._dynamics(xd, ud, t)
        missing = [b.name for b in self._states if b.name not in fdict]
        if missing:
            raise ValueError(f"dynamics give no derivative for states {missing}")
        f = ca.Function("f", [xs, us, p, r, t], [self._cat(self._states, fdict)])
        lag = ca.Function("l", [xs, us, p, r, t], [sum((l(xd, ud, t) for l in self._integrals), ca.SX(0))])
        path_fns = [ca.Function(f"g_{name}", [xs, us, p, r, t], [_column(g(xd, ud, t))])
                    for g, _, _, name in self._path]

        hs = self.scheme == "hermite-simpson"
        n_pts = 2 * n + 1 if hs else n + 1  # HS: mesh points and midpoints interleaved
        xt = ca.MX.sym("X", nx, n_pts)
        ut = ca.MX.sym("U", nu, n_pts)
        tf = ca.MX.sym("T") if self.free_time else ca.MX(float(self.final_time))
        pm = ca.MX.sym("p", p.shape[0] + r.shape[0] * n_pts)
        p_global = pm[: p.shape[0]]
        R = ca.reshape(pm[p.shape[0]:], r.shape[0], n_pts)  # noqa: N806
        X = ca.DM(x_nom) * xt if nx else xt  # noqa: N806
        U = ca.DM(u_nom) * ut if nu else ut  # noqa: N806
        tau = np.linspace(0.0, 1.0, n_pts)
        times = tf * ca.DM(tau).T
        P = ca.repmat(p_global, 1, n_pts)  # noqa: N806
        F = f.map(n_pts)(X, U, P, R, times)  # noqa: N806
        L = lag.map(n_pts)(X, U, P, R, times)  # noqa: N806
        h = tf / n
        g, lbg, ubg = [], [], []
        scale = ca.DM(x_nom)
        if hs:
            k0, km, k1 = np.arange(0, n_pts - 1, 2), np.arange(1, n_pts, 2), np.arange(2, n_pts, 2)
            mid = (X[:, k0] + X[:, k1]) / 2 + h / 8 * (F[:, k0] - F[:, k1])
            g.append(ca.vec((X[:, km] - mid) / scale))
            g.append(ca.vec((X[:, k1] - X[:, k0] - h / 6 * (F[:, k0] + 4 * F[:, km] + F[:, k1])) / scale))
            size = nx * n * 2
            tied = np.concatenate([np.full(b.size, b.interpolate_midpoint) for b in self._controls]) if nu else []
            rows = np.flatnonzero(tied)
            if rows.size:
                sel = rows.tolist()
                g.append(ca.vec((U[sel, km] - (U[sel, k0] + U[sel, k1]) / 2) / ca.DM(u_nom[rows])))
                size += rows.size * n
            lbg.append(np.zeros(size))
            ubg.append(np.zeros(size))
            weights = np.zeros(n_pts)
            weights[k0] += 1
            weights[k1] += 1
            weights[km] += 4
            objective = h / 6 * ca.mtimes(L, ca.DM(weights))
        else:
            g.append(ca.vec((X[:, 1:] - X[:, :-1] - h / 2 * (F[:, 1:] + F[:, :-1])) / scale))
            lbg.append(np.zeros(nx * n))
            ubg.append(np.zeros(nx * n))
            weights = np.ones(n_pts)
            weights[[0, -1]] = 0.5
            objective = h * ca.mtimes(L, ca.DM(weights))
        if self._mesh_integrals:
            mesh_lag = ca.Function("l_mesh", [xs, us, p, r, t], [sum((l(xd, ud, t) for l in self._mesh_integrals),
                                                                      ca.SX(0))])
            nodes = list(range(0, n_pts, 2 if hs else 1))
            trapezoid = np.ones(n + 1)
            trapezoid[[0, -1]] = 0.5
            values = mesh_lag.map(n + 1)(X[:, nodes], U[:, nodes], P[:, nodes], R[:, nodes], times[:, nodes])
            objective = objective + h * ca.mtimes(values, ca.DM(trapezoid))
        for fn, (_, lo, hi, _) in zip(path_fns, self._path, strict=True):
            values = fn.map(n_pts)(X, U, P, R, times)
            g.append(ca.vec(values))
            m = values.shape[0]
            lbg.append(np.tile(np.broadcast_to(lo, (m,)), n_pts))
            ubg.append(np.tile(np.broadcast_to(hi, (m,)), n_pts))
        # endpoint terms: SX functions of (x(0), x(T), T, p), called on the first/last mesh states
        x0s, x1s, tfs = ca.SX.sym("x0", nx), ca.SX.sym("x1", nx), ca.SX.sym("tf")
        end_args = (self._split(self._states, x0s), self._split(self._states, x1s), tfs)
        end_inputs = [x0s, x1s, tfs, p]
        end_actual = [X[:, 0], X[:, -1], tf, p_global]
        if self._endpoint_costs:
            cost = ca.Function("m", end_inputs, [sum((m(*end_args) for m in self._endpoint_costs), ca.SX(0))])
            objective = objective + cost(*end_actual)
        for gfn, lo, hi, name in self._endpoint_constraints:
            value = ca.Function(f"e_{name}", end_inputs, [_column(gfn(*end_args))])(*end_actual)
            g.append(value)
            lbg.append(np.broadcast_to(lo, (value.shape[0],)).copy())
            ubg.append(np.broadcast_to(hi, (value.shape[0],)).copy())
        decision = ca.vertcat(ca.vec(xt), ca.vec(ut), *([tf] if self.free_time else []))
        g_all = ca.vertcat(*g)
        nlp = {"x": decision, "p": pm, "f": objective, "g": g_all}
        # expand: the mapped MX graph becomes one SX graph (slower to build, much faster to evaluate,
        # which pays off when a problem is solved many times)
        opts = {"ipopt.tol": 1e-6, "ipopt.mu_strategy": "adaptive", "ipopt.linear_solver": "mumps",
                "ipopt.print_level": 0, "print_time": False, "ipopt.max_iter": 3000, "expand": expand}
        opts.update(dict(ipopt or {}))
        self._solver = ca.nlpsol("solver", "ipopt", nlp, opts)
        # warm re-solves (IOC, sweeps): a second solver on the same NLP that starts from the given
        # primal-dual point with a small barrier parameter, built on first use
        self._nlp, self._opts, self._warm_solver = nlp, opts, None
        self._lbg, self._ubg = np.concatenate(lbg), np.concatenate(ubg)
        self._n_pts = n_pts
        self._x_nom, self._u_nom = x_nom, u_nom
        self._g_fn = ca.Function("g", [decision, pm], [g_all])
        self._f_fn = None  # the objective alone, made on the first objective() call
        self._bounds()

    def _bounds(self) -> None:
        lx = np.concatenate([b.lower / b.nominal for b in self._states])
        ux = np.concatenate([b.upper / b.nominal for b in self._states])
        lu = np.concatenate([b.lower / b.nominal for b in self._controls]) if self._controls else np.zeros(0)
        uu = np.concatenate([b.upper / b.nominal for b in self._controls]) if self._controls else np.zeros(0)
        lbx = [np.tile(lx, self._n_pts), np.tile(lu, self._n_pts)]
        ubx = [np.tile(ux, self._n_pts), np.tile(uu, self._n_pts)]
        if self.free_time:
            lbx.append([self.final_time[0]])
            ubx.append([self.final_time[1]])
        self._lbx, self._ubx = np.concatenate(lbx), np.concatenate(ubx)

    def set_bounds(self, name: str, lower=None, upper=None) -> None:  # noqa: ANN001
        """Change a state/control's bounds after :meth:`build` (no rebuild needed)."""
        for b in (*self._states, *self._controls):
            if b.name == name:
                if lower is not None:
                    b.lower = np.broadcast_to(np.asarray(lower, float), (b.size,)).copy()
                if upper is not None:
                    b.upper = np.broadcast_to(np.asarray(upper, float), (b.size,)).copy()
                self._bounds()
                return
        raise KeyError(name)

    # ---- solve -----------------------------------------------------------------------------

    def mesh_times(self, final_time: float | None = None) -> np.ndarray:
        """Times of all collocation points (HS: mesh points and midpoints)."""
        tf = self.final_time_guess if final_time is None else final_time
        n_pts = 2 * self.n + 1 if self.scheme == "hermite-simpson" else self.n + 1
        return np.linspace(0.0, tf, n_pts)

    def initial_guess(self, guess: Mapping[str, np.ndarray] | None = None, final_time: float | None = None) -> np.ndarray:
        """Decision vector from trajectories ``name -> (size, n_points)`` (or (size,) constants).
        Trajectories given on the N + 1 mesh points are interpolated to the midpoints."""
        guess = dict(guess or {})
        n_pts = self._n_pts
        parts = []
        for blocks in (self._states, self._controls):
            rows = []
            for b in blocks:
                value = guess.get(b.name)
                if value is None:  # bounded: mid-range; otherwise zero (moved into its bounds)
                    bounded = np.isfinite(b.lower) & np.isfinite(b.upper)
                    mid = np.where(bounded, (np.where(bounded, b.lower, 0) + np.where(bounded, b.upper, 0)) / 2, 0.0)
                    value = np.where(bounded, mid, np.clip(0.0, b.lower, b.upper))
                value = np.asarray(value, dtype=float)
                if value.ndim == 1:
                    value = np.repeat(value[:, None], n_pts, axis=1)
                rows.append(self._to_points(value) / b.nominal[:, None])
            if rows:
                parts.append(np.vstack(rows).ravel(order="F"))
        if self.free_time:
            parts.append([self.final_time_guess if final_time is None else final_time])
        return np.concatenate(parts)

    def _to_points(self, value: np.ndarray) -> np.ndarray:
        """(rows, N + 1) mesh values or (rows, n_points) -> (rows, n_points), midpoints interpolated."""
        if value.shape[1] == self._n_pts:
            return value
        src = np.linspace(0, 1, value.shape[1])
        dst = np.linspace(0, 1, self._n_pts)
        return np.vstack([np.interp(dst, src, row) for row in value])

    def _pack_parameters(self, parameters: Mapping[str, Any] | None) -> np.ndarray:
        """The NLP parameter vector of named values (global parameters, then node parameters on
        the collocation points)."""
        parameters = dict(parameters or {})
        missing = [n for n in self._param_order if n not in parameters]
        if missing:
            raise ValueError(f"no value for NLP parameters {missing}")
        missing = [n for n in self._node_param_order if n not in parameters]
        if missing:
            raise ValueError(f"no value for node parameters {missing}")
        parts = [np.broadcast_to(np.asarray(parameters[n], float), (self._params[n].shape[0],))
                 for n in self._param_order]
        node_rows = []
        for n in self._node_param_order:
            size = self._node_params[n].shape[0]
            value = np.asarray(parameters[n], dtype=float).reshape(size, -1)
            node_rows.append(self._to_points(value))
        if node_rows:
            parts.append(np.vstack(node_rows).ravel(order="F"))
        pvec = np.concatenate(parts) if parts else np.zeros(0)
        return pvec

    def objective(self, parameters: Mapping[str, Any] | None, motion: Solution | Mapping[str, np.ndarray]) -> float:
        """The NLP objective of a motion with the given parameter values, without solving: a
        :class:`Solution` of this OCP (its full decision vector, midpoints included) or trajectories
        as for :meth:`initial_guess` (mesh-point values interpolated to the midpoints)."""
        if self._solver is None:
            self.build()
        if self._f_fn is None:
            self._f_fn = ca.Function("f", [self._nlp["x"], self._nlp["p"]], [self._nlp["f"]])
        x = motion.raw["x"] if isinstance(motion, Solution) and "x" in motion.raw else self.initial_guess(motion)
        return float(self._f_fn(x, self._pack_parameters(parameters)))

    def solve(self, parameters: Mapping[str, Any] | None = None, guess: Mapping[str, np.ndarray] | None = None, *,
              warm_start: Solution | None = None, final_time_guess: float | None = None,
              extra_report: Callable[[Solution], dict[str, float]] | None = None) -> Solution:
        """Solve with parameter values; start from ``guess`` or warm-start from a previous solution."""
        if self._solver is None:
            self.build()
        pvec = self._pack_parameters(parameters)
        args = {"p": pvec, "lbx": self._lbx, "ubx": self._ubx, "lbg": self._lbg, "ubg": self._ubg}
        solver = self._solver
        if warm_start is not None and "x" in warm_start.raw:
            args.update({"x0": warm_start.raw["x"], "lam_g0": warm_start.raw["lam_g"], "lam_x0": warm_start.raw["lam_x"]})
            if self._warm_solver is None:
                opts = dict(self._opts)
                opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4,
                             "ipopt.warm_start_bound_push": 1e-8, "ipopt.warm_start_mult_bound_push": 1e-8,
                             "ipopt.warm_start_slack_bound_push": 1e-8})
                self._warm_solver = ca.nlpsol("solver_warm", "ipopt", self._nlp, opts)
            solver = self._warm_solver
        else:
            args["x0"] = self.initial_guess(guess, final_time_guess)
        start = time.perf_counter()
        out = solver(**args)
        wall = time.perf_counter() - start
        stats = solver.stats()
        x = np.array(out["x"]).ravel()
        gval = np.array(self._g_fn(x, pvec)).ravel()
        viol = float(np.max(np.concatenate([[0.0], self._lbg - gval, gval - self._ubg]))) if gval.size else 0.0
        report = SolveReport(status=str(stats.get("return_status", "unknown")), success=bool(stats.get("success", False)),
                             iterations=int(stats.get("iter_count", -1)), wall_time_s=wall,
                             objective=float(out["f"]), max_constraint_violation=viol)
        # where the time goes: CasADi's per-callback wall times (objective, constraints, their
        # derivatives, Lagrangian Hessian); the rest of the wall time is IPOPT itself (MUMPS)
        timing = {k: float(v) for k, v in stats.items() if k.startswith("t_wall_nlp_") and isinstance(v, float | int)}
        report.extra.update(timing)
        report.extra["t_wall_ipopt_internal"] = max(0.0, wall - sum(timing.values()))
        sol = self._unpack(x, report)
        sol.raw = {"x": x, "lam_g": np.array(out["lam_g"]).ravel(), "lam_x": np.array(out["lam_x"]).ravel()}
        if extra_report is not None:
            report.extra.update(extra_report(sol))
        return sol

    def _unpack(self, x: np.ndarray, report: SolveReport) -> Solution:
        nx, nu, n_pts = self.nx, self.nu, self._n_pts
        xs = x[: nx * n_pts].reshape((nx, n_pts), order="F") * self._x_nom[:, None]
        us = x[nx * n_pts: (nx + nu) * n_pts].reshape((nu, n_pts), order="F") * (self._u_nom[:, None] if nu else 1)
        tf = float(x[-1]) if self.free_time else float(self.final_time)
        step = 2 if self.scheme == "hermite-simpson" else 1
        xs, us = xs[:, ::step], us[:, ::step]
        states, controls, labels = {}, {}, {}
        k = 0
        for b in self._states:
            states[b.name] = xs[k:k + b.size]
            labels[b.name] = b.labels
            k += b.size
        k = 0
        for b in self._controls:
            controls[b.name] = us[k:k + b.size]
            labels[b.name] = b.labels
            k += b.size
        return Solution(np.linspace(0.0, tf, self.n + 1), states, controls, tf, report, labels)
