"""Inverse KKT for force sharing, and the simplex-constrained least squares it rests on.

Given measured forces f_data, find weights w on the probability simplex (and multipliers) that
make f_data as close to stationary for the direct problem as possible (Englert et al. 2017;
Becanovic et al. 2022):

    min_{w, lambda, eta, mu, nu}  || G w + J_eq^T lambda + J_act^T eta - E_lo^T mu + E_up^T nu ||^2
    s.t. w >= 0, 1^T w = 1, eta, mu, nu >= 0

in the variables of the direct problem (a :class:`gaitflow.ioc.protocols.KKTSolver`: scaled forces, lifted mean
terms, epigraph variables at f_data): G = [grad Phi_1 ... grad Phi_K], J_eq the torque and
lifting equalities (free multipliers), J_act the epigraph rows active at f_data (the argmax
muscles of each max term), E_lo/E_up the bounds f_data sits on. f_data is clipped into the force
bounds first. It is a linear least-squares problem with bounds and one equality, solved as a
sparse QP by IPOPT (:func:`simplex_lstsq`, residuals as variables so the KKT matrix stays
well conditioned).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from gaitflow.ioc.protocols import KKTSolver as DirectSolver

__all__ = ["simplex_lstsq", "InverseKKTResult", "inverse_kkt", "kkt_residual"]

_QP_IPOPT = {"tol": 1e-12, "max_iter": 1000, "print_level": 0, "linear_solver": "mumps"}


def _simplex_dense(m: np.ndarray, b: np.ndarray) -> np.ndarray:
    """min ||M w - b|| on the simplex for a small dense M: NNLS with the equality as a heavily
    weighted row picks the support, then the equality-constrained problem on that support is
    solved exactly (KKT system) and kept if it stays >= 0."""
    from scipy.optimize import nnls

    k = m.shape[1]
    rho = 1e3 * max(1.0, float(np.linalg.norm(m, 2)))
    v, _ = nnls(np.vstack([m, rho * np.ones((1, k))]), np.concatenate([b, [rho]]), maxiter=50 * k)
    support = v > 1e-12 * max(1.0, v.max())
    ms = m[:, support]
    n = int(support.sum())
    kkt = np.block([[ms.T @ ms, np.ones((n, 1))], [np.ones((1, n)), np.zeros((1, 1))]])
    try:
        sol = np.linalg.solve(kkt, np.concatenate([ms.T @ b, [1.0]]))[:n]
    except np.linalg.LinAlgError:
        sol = None
    out = np.zeros(k)
    if sol is not None and np.all(sol >= 0):
        out[support] = sol
    else:
        out = np.maximum(v, 0.0) / max(v.sum(), 1e-300)
    return out


def simplex_lstsq(m: Any, b: np.ndarray, n_w: int, lower: np.ndarray | None = None, upper: np.ndarray | None = None,
                  fixed_w: np.ndarray | None = None) -> tuple[np.ndarray, float, dict[str, Any]]:
    """min ||M z - b||^2 over z = (w, y): w (first n_w) on the simplex (or fixed to ``fixed_w``),
    lower <= y <= upper (default free). M dense or scipy sparse. Returns (z, residual norm, report).
    A small dense problem in w alone is solved directly (:func:`_simplex_dense`), others as a
    sparse QP by IPOPT."""
    import casadi as ca

    if not sp.issparse(m) and m.shape[1] == n_w and fixed_w is None and m.size <= 10000:
        start = time.perf_counter()
        m = np.asarray(m, dtype=float)
        w = _simplex_dense(m, np.asarray(b, dtype=float).ravel())
        return w, float(np.linalg.norm(m @ w - b)), {"status": "dense", "success": True, "iterations": 0,
                                                      "wall_time_s": time.perf_counter() - start}

    m = sp.csc_matrix(m)
    n_rows, n_z = m.shape
    n_y = n_z - n_w
    lower = np.full(n_y, -np.inf) if lower is None else np.asarray(lower, dtype=float)
    upper = np.full(n_y, np.inf) if upper is None else np.asarray(upper, dtype=float)
    b = np.asarray(b, dtype=float).ravel()
    z = ca.SX.sym("z", n_z)
    e = ca.SX.sym("e", n_rows)
    coo = m.tocoo()
    m_dm = ca.DM(ca.Sparsity.triplet(n_rows, n_z, coo.row.tolist(), coo.col.tolist()), coo.data.tolist())
    g = ca.vertcat(ca.mtimes(m_dm, z) - e, ca.sum1(z[:n_w]))
    nlp = {"x": ca.vertcat(z, e), "f": 0.5 * ca.sumsqr(e), "g": g}
    solver = ca.nlpsol("simplex_lstsq", "ipopt", nlp, {"ipopt": _QP_IPOPT, "print_time": False,
                                                       "error_on_fail": False})
    if fixed_w is None:
        lw, uw = np.zeros(n_w), np.full(n_w, np.inf)
    else:
        lw = uw = np.asarray(fixed_w, dtype=float) / np.sum(fixed_w)
    lbx = np.concatenate([lw, lower, np.full(n_rows, -np.inf)])
    ubx = np.concatenate([uw, upper, np.full(n_rows, np.inf)])
    x0 = np.concatenate([np.full(n_w, 1.0 / n_w) if fixed_w is None else lw, np.clip(np.zeros(n_y), lower, upper),
                         np.zeros(n_rows)])
    start = time.perf_counter()
    out = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=np.concatenate([b, [1.0]]), ubg=np.concatenate([b, [1.0]]))
    stats = solver.stats()
    sol = np.asarray(out["x"]).ravel()[:n_z]
    sol[:n_w] = np.maximum(sol[:n_w], 0.0)
    sol[:n_w] /= sol[:n_w].sum()
    resid = float(np.linalg.norm(m @ sol - b))
    return sol, resid, {"status": str(stats.get("return_status")), "success": bool(stats.get("success")),
                        "iterations": int(stats.get("iter_count", -1)), "wall_time_s": time.perf_counter() - start}


@dataclass
class InverseKKTResult:
    weights: np.ndarray
    residual: float  # || stationarity residual || at the optimum
    report: dict[str, Any] = field(default_factory=dict)
    multipliers: dict[str, np.ndarray] = field(default_factory=dict)


def _system(solver: DirectSolver, forces: np.ndarray, tol: float) -> tuple[Any, np.ndarray, np.ndarray, dict[str, int]]:
    blk = solver.stationarity_blocks(forces, tol=tol)
    n_z = solver.n_z

    def unit_rows(idx: np.ndarray, sign: float) -> sp.csc_matrix:
        return sp.csc_matrix((np.full(len(idx), sign), (idx, np.arange(len(idx)))), shape=(n_z, len(idx)))

    parts = [blk["G"], blk["J_eq"].T.tocsc(), blk["J_ineq"].T.tocsc(), unit_rows(blk["lower"], -1.0),
             unit_rows(blk["upper"], 1.0)]
    sizes = {"w": solver.n_k, "lambda": blk["J_eq"].shape[0], "eta": blk["J_ineq"].shape[0],
             "mu": len(blk["lower"]), "nu": len(blk["upper"])}
    m = sp.hstack(parts, format="csc")
    n_free = sizes["lambda"]
    n_pos = sizes["eta"] + sizes["mu"] + sizes["nu"]
    lower = np.concatenate([np.full(n_free, -np.inf), np.zeros(n_pos)])
    upper = np.full(n_free + n_pos, np.inf)
    return m, lower, upper, sizes


def inverse_kkt(solver: DirectSolver, forces: np.ndarray, tol: float = 1e-6) -> InverseKKTResult:
    """Weights (simplex) of the inverse-KKT problem at measured forces (n_t, n_m)."""
    m, lower, upper, sizes = _system(solver, forces, tol)
    z, resid, report = simplex_lstsq(m, np.zeros(m.shape[0]), solver.n_k, lower, upper)
    report.update({"active": {k: v for k, v in sizes.items() if k != "w"}})
    split = np.cumsum([sizes[k] for k in ("w", "lambda", "eta", "mu", "nu")])[:-1]
    names = ("w", "lambda", "eta", "mu", "nu")
    parts = dict(zip(names, np.split(z, split)))
    return InverseKKTResult(weights=parts["w"], residual=resid, report=report, multipliers=parts)


def kkt_residual(solver: DirectSolver, forces: np.ndarray, weights: np.ndarray, tol: float = 1e-6) -> float:
    """|| stationarity residual || at forces for fixed weights (multipliers optimal)."""
    m, lower, upper, _ = _system(solver, forces, tol)
    _, resid, _ = simplex_lstsq(m, np.zeros(m.shape[0]), solver.n_k, lower, upper, fixed_w=np.asarray(weights))
    return resid

