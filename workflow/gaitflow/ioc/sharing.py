"""The direct force-sharing problem for all frames at once, and its sensitivity to the weights.

One NLP holds every frame of a data set (frames are independent, so the NLP is block
separable and IPOPT's sparse factorisation costs about what one frame costs times n_t). The
variables, per frame t, are

- ``x_t = (f_t - f_min,t) / (f_max,t - f_min,t)`` in [0, 1]^n (the forces, scaled);
- ``r_kt`` for every mean term with root p > 1 (lifted: ``r_kt = sum_i h_kti``, so the Hessian
  stays diagonal in x and the objective is ``w_k r_kt^(1/p)``);
- ``s_kt`` for every max term (epigraph: ``g_kti <= s_kt``, objective ``w_k s_kt``),

with the torque constraints ``A_t (f_min,t + D_t x_t) = tau_t``. The weights w are an NLP
parameter: the problem is built once and re-solved (warm) for every w of an IOC search.

Sensitivity: at a solution with multipliers, for the active set (equalities, active epigraph
rows, active bounds) the KKT conditions ``sum_k w_k grad Phi_k + C^T lambda = 0, C z = c`` are
differentiated in w (objective linear in w):

    [H  C^T] [dz/dw     ]   [-G]
    [C   0 ] [dlambda/dw] = [ 0]      G = [grad Phi_1 ... grad Phi_K]

with H the Hessian of the Lagrangian (:meth:`DirectSolver.sensitivity`; held against finite
differences in the tests).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from gaitflow.errors import DataError
from gaitflow.ioc.objectives import FrameData, Term, term_expression

__all__ = ["DirectSolver", "DirectSolution", "feasible_frames", "DEFAULT_IPOPT"]

DEFAULT_IPOPT: dict[str, Any] = {"tol": 1e-10, "max_iter": 500, "linear_solver": "mumps", "print_level": 0,
                                 "mu_strategy": "adaptive"}


@dataclass
class DirectSolution:
    """Forces (n_t, n_m, N) of one solve with its solver report."""

    forces: np.ndarray
    z: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    status: str
    success: bool
    iterations: int
    wall_time_s: float
    objective: float
    constraint_violation: float
    report: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {"status": self.status, "success": self.success, "iterations": self.iterations,
                "wall_time_s": self.wall_time_s, "objective": self.objective,
                "constraint_violation": self.constraint_violation}


def feasible_frames(data: FrameData, tol: float = 1e-6) -> np.ndarray:
    """Boolean mask of the frames where A_t f = tau_t has a solution in the force bounds
    (one sparse LP over all frames: min sum |slack|)."""
    from scipy.optimize import linprog

    n_t, n_j, n_m = data.moment_arms.shape
    span = data.f_max - data.f_min
    blocks = [sp.csr_matrix(data.moment_arms[t] * span[t]) for t in range(n_t)]
    a_x = sp.block_diag(blocks, format="csr")
    eye = sp.identity(n_t * n_j, format="csr")
    a_eq = sp.hstack([a_x, eye, -eye], format="csr")
    rhs = (data.torques - np.einsum("tjm,tm->tj", data.moment_arms, data.f_min)).ravel()
    cost = np.concatenate([np.zeros(n_t * n_m), np.ones(2 * n_t * n_j)])
    bounds = [(0.0, 1.0)] * (n_t * n_m) + [(0.0, None)] * (2 * n_t * n_j)
    res = linprog(cost, A_eq=a_eq, b_eq=rhs, bounds=bounds, method="highs")
    if res.status != 0:
        raise DataError(f"feasibility LP failed: {res.message}", key="frames")
    slack = res.x[n_t * n_m:].reshape(2, n_t, n_j).sum(axis=0).sum(axis=1)
    scale = np.maximum(1.0, np.abs(data.torques).sum(axis=1))
    return slack <= tol * scale


class DirectSolver:
    """The direct problem over all frames of ``data`` with objective sum_k w_k phi_k (terms
    already normalised), built once; :meth:`solve` takes the weights (any scale; only ratios
    matter) and an optional warm start."""

    def __init__(self, data: FrameData, terms: Sequence[Term], ipopt: Mapping[str, Any] | None = None) -> None:
        import casadi as ca

        self.data = data
        self.terms = list(terms)
        n_t, n_j, n_m = data.moment_arms.shape
        self.n_t, self.n_m, self.n_k = n_t, n_m, len(self.terms)
        span = data.f_max - data.f_min
        self.span = span
        x = ca.SX.sym("x", n_m, n_t)
        w = ca.SX.sym("w", self.n_k)
        blocks_x: list[Any] = [ca.vec(x)]
        g_parts: list[Any] = []
        lbg: list[np.ndarray] = []
        ubg: list[np.ndarray] = []
        kinds: list[str] = []
        # torque equalities: (A_t D_t) x_t = tau_t - A_t f_min,t  (n_j x n_t)
        a_scaled = data.moment_arms * span[:, None, :]
        rows = []
        for j in range(n_j):
            rows.append(ca.sum1(ca.DM(a_scaled[:, j, :].T) * x))
        torque = ca.vertcat(*rows)
        rhs = (data.torques - np.einsum("tjm,tm->tj", data.moment_arms, data.f_min)).T
        g_parts.append(ca.vec(torque))
        lbg.append(rhs.ravel(order="F"))
        ubg.append(rhs.ravel(order="F"))
        kinds += ["torque"] * (n_j * n_t)
        phis: list[Any] = []
        lb_extra: list[np.ndarray] = []
        ub_extra: list[np.ndarray] = []
        x0_extra: list[np.ndarray] = []
        self._lifted: list[tuple[int, int]] = []  # (term, offset in z)
        offset = n_m * n_t
        mid = np.full((n_m, n_t), 0.5)
        for k, term in enumerate(self.terms):
            gk, hk = term_expression(term, x, data.f_min, span)
            if term.kind == "max":
                s = ca.SX.sym(f"s{k}", 1, n_t)
                blocks_x.append(ca.vec(s))
                g_parts.append(ca.vec(gk - ca.repmat(s, n_m, 1)))
                lbg.append(np.full(n_m * n_t, -np.inf))
                ubg.append(np.zeros(n_m * n_t))
                kinds += [f"max{k}"] * (n_m * n_t)
                phis.append(ca.sum2(s))
                g_mid = term.a * (data.f_min + 0.5 * span) + term.b
                lb_extra.append(np.full(n_t, -np.inf))
                ub_extra.append(np.full(n_t, np.inf))
                x0_extra.append(g_mid.max(axis=1) + 1e-3 * np.abs(g_mid).max())
                self._lifted.append((k, offset))
                offset += n_t
            elif term.root == 1.0:
                phis.append(ca.sum2(hk))
            else:
                r = ca.SX.sym(f"r{k}", 1, n_t)
                blocks_x.append(ca.vec(r))
                g_parts.append(ca.vec(r - hk))
                lbg.append(np.zeros(n_t))
                ubg.append(np.zeros(n_t))
                kinds += [f"lift{k}"] * n_t
                phis.append(ca.sum2(r ** (1.0 / term.root)))
                lb_extra.append(np.zeros(n_t))
                ub_extra.append(np.full(n_t, np.inf))
                h_mid = ca.Function("h", [x], [hk])(mid).full().ravel()
                x0_extra.append(np.maximum(h_mid, 1e-12))
                self._lifted.append((k, offset))
                offset += n_t
        z = ca.vertcat(*blocks_x)
        self.n_z = int(z.numel())
        phi = ca.vertcat(*phis)
        g = ca.vertcat(*g_parts)
        self.kinds = np.asarray(kinds)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.lbx = np.concatenate([np.zeros(n_m * n_t), *lb_extra])
        self.ubx = np.concatenate([np.ones(n_m * n_t), *ub_extra])
        self.x0 = np.concatenate([mid.ravel(order="F"), *x0_extra])
        objective = ca.dot(w, phi)
        opts = {**DEFAULT_IPOPT, **dict(ipopt or {})}
        opts.setdefault("print_level", 0)
        self.solver = ca.nlpsol("force_sharing", "ipopt", {"x": z, "p": w, "f": objective, "g": g},
                                {"ipopt": opts, "print_time": False, "error_on_fail": False})
        lam = ca.SX.sym("lam", g.numel())
        lagrangian = objective + ca.dot(lam, g)
        self._hess = ca.Function("lag_hessian", [z, w, lam], [ca.hessian(lagrangian, z)[0]])
        self._grad_phi = ca.Function("grad_phi", [z], [ca.jacobian(phi, z)])
        self._jac_g = ca.Function("jac_g", [z], [ca.jacobian(g, z)])
        self._phi = ca.Function("phi", [z], [phi])
        self._g = ca.Function("g", [z], [g])
        self._last: DirectSolution | None = None

    # -- helpers ---------------------------------------------------------------------------
    def forces_of(self, z: np.ndarray) -> np.ndarray:
        x = np.asarray(z[: self.n_m * self.n_t]).reshape(self.n_t, self.n_m)
        return self.data.f_min + self.span * x

    def lift(self, forces: np.ndarray) -> np.ndarray:
        """The variable vector z of given forces (lifted r and epigraph s at their values)."""
        x = (np.asarray(forces, dtype=float) - self.data.f_min) / self.span
        parts = [x.ravel()]
        for k, _ in self._lifted:
            parts.append(self.terms[k].inner(forces))
        return np.concatenate(parts)

    # -- solve -----------------------------------------------------------------------------
    def solve(self, weights: Sequence[float], warm: DirectSolution | None = None) -> DirectSolution:
        w = np.asarray(weights, dtype=float)
        if w.shape != (self.n_k,) or np.any(w < 0) or w.sum() <= 0:
            raise DataError(f"weights must be {self.n_k} non-negative numbers, not all zero; got {w}", key="weights")
        w = w / w.sum()
        args: dict[str, Any] = {"p": w, "lbx": self.lbx, "ubx": self.ubx, "lbg": self.lbg, "ubg": self.ubg}
        if warm is not None:
            args.update(x0=warm.z, lam_g0=warm.lam_g, lam_x0=warm.lam_x)
        else:
            args["x0"] = self.x0
        start = time.perf_counter()
        out = self.solver(**args)
        wall = time.perf_counter() - start
        stats = self.solver.stats()
        z = np.asarray(out["x"]).ravel()
        g = np.asarray(out["g"]).ravel()
        viol = float(np.max(np.concatenate([np.maximum(self.lbg - g, 0), np.maximum(g - self.ubg, 0), [0.0]])))
        sol = DirectSolution(forces=self.forces_of(z), z=z, lam_g=np.asarray(out["lam_g"]).ravel(),
                             lam_x=np.asarray(out["lam_x"]).ravel(), status=str(stats.get("return_status")),
                             success=bool(stats.get("success")), iterations=int(stats.get("iter_count", -1)),
                             wall_time_s=wall, objective=float(out["f"]), constraint_violation=viol)
        self._last = sol
        return sol

    # -- sensitivity -----------------------------------------------------------------------
    def active_constraints(self, sol: DirectSolution, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """(rows of g, entries of z) active at the solution: every equality; inequalities and
        bounds within ``tol`` of their bound with a non-zero multiplier."""
        g = np.asarray(self._g(sol.z)).ravel()
        eq = self.lbg == self.ubg
        ineq_active = (~eq) & (g > self.ubg - tol) & (sol.lam_g > 1e-9)
        rows = np.flatnonzero(eq | ineq_active)
        bound = ((sol.z < self.lbx + tol) & (sol.lam_x < -1e-9)) | ((sol.z > self.ubx - tol) & (sol.lam_x > 1e-9))
        return rows, np.flatnonzero(bound)

    def sensitivity(self, weights: Sequence[float], sol: DirectSolution, regularisation: float = 1e-10) -> np.ndarray:
        """d forces / d w: (n_t * n_m, K) in N per unit weight, at a solution of :meth:`solve`
        for ``weights`` (taken as given, i.e. not renormalised: for weights on the simplex this
        is the derivative along any direction in it)."""
        w = np.asarray(weights, dtype=float)
        w = w / w.sum()
        rows, bounds = self.active_constraints(sol)
        h = sp.csc_matrix(self._hess(sol.z, w, sol.lam_g).sparse())
        jac = sp.csr_matrix(self._jac_g(sol.z).sparse())[rows]
        eb = sp.csr_matrix((np.ones(len(bounds)), (np.arange(len(bounds)), bounds)), shape=(len(bounds), self.n_z))
        c = sp.vstack([jac, eb], format="csc")
        n_c = c.shape[0]
        kkt = sp.bmat([[h + regularisation * sp.identity(self.n_z), c.T], [c, -regularisation * sp.identity(n_c)]],
                      format="csc")
        grad = sp.csr_matrix(self._grad_phi(sol.z).sparse()).T.toarray()  # n_z x K
        rhs = np.vstack([-grad, np.zeros((n_c, self.n_k))])
        dz = spla.splu(kkt).solve(rhs)[: self.n_z]
        dx = dz[: self.n_m * self.n_t]  # frame-major: index t * n_m + i
        return dx * self.span.ravel()[:, None]

    # -- inverse KKT pieces ----------------------------------------------------------------
    def stationarity_blocks(self, forces: np.ndarray, tol: float = 1e-6) -> dict[str, Any]:
        """At given forces (clipped into the bounds): G = [grad Phi_k] (n_z x K), the Jacobian
        of the equality rows (free multipliers), of the active epigraph rows (multipliers >= 0)
        and the active bounds (lower: multiplier <= 0 in CasADi's sign, upper: >= 0)."""
        f = np.clip(np.asarray(forces, dtype=float), self.data.f_min, self.data.f_max)
        z = self.lift(f)
        # epigraph variables sit exactly at their max: the argmax rows are active
        g = np.asarray(self._g(z)).ravel()
        eq = self.lbg == self.ubg
        scale = np.maximum(1.0, np.abs(g))
        active_ineq = (~eq) & (g > self.ubg - tol * scale)
        jac = sp.csr_matrix(self._jac_g(z).sparse())
        lower = np.flatnonzero(z < self.lbx + tol)
        upper = np.flatnonzero(z > self.ubx - tol)
        grad = sp.csc_matrix(self._grad_phi(z).sparse()).T.tocsc()
        return {"z": z, "G": grad, "J_eq": jac[np.flatnonzero(eq)], "J_ineq": jac[np.flatnonzero(active_ineq)],
                "lower": lower, "upper": upper}

    def phi_values(self, forces: np.ndarray) -> np.ndarray:
        """Phi_k (summed over frames) at given forces."""
        return np.asarray(self._phi(self.lift(forces))).ravel()
