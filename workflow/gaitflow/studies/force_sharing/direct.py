"""The direct force-sharing problem for all frames at once, and its sensitivity to the weights.

One NLP holds every frame of a data set (frames are independent, so the NLP is block
separable and IPOPT's sparse factorisation costs about what one frame costs times n_t). The
variables, per frame t, are

- ``x_t = (f_t - f_min,t) / (f_max,t - f_min,t)`` in [0, 1]^n (the forces, scaled);
- ``rho_kt`` for every mean term with root p > 1: the epigraph ``sum_i h_kti / rho_kt^(p-1) <=
  rho_kt`` (i.e. rho_kt >= phi_kt; the perspective form is convex for g >= 0 and keeps the
  Hessian sparse: each h_i / rho^(p-1) couples one muscle with rho), objective ``w_k rho_kt``;
- ``s_kt`` for every max term (epigraph: ``g_kti <= s_kt``, objective ``w_k s_kt``),

with the torque constraints ``A_t (f_min,t + D_t x_t) = tau_t``. The weights w are an NLP
parameter: the problem is built once and re-solved (warm) for every w of an IOC search (one
NLP per set of max terms with non-zero weight: the epigraph rows of a zero-weight max term
are left out, exactly, see :meth:`DirectSolver._nlp`; they are most of IPOPT's work). The
derivatives are taken on one frame and mapped over the frames (block-diagonal Jacobian and
Hessian given to IPOPT), never by differentiating the expanded all-frames graph.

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
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from gaitflow.errors import DataError
from gaitflow.ocp.transcription import SolveReport
from gaitflow.studies.force_sharing.batched import BatchedIPM, IPMResult
from gaitflow.studies.force_sharing.objectives import FrameData, Term

__all__ = ["DirectSolver", "DirectSolution", "feasible_frames", "DEFAULT_IPOPT", "METHODS"]

#: ``batched``: every frame's problem by the batched interior-point method of
#: :mod:`gaitflow.studies.force_sharing.batched`, IPOPT on the frames where it does not converge;
#: ``ipopt``: one IPOPT NLP over all frames.
METHODS = ("batched", "ipopt")
#: the batched method's tolerance is never looser than this (its iterations are cheap).
BATCHED_TOL_MAX = 1e-10

#: lower bound of the power-mean epigraph variables (normalised objectives are O(1)).
RHO_MIN = 1e-9

DEFAULT_IPOPT: dict[str, Any] = {"tol": 1e-10, "max_iter": 500, "linear_solver": "mumps", "print_level": 0,
                                 "mu_strategy": "adaptive"}


@dataclass
class DirectSolution:
    """Forces (n_t, n_m, N) of one solve with its solver report (the engine's :class:`SolveReport`;
    ``extra`` holds the NLP build time)."""

    forces: np.ndarray
    z: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    solver: SolveReport
    #: per frame: "batched" (converged there), "ipopt:<status>" (solved by IPOPT: method
    #: "ipopt", or the fallback for a frame the batched method did not solve)
    frame_status: list[str] = field(default_factory=list)
    #: per fallback frame: why the batched method did not solve it
    diagnosis: dict[int, str] = field(default_factory=dict)
    ipm: IPMResult | None = None  # the batched method's iterate (for warm starts)

    @property
    def status(self) -> str:
        return self.solver.status

    @property
    def success(self) -> bool:
        return self.solver.success

    @property
    def iterations(self) -> int:
        return self.solver.iterations

    @property
    def wall_time_s(self) -> float:
        return self.solver.wall_time_s

    @property
    def objective(self) -> float:
        return self.solver.objective

    @property
    def constraint_violation(self) -> float:
        return self.solver.max_constraint_violation

    def summary(self) -> dict[str, Any]:
        out = self.solver.as_dict()
        out["constraint_violation"] = out.pop("max_constraint_violation")
        return out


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

    def __init__(self, data: FrameData, terms: Sequence[Term], ipopt: Mapping[str, Any] | None = None,
                 method: str = "batched") -> None:
        import casadi as ca

        if method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {method!r}")
        self.method = method
        self.data = data
        self.terms = list(terms)
        n_t, n_j, n_m = data.moment_arms.shape
        self.n_t, self.n_m, self.n_k = n_t, n_m, len(self.terms)
        span = data.f_max - data.f_min
        self.span = span
        # per-frame data columns: the torque rows and every term's g = a' x + b' (x scaled)
        cols: list[np.ndarray] = [(data.moment_arms * span[:, None, :]).reshape(n_t, n_j * n_m)]
        for term in self.terms:
            cols += [term.a * span, term.a * data.f_min + term.b]
            if term.kind == "mean":
                cols += [term.c1, term.c2, term.c3]
        params = np.hstack(cols)  # (n_t, n_p)
        # one frame, symbolically (SX), then mapped over the frames (MX)
        x = ca.SX.sym("x", n_m)
        p = ca.SX.sym("p", params.shape[1])
        w = ca.SX.sym("w", self.n_k)
        at = 0

        def take(n: int) -> Any:
            nonlocal at
            out = p[at: at + n]
            at += n
            return out

        a_rows = ca.reshape(take(n_j * n_m), n_m, n_j).T  # row-major (n_j, n_m) block
        extras: list[Any] = []
        g_parts: list[Any] = [ca.mtimes(a_rows, x)]
        lbg_f: list[np.ndarray] = [np.zeros(n_j)]  # rhs filled per frame below
        ubg_f: list[np.ndarray] = [np.zeros(n_j)]
        phis: list[Any] = []
        lbx_e: list[np.ndarray] = []
        ubx_e: list[np.ndarray] = []
        x0_e: list[np.ndarray] = []
        self._extra_terms: list[int] = []
        self._max_rows: dict[int, np.ndarray] = {}  # term -> its epigraph rows within a frame's g
        self._rho_rows: dict[int, int] = {}  # power-mean term -> its epigraph row within a frame's g
        for k, term in enumerate(self.terms):
            a_k, b_k = take(n_m), take(n_m)
            g = a_k * x + b_k
            if term.kind == "max":
                sv = ca.SX.sym(f"s{k}")
                extras.append(sv)
                start_row = sum(int(part.numel()) for part in g_parts)
                self._max_rows[k] = np.arange(start_row, start_row + n_m)
                g_parts.append(g - sv)
                lbg_f.append(np.full(n_m, -np.inf))
                ubg_f.append(np.zeros(n_m))
                phis.append(sv)
                g_mid = term.a * (data.f_min + 0.5 * span) + term.b
                lbx_e.append(np.full(n_t, -np.inf))
                ubx_e.append(self._upper(term))
                x0_e.append(g_mid.max(axis=1) + 1e-3 * np.abs(g_mid).max())
                self._extra_terms.append(k)
                continue
            c1, c2, c3 = take(n_m), take(n_m), take(n_m)
            h = c1 * g
            if np.any(term.c2):
                h = h + c2 * g**2
            if np.any(term.c3):
                h = h + c3 * g**3
            if term.root == 1.0:
                phis.append(ca.sum1(h))
                continue
            # epigraph of the power mean in perspective form (convex for g >= 0, rho > 0):
            # sum_i h_i / rho^(p-1) <= rho  <=>  rho >= (sum_i h_i)^(1/p)
            rho = ca.SX.sym(f"rho{k}")
            extras.append(rho)
            self._rho_rows[k] = sum(int(part.numel()) for part in g_parts)
            g_parts.append(ca.sum1(h) / rho ** (term.root - 1.0) - rho)
            lbg_f.append(np.array([-np.inf]))
            ubg_f.append(np.zeros(1))
            phis.append(rho)
            lbx_e.append(np.full(n_t, RHO_MIN))
            ubx_e.append(self._upper(term))
            x0_e.append(1.1 * np.maximum(term.values(data.f_min + 0.5 * span), RHO_MIN) + RHO_MIN)
            self._extra_terms.append(k)
        zf = ca.vertcat(x, *extras)
        gf = ca.vertcat(*g_parts)
        phif = ca.vertcat(*phis)
        objf = ca.dot(w, phif)
        self.n_zf, self.n_gf = int(zf.numel()), int(gf.numel())
        self.n_z = self.n_zf * n_t
        lam = ca.SX.sym("lam", self.n_gf)
        self._f_phi = ca.Function("frame_phi", [zf, p], [phif]).map(n_t)
        self._f_grad_phi = ca.Function("frame_grad_phi", [zf, p], [ca.jacobian(phif, zf)]).map(n_t)
        self._f_jac_g = ca.Function("frame_jac_g", [zf, p], [ca.jacobian(gf, zf)]).map(n_t)
        self._f_g = ca.Function("frame_g", [zf, p], [gf]).map(n_t)
        self._f_hess = ca.Function("frame_lag_hessian", [zf, w, lam, p],
                                   [ca.hessian(objf + ca.dot(lam, gf), zf)[0]]).map(n_t)
        self._params = ca.DM(params.T)
        # bounds, frame-major: z = (z_0, z_1, ...), z_t = (x_t, extras_t)
        rhs = data.torques - np.einsum("tjm,tm->tj", data.moment_arms, data.f_min)
        lbg_t = np.tile(np.concatenate(lbg_f), (n_t, 1))
        ubg_t = np.tile(np.concatenate(ubg_f), (n_t, 1))
        lbg_t[:, :n_j] = rhs
        ubg_t[:, :n_j] = rhs
        self.lbg, self.ubg = lbg_t.ravel(), ubg_t.ravel()
        self.lbx = np.hstack([np.zeros((n_t, n_m)), *[v[:, None] for v in lbx_e]]).ravel()
        self.ubx = np.hstack([np.ones((n_t, n_m)), *[v[:, None] for v in ubx_e]]).ravel()
        self.x0 = np.hstack([np.full((n_t, n_m), 0.5), *[v[:, None] for v in x0_e]]).ravel()
        self._sym = {"zf": zf, "w": w, "p": p, "gf": gf, "objf": objf}
        self._ipopt = {**DEFAULT_IPOPT, **dict(ipopt or {})}
        self._nlps: dict[tuple[int, ...], tuple[Any, np.ndarray]] = {}
        self.solver: Any = None  # the casadi nlpsol of the last IPOPT solve (for its stats())
        self._ipm = BatchedIPM(data, self.terms) if method == "batched" else None
        self._fallbacks: dict[tuple[int, ...], DirectSolver] = {}
        self._last: DirectSolution | None = None

    def _nlp(self, max_terms: tuple[int, ...]) -> tuple[Any, np.ndarray]:
        """The IPOPT solver of the problem with the epigraph rows of the max terms ``max_terms``
        only, and the mask of its rows in the full g (built on first use, then cached).

        A max term of weight 0 contributes nothing to the objective and its epigraph rows
        constrain only its own epigraph variable, so leaving them out changes neither the
        forces nor the other variables; :meth:`solve` puts the left-out epigraph variables at
        their value (max_i g_i, rows active with multiplier 0, a KKT point of the full problem).
        They are 3 n_m of the ~3 n_m + 12 rows of a frame and most of IPOPT's linear algebra.

        The NLP over all frames: its functions and derivatives are the per-frame SX functions
        (derivatives taken once, on one frame) mapped over the frames, with the block-diagonal
        Jacobian and Hessian assembled from the mapped blocks. Expanding the mapped NLP into one
        SX graph and differentiating that instead costs ~n_zf sweeps over all n_t frames (tens
        of seconds at 100 frames x 35 muscles) for the same matrices."""
        import casadi as ca

        if max_terms in self._nlps:
            return self._nlps[max_terms]
        n_t = self.n_t
        zf, w, p, objf = self._sym["zf"], self._sym["w"], self._sym["p"], self._sym["objf"]
        keep = np.ones(self.n_gf, dtype=bool)
        for k, rows in self._max_rows.items():
            if k not in max_terms:
                keep[rows] = False
        gf = self._sym["gf"][np.flatnonzero(keep).tolist()]
        n_gf = int(keep.sum())
        lam = ca.SX.sym("lam", n_gf)
        lam_f = ca.SX.sym("lam_f")
        frame_g = ca.Function("frame_g_kept", [zf, p], [gf])
        frame_grad_f = ca.Function("frame_grad_f", [zf, w, p], [objf, ca.gradient(objf, zf)])
        frame_jac_g = ca.Function("frame_jac_g_full", [zf, p], [gf, ca.jacobian(gf, zf)])
        frame_hess_l = ca.Function("frame_hess_l", [zf, w, lam_f, lam, p],
                                   [ca.triu(ca.hessian(lam_f * objf + ca.dot(lam, gf), zf)[0])])
        zz = ca.MX.sym("z", self.n_z)
        ww = ca.MX.sym("w", self.n_k)
        lf = ca.MX.sym("lam_f")
        lg = ca.MX.sym("lam_g", n_gf * n_t)
        zt, wt = ca.reshape(zz, self.n_zf, n_t), ca.repmat(ww, 1, n_t)
        obj_row = ca.Function("frame_f", [zf, w, p], [objf]).map(n_t)(zt, wt, self._params)
        g_all = frame_g.map(n_t)(zt, self._params)
        f_row, grad_all = frame_grad_f.map(n_t)(zt, wt, self._params)
        g_map, jac_all = frame_jac_g.map(n_t)(zt, self._params)
        hess_all = frame_hess_l.map(n_t)(zt, wt, ca.repmat(lf, 1, n_t), ca.reshape(lg, n_gf, n_t), self._params)

        def diag(blocks: Any, one: Any) -> Any:
            """The block-diagonal matrix of the mapped blocks [B_0 B_1 ...] (each of sparsity
            ``one``): column-major, its nonzeros are those of the concatenation, in order."""
            assert blocks.sparsity() == ca.horzcat(*[one] * n_t)
            return ca.sparsity_cast(blocks, ca.diagcat(*[one] * n_t))

        nlp_opts = {
            "grad_f": ca.Function("nlp_grad_f", [zz, ww], [ca.sum2(f_row), ca.vec(grad_all)],
                                  ["x", "p"], ["f", "grad_f_x"]),
            "jac_g": ca.Function("nlp_jac_g", [zz, ww], [ca.vec(g_map), diag(jac_all, frame_jac_g.sparsity_out(1))],
                                 ["x", "p"], ["g", "jac_g_x"]),
            "hess_lag": ca.Function("nlp_hess_l", [zz, ww, lf, lg], [diag(hess_all, frame_hess_l.sparsity_out(0))],
                                    ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]),
        }
        solver = ca.nlpsol("force_sharing", "ipopt", {"x": zz, "p": ww, "f": ca.sum2(obj_row), "g": ca.vec(g_all)},
                           {"ipopt": self._ipopt, "print_time": False, "error_on_fail": False, **nlp_opts})
        self._nlps[max_terms] = (solver, np.tile(keep, n_t))
        return self._nlps[max_terms]

    def _frames(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(z, dtype=float).reshape(self.n_t, self.n_zf).T

    def _block_diag(self, mapped: Any, n_rows: int) -> sp.csr_matrix:
        """Block-diagonal matrix from a mapped per-frame matrix output (n_rows x n_zf n_t)."""
        m = sp.coo_matrix(mapped.sparse())
        rows = (m.col // self.n_zf) * n_rows + m.row
        return sp.csr_matrix((m.data, (rows, m.col)), shape=(n_rows * self.n_t, self.n_z))

    def _g(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(self._f_g(self._frames(z), self._params)).T.ravel()

    def _jac_g(self, z: np.ndarray) -> sp.csr_matrix:
        return self._block_diag(self._f_jac_g(self._frames(z), self._params), self.n_gf)

    def _grad_phi(self, z: np.ndarray) -> sp.csr_matrix:
        """(K, n_z): row k = grad of Phi_k = sum over frames of phi_kt."""
        return sp.csr_matrix(self._f_grad_phi(self._frames(z), self._params).sparse())

    def _hess(self, z: np.ndarray, w: np.ndarray, lam_g: np.ndarray) -> sp.csr_matrix:
        lam = np.asarray(lam_g, dtype=float).reshape(self.n_t, self.n_gf).T
        return self._block_diag(self._f_hess(self._frames(z), np.tile(w[:, None], (1, self.n_t)), lam,
                                             self._params), self.n_zf)

    # -- helpers ---------------------------------------------------------------------------
    def _upper(self, term: Term) -> np.ndarray:
        """An upper bound of an epigraph variable: the term's largest value over the force box
        (every term grows with f on [f_min, f_max] except where g changes sign), with margin. It
        keeps the epigraph variables of zero-weight terms from drifting."""
        corners = [term.values(self.data.f_min), term.values(self.data.f_max)]
        return 2.0 * np.maximum(np.abs(corners[0]), np.abs(corners[1])) + 1.0

    def forces_of(self, z: np.ndarray) -> np.ndarray:
        x = np.asarray(z, dtype=float).reshape(self.n_t, self.n_zf)[:, : self.n_m]
        return self.data.f_min + self.span * x

    def lift(self, forces: np.ndarray) -> np.ndarray:
        """The variable vector z of given forces (epigraph variables at their values)."""
        x = (np.asarray(forces, dtype=float) - self.data.f_min) / self.span
        cols = [x]
        for k in self._extra_terms:
            term = self.terms[k]
            col = term.inner(forces) if term.kind == "max" else np.maximum(term.values(forces), RHO_MIN)
            cols.append(col[:, None])
        return np.hstack(cols).ravel()

    # -- solve -----------------------------------------------------------------------------
    def solve(self, weights: Sequence[float], warm: DirectSolution | None = None) -> DirectSolution:
        """The forces minimising sum_k w_k phi_k on every frame (weights normalised to sum 1).
        ``warm``: a previous solution of this solver (any weights)."""
        w = np.asarray(weights, dtype=float)
        if w.shape != (self.n_k,) or np.any(w < 0) or w.sum() <= 0:
            raise DataError(f"weights must be {self.n_k} non-negative numbers, not all zero; got {w}", key="weights")
        w = w / w.sum()
        if self.method == "batched":
            sol = self._solve_batched(w, warm)
        else:
            sol = self._solve_ipopt(w, warm)
        self._last = sol
        return sol

    def _solve_batched(self, w: np.ndarray, warm: DirectSolution | None) -> DirectSolution:
        """Every frame by the batched interior-point method; the frames it does not solve by
        IPOPT (one NLP over those frames), each such frame's reason in ``diagnosis``."""
        assert self._ipm is not None
        start = time.perf_counter()
        tol = min(float(self._ipopt.get("tol", BATCHED_TOL_MAX)), BATCHED_TOL_MAX)
        res = self._ipm.solve(w, warm=warm.ipm if warm is not None else None, tol=tol)
        x = res.x
        forces = self.data.f_min + self.span * x
        z = self.lift(forces).reshape(self.n_t, self.n_zf)
        z[:, : self.n_m] = x
        lam_g = np.zeros((self.n_t, self.n_gf))
        lam_x = np.zeros((self.n_t, self.n_zf))
        n_j = self.data.moment_arms.shape[1]
        lam_g[:, :n_j] = res.nu
        lam_x[:, : self.n_m] = res.zu - res.zl
        for j, k in enumerate(res.max_terms):
            z[:, self.n_m + self._extra_terms.index(k)] = res.s[:, j]
            lam_g[:, self._max_rows[k]] = res.zm[:, j]
        for k, row in self._rho_rows.items():
            if w[k] > 0:  # the epigraph row is active, its multiplier w_k / p_k (module docstring)
                lam_g[:, row] = w[k] / self.terms[k].root
        frame_status = ["batched"] * self.n_t
        diagnosis: dict[int, str] = {}
        failed = np.flatnonzero(~res.converged)
        status, success, extra = "Solve_Succeeded", True, {"nlp_build_s": 0.0, "fallback_frames": float(len(failed)),
                                                         "batched_iterations_max": float(res.iterations.max(initial=0)),
                                                         "batched_iterations_mean": float(res.iterations.mean())}
        iterations = int(res.iterations.max(initial=0))
        if len(failed):
            for t in failed:
                why = ("a weighted power mean is ~0 (not differentiable there)" if not res.smooth[t] else
                       f"not converged in {res.iterations[t]} iterations (dual residual {res.dual_residual[t]:.1e}, "
                       f"primal {res.primal_residual[t]:.1e}, mu {res.mu[t]:.1e})")
                diagnosis[int(t)] = f"batched: {why}"
            sub = self._fallback(tuple(failed.tolist()))
            fb = sub._solve_ipopt(w, None)
            zt, lg, lx = (v.reshape(len(failed), -1) for v in (fb.z, fb.lam_g, fb.lam_x))
            z[failed], lam_g[failed], lam_x[failed] = zt, lg, lx
            x[failed] = zt[:, : self.n_m]
            forces = self.data.f_min + self.span * x
            for t in failed:
                frame_status[t] = f"ipopt:{fb.status}"
            status, success = (status, True) if fb.success else (fb.status, False)
            extra["nlp_build_s"] = fb.solver.extra.get("nlp_build_s", 0.0)
            extra["fallback_iterations"] = float(fb.iterations)
            iterations += fb.iterations
            self.solver = sub.solver
        z, lam_g, lam_x = z.ravel(), lam_g.ravel(), lam_x.ravel()
        viol, objective = self._violation_objective(z, w)
        report = SolveReport(status, success, iterations, time.perf_counter() - start, objective, viol, extra)
        return DirectSolution(forces=forces, z=z, lam_g=lam_g, lam_x=lam_x, solver=report, frame_status=frame_status,
                              diagnosis=diagnosis, ipm=res)

    def _violation_objective(self, z: np.ndarray, w: np.ndarray) -> tuple[float, float]:
        """The largest violation of the NLP's rows and bounds, and its objective, at z (numpy:
        the CasADi functions cost ~4 ms a call on 100 frames, a tenth of a batched solve)."""
        zt = z.reshape(self.n_t, self.n_zf)
        x = zt[:, : self.n_m]
        forces = self.data.f_min + self.span * x
        a = self.data.moment_arms * self.span[:, None, :]
        rhs = self.data.torques - np.einsum("tjm,tm->tj", self.data.moment_arms, self.data.f_min)
        parts = [np.abs(np.einsum("tjm,tm->tj", a, x) - rhs).ravel(), -x.ravel(), (x - 1.0).ravel(), [0.0]]
        objective = 0.0
        for k, term in enumerate(self.terms):
            if k in self._extra_terms:
                e = zt[:, self.n_m + self._extra_terms.index(k)]
                if term.kind == "max":
                    parts.append((term.a * forces + term.b - e[:, None]).ravel())
                else:
                    parts.append(term.inner(forces) / e ** (term.root - 1.0) - e)
                if w[k] > 0:
                    objective += w[k] * float(e.sum())
            elif w[k] > 0:
                objective += w[k] * float(term.inner(forces).sum())
        return float(max(np.max(p) for p in parts)), objective

    def _fallback(self, frames: tuple[int, ...]) -> DirectSolver:
        """The IPOPT problem of the frames ``frames`` alone (cached)."""
        if frames not in self._fallbacks:
            idx = np.asarray(frames, dtype=int)
            terms = [replace(t, **{name: getattr(t, name)[idx] for name in ("a", "b", "c1", "c2", "c3")
                                   if getattr(t, name) is not None}) for t in self.terms]
            self._fallbacks[frames] = DirectSolver(self.data.subset(idx), terms, self._ipopt, method="ipopt")
        return self._fallbacks[frames]

    def _solve_ipopt(self, w: np.ndarray, warm: DirectSolution | None) -> DirectSolution:
        """All frames in one IPOPT NLP (weights already normalised)."""
        start = time.perf_counter()
        solver, rows = self._nlp(tuple(k for k in self._max_rows if w[k] > 0))
        self.solver = solver
        nlp_build = time.perf_counter() - start
        start = time.perf_counter()
        args: dict[str, Any] = {"p": w, "lbx": self.lbx, "ubx": self.ubx, "lbg": self.lbg[rows],
                                "ubg": self.ubg[rows]}
        if warm is not None:
            args.update(x0=warm.z, lam_g0=warm.lam_g[rows], lam_x0=warm.lam_x)
        else:
            args["x0"] = self.x0
        out = solver(**args)
        wall = time.perf_counter() - start
        stats = solver.stats()
        z = np.asarray(out["x"]).ravel()
        lam_g = np.zeros(len(self.lbg))
        lam_g[rows] = np.asarray(out["lam_g"]).ravel()
        lam_x = np.asarray(out["lam_x"]).ravel()
        dropped = [k for k in self._max_rows if not w[k] > 0]
        if dropped:  # left-out epigraph variables at their value (see _nlp)
            zt = z.reshape(self.n_t, self.n_zf)
            lx = lam_x.reshape(self.n_t, self.n_zf)
            forces = self.forces_of(z)
            for k in dropped:
                col = self.n_m + self._extra_terms.index(k)
                zt[:, col] = self.terms[k].inner(forces)
                lx[:, col] = 0.0
        g = self._g(z)
        viol = float(np.max(np.concatenate([np.maximum(self.lbg - g, 0), np.maximum(g - self.ubg, 0), [0.0]])))
        report = SolveReport(str(stats.get("return_status")), bool(stats.get("success")),
                             int(stats.get("iter_count", -1)), wall, float(out["f"]), viol, {"nlp_build_s": nlp_build})
        return DirectSolution(forces=self.forces_of(z), z=z, lam_g=lam_g, lam_x=lam_x, solver=report,
                              frame_status=[f"ipopt:{report.status}"] * self.n_t)

    # -- sensitivity -----------------------------------------------------------------------
    def active_constraints(self, sol: DirectSolution, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
        """(rows of g, entries of z) active at the solution: every equality; inequalities and
        bounds within ``tol`` of their bound with a non-zero multiplier."""
        g = self._g(sol.z)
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
        h = self._hess(sol.z, w, sol.lam_g).tocsc()
        jac = self._jac_g(sol.z)[rows]
        eb = sp.csr_matrix((np.ones(len(bounds)), (np.arange(len(bounds)), bounds)), shape=(len(bounds), self.n_z))
        c = sp.vstack([jac, eb], format="csc")
        n_c = c.shape[0]
        kkt = sp.bmat([[h + regularisation * sp.identity(self.n_z), c.T], [c, -regularisation * sp.identity(n_c)]],
                      format="csc")
        grad = self._grad_phi(sol.z).T.toarray()  # n_z x K
        rhs = np.vstack([-grad, np.zeros((n_c, self.n_k))])
        dz = spla.splu(kkt).solve(rhs)[: self.n_z]
        dx = dz.reshape(self.n_t, self.n_zf, self.n_k)[:, : self.n_m, :].reshape(self.n_t * self.n_m, self.n_k)
        return dx * self.span.ravel()[:, None]  # row t * n_m + i

    # -- inverse KKT pieces ----------------------------------------------------------------
    def stationarity_blocks(self, forces: np.ndarray, tol: float = 1e-6) -> dict[str, Any]:
        """At given forces (clipped into the bounds): G = [grad Phi_k] (n_z x K), the Jacobian
        of the equality rows (free multipliers), of the active epigraph rows (multipliers >= 0)
        and the active bounds (lower: multiplier <= 0 in CasADi's sign, upper: >= 0)."""
        f = np.clip(np.asarray(forces, dtype=float), self.data.f_min, self.data.f_max)
        z = self.lift(f)
        # epigraph variables sit exactly at their max: the argmax rows are active
        g = self._g(z)
        eq = self.lbg == self.ubg
        scale = np.maximum(1.0, np.abs(g))
        active_ineq = (~eq) & (g > self.ubg - tol * scale)
        jac = self._jac_g(z)
        lower = np.flatnonzero(z < self.lbx + tol)
        upper = np.flatnonzero(z > self.ubx - tol)
        grad = self._grad_phi(z).T.tocsc()
        return {"z": z, "G": grad, "J_eq": jac[np.flatnonzero(eq)], "J_ineq": jac[np.flatnonzero(active_ineq)],
                "lower": lower, "upper": upper}

    def phi_values(self, forces: np.ndarray) -> np.ndarray:
        """Phi_k (summed over frames) at given forces."""
        return np.asarray(self._f_phi(self._frames(self.lift(forces)), self._params)).sum(axis=1)
