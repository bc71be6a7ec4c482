"""Bilevel inverse optimal control of force sharing (and max-bilevel).

    w* = argmin_{w in simplex} L(w),  L(w) = sum_{cycles, frames} || f_data - f*(w) ||^2

with f*(w) the solution of the direct problem (any :class:`gaitflow.ioc.protocols.WeightedSolver`;
in the force_sharing study all frames in one solve). Max-bilevel maximises L instead (the worst
retrievable objective).

- Global phase: a regular grid on the K-simplex (:func:`simplex_grid`: all w = n / resolution
  with integer n >= 0 summing to ``resolution``; C(resolution + K - 1, K - 1) points), each point
  one warm-started direct solve, taken in batches of consecutive points.
- Local phase from the ``n_starts`` best grid points: Gauss-Newton on the simplex for the
  minimisation (the step solves min_v ||J v - (f_data - f*(w) + J w)||^2 over the simplex with
  J = df*/dw from :meth:`DirectSolver.sensitivity`, then a backtracking line search on L, with
  Levenberg-Marquardt damping when the step fails);
  projected gradient ascent (gradient -2 J^T (f_data - f*)) for max-bilevel.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gaitflow.errors import SolverError
from gaitflow.ioc.inverse_kkt import simplex_lstsq
from gaitflow.ioc.protocols import WeightedSolution as DirectSolution
from gaitflow.ioc.protocols import WeightedSolver as DirectSolver

__all__ = ["simplex_grid", "project_simplex", "BilevelResult", "GridEvaluation", "evaluate_grid", "bilevel",
           "outer_loss"]


def simplex_grid(k: int, resolution: int) -> np.ndarray:
    """All points of the K-simplex with coordinates in {0, 1/resolution, ..., 1} (stars and bars),
    shape (C(resolution + k - 1, k - 1), k), vertices first."""
    if k < 1 or resolution < 1:
        raise ValueError(f"simplex_grid needs k >= 1 and resolution >= 1, got {k}, {resolution}")
    points = []
    for bars in itertools.combinations(range(resolution + k - 1), k - 1):
        edges = (-1, *bars, resolution + k - 1)
        points.append([edges[i + 1] - edges[i] - 1 for i in range(k)])
    grid = np.asarray(points, dtype=float) / resolution
    assert len(grid) == math.comb(resolution + k - 1, k - 1)
    order = np.argsort(-(grid.max(axis=1)), kind="stable")  # vertices first
    return grid[order]


def project_simplex(v: np.ndarray) -> np.ndarray:
    """Euclidean projection onto the probability simplex (Held et al. 1974 / Duchi et al. 2008)."""
    v = np.asarray(v, dtype=float)
    u = np.sort(v)[::-1]
    css = np.cumsum(u) - 1.0
    rho = np.nonzero(u - css / np.arange(1, len(v) + 1) > 0)[0][-1]
    return np.maximum(v - css[rho] / (rho + 1.0), 0.0)


def outer_loss(reference: np.ndarray, sol: DirectSolution) -> float:
    return float(np.sum((np.asarray(reference) - sol.forces) ** 2))


@dataclass
class BilevelResult:
    weights: np.ndarray
    loss: float
    solution: DirectSolution
    maximise: bool
    grid: np.ndarray
    grid_loss: np.ndarray
    starts: list[dict[str, Any]] = field(default_factory=list)
    report: dict[str, Any] = field(default_factory=dict)


def _local_min(solver: DirectSolver, ref: np.ndarray, w: np.ndarray, sol: DirectSolution, max_iter: int,
               tol: float) -> tuple[np.ndarray, DirectSolution, float, int]:
    """Gauss-Newton on the simplex with a backtracking line search, Levenberg-Marquardt damping
    (min ||J v - c||^2 + lam ||v - w||^2) when the full step does not decrease L."""
    loss = outer_loss(ref, sol)
    it = 0
    damping = 0.0
    for _ in range(max_iter):
        it += 1
        jac = solver.sensitivity(w, sol)
        resid = (ref - sol.forces).ravel()
        q, r = np.linalg.qr(jac)  # ||J v - c|| = ||R v - Q^T c|| + const: a K x K problem
        c = q.T @ (resid + jac @ w)
        scale = max(float(np.sum(r**2)) / len(w), 1e-30)
        accepted, converged = False, False
        floor = 1e-14 * float(np.sum(ref**2))  # below this L is solver noise
        if loss <= floor:
            break
        for _ in range(6):
            if damping > 0:
                root = np.sqrt(damping)
                v, _, _ = simplex_lstsq(np.vstack([r, root * np.eye(len(w))]), np.concatenate([c, root * w]), len(w))
            else:
                v, _, _ = simplex_lstsq(r, c, len(w))
            d = v - w
            predicted = float(np.sum((r @ w - c) ** 2) - np.sum((r @ v - c) ** 2))
            if np.max(np.abs(d)) < tol or predicted <= 1e-9 * loss:
                converged = True
                break
            for step in (1.0, 0.3):
                w_new = project_simplex(w + step * d)
                sol_new = solver.solve(w_new, warm=sol)
                loss_new = outer_loss(ref, sol_new)
                if sol_new.success and loss_new < loss:
                    accepted = True
                    break
            if accepted:
                damping = damping / 10.0 if damping > 1e-6 * scale else 0.0
                break
            damping = max(10.0 * damping, 1e-4 * scale)
        if converged or not accepted:
            break
        moved = np.max(np.abs(w_new - w))
        w, sol, loss = w_new, sol_new, loss_new
        if moved < tol:
            break
    return w, sol, loss, it


def _local_max(solver: DirectSolver, ref: np.ndarray, w: np.ndarray, sol: DirectSolution, max_iter: int,
               tol: float) -> tuple[np.ndarray, DirectSolution, float, int]:
    loss = outer_loss(ref, sol)
    it = 0
    alpha = None
    for _ in range(max_iter):
        it += 1
        jac = solver.sensitivity(w, sol)
        grad = -2.0 * jac.T @ (ref - sol.forces).ravel()
        if alpha is None:
            alpha = 0.5 / max(np.max(np.abs(grad)), 1e-30)
        accepted = False
        for _ in range(6):
            w_new = project_simplex(w + alpha * grad)
            if np.max(np.abs(w_new - w)) < tol:
                break
            sol_new = solver.solve(w_new, warm=sol)
            loss_new = outer_loss(ref, sol_new)
            if sol_new.success and loss_new > loss:
                accepted = True
                break
            alpha *= 0.5
        if not accepted:
            break
        w, sol, loss = w_new, sol_new, loss_new
        alpha *= 2.0
    return w, sol, loss, it


@dataclass
class GridEvaluation:
    """The global phase: L at every grid point (NaN where the direct solve failed) and the solutions."""

    grid: np.ndarray
    losses: np.ndarray
    solutions: list[DirectSolution | None]
    wall_time_s: float
    failed: int

    def vertex_solution(self, k: int) -> DirectSolution | None:
        """The solution at the k-th vertex e_k (phi_k alone), if the grid has it."""
        hits = np.flatnonzero(np.all(np.isclose(self.grid, np.eye(self.grid.shape[1])[k]), axis=1))
        return self.solutions[int(hits[0])] if len(hits) else None


def evaluate_grid(solver: DirectSolver, reference: np.ndarray, grid: np.ndarray,
                  batch_size: int = 50) -> GridEvaluation:
    """One direct solve per grid point, warm-started along each batch of consecutive points."""
    ref = np.asarray(reference, dtype=float)
    start = time.perf_counter()
    losses = np.full(len(grid), np.nan)
    solutions: list[DirectSolution | None] = [None] * len(grid)
    failed = 0
    for b0 in range(0, len(grid), batch_size):
        warm = None
        for i in range(b0, min(b0 + batch_size, len(grid))):
            sol = solver.solve(grid[i], warm=warm)
            if sol.success:
                losses[i] = outer_loss(ref, sol)
                solutions[i] = sol
                warm = sol
            else:
                failed += 1
    return GridEvaluation(np.asarray(grid), losses, solutions, time.perf_counter() - start, failed)


def bilevel(solver: DirectSolver, reference: np.ndarray, *, resolution: int = 2, n_starts: int = 3,
            max_iter: int = 30, tol: float = 1e-9, maximise: bool = False, batch_size: int = 50,
            grid: np.ndarray | None = None, evaluation: GridEvaluation | None = None) -> BilevelResult:
    """Bilevel (or max-bilevel) weights for reference forces (n_t, n_m) of the solver's frames.
    ``evaluation`` reuses a global phase already run (e.g. shared by bilevel and max-bilevel)."""
    ref = np.asarray(reference, dtype=float)
    start_time = time.perf_counter()
    if evaluation is None:
        grid = simplex_grid(solver.n_k, resolution) if grid is None else np.asarray(grid, dtype=float)
        evaluation = evaluate_grid(solver, ref, grid, batch_size)
    grid, losses = evaluation.grid, evaluation.losses
    sign = -1.0 if maximise else 1.0
    ranked = [i for i in np.argsort(sign * losses) if np.isfinite(losses[i])][: max(1, n_starts)]
    best: tuple[float, np.ndarray, DirectSolution] | None = None
    starts = []
    for i in ranked:
        w0 = grid[i]
        sol0 = evaluation.solutions[i]
        local = _local_max if maximise else _local_min
        w, sol, loss, iters = local(solver, ref, w0.copy(), sol0, max_iter, tol)
        starts.append({"grid_index": int(i), "grid_weights": w0.tolist(), "grid_loss": float(losses[i]),
                       "weights": w.tolist(), "loss": loss, "iterations": iters})
        if best is None or sign * loss < sign * best[0]:
            best = (loss, w, sol)
    if best is None:
        raise SolverError(f"bilevel: every one of the {len(grid)} grid solves failed (status of the last: see the log)")
    report = {"grid_points": int(len(grid)), "grid_failed": evaluation.failed,
              "grid_wall_time_s": evaluation.wall_time_s, "wall_time_s": time.perf_counter() - start_time,
              "resolution": resolution, "n_starts": len(ranked), "status": best[2].status}
    return BilevelResult(weights=best[1], loss=best[0], solution=best[2], maximise=maximise, grid=grid,
                         grid_loss=losses, starts=starts, report=report)
