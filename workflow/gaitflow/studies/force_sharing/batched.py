"""The direct force-sharing problem solved frame by frame, all frames at once: a primal-dual
interior-point method (Mehrotra predictor-corrector) whose every operation is a numpy operation
over the stack of frames (batched dense linear algebra on (n_t, k, k) KKT matrices, k ~ 40).

Each frame is a small, independent problem in the scaled forces x = (f - f_min)/span and one
epigraph variable s_k per weighted max term:

    min  sum_{mean k} w_k phi_k(x) + sum_{max k} w_k s_k
    s.t. A' x = r,   0 <= x <= 1,   a'_ki x_i + b'_ki <= s_k   (every weighted max term k, muscle i)

with phi_k = (sum_i h_ki)^(1/p_k), h = c1 g + c2 g^2 + c3 g^3, g = a' x + b' (see
:mod:`gaitflow.studies.force_sharing.objectives`). All constraints are linear; the objective is
smooth where the power-mean sums are positive. This is the all-frames IPOPT NLP of
:class:`~gaitflow.studies.force_sharing.direct.DirectSolver` with the power-mean epigraphs
eliminated (at its solution rho_k = phi_k and the epigraph multiplier is w_k / p_k), so its KKT
points are that NLP's (the solver maps them back onto the NLP's variables and multipliers).

Why not a library solver per frame: measured on 100 frames x 35 muscles (see
``tests/benchmarks/test_force_sharing_direct.py``), one IPOPT NLP over all frames takes 0.2-0.4 s
CPU warm, and a per-frame solver called from a loop pays its call overhead n_t times per
iteration; the batched Newton step costs ~1 ms for all frames together.

Frames that do not converge (iteration limit, non-finite values, a power mean at 0 where phi is
not differentiable) are reported as such, per frame, and the caller re-solves them with IPOPT.
"""

# The Newton-step helpers (direction, step, residual) are closures over one iteration's arrays,
# defined and called within that iteration: B023 (loop variable bound late) cannot bite here.
# ruff: noqa: B023

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from gaitflow.studies.force_sharing.objectives import FrameData, Term

__all__ = ["BatchedIPM", "IPMResult"]

#: fraction to the boundary.
TAU = 0.995
#: a warm start's iterate pushed this far into the interior (x in [0, 1]; multipliers). Measured
#: (1e-2..1e-6 / 1e-4..1e-9): 1e-2 / 1e-4 saves ~10 % of the iterations along a simplex-grid
#: path, but moves the bilevel search onto another path that stalls (its Gauss-Newton step sees
#: no derivative along zero weights of power-mean terms, see the closing note); kept at these.
WARM_SHIFT = 1e-4
WARM_SHIFT_Z = 1e-6
#: backtracking cuts (halvings) of a step at most
LINE_SEARCH_CUTS = 8
#: floor of the power-mean sums in the derivatives (the frame is then marked, see PHI_MIN)
S_FLOOR = 1e-300
#: a weighted power mean (normalised objectives are O(1)) below this at the solution marks the
#: frame for the fallback: phi = S^(1/p) is not differentiable at S = 0 and the IPOPT NLP has
#: its epigraph variable bounded below by RHO_MIN = 1e-9 there.
PHI_MIN = 1e-6


@dataclass
class IPMResult:
    """Per frame: x (n_t, n_m), s (n_t, n_s) of the weighted max terms ``max_terms``, the
    multipliers (stationarity grad F + A'^T nu - zl + zu + sum_k zm_k a'_k = 0, the s-rows
    w_k = sum_i zm_ki), per-frame iterations, convergence and the final residuals."""

    x: np.ndarray
    s: np.ndarray
    nu: np.ndarray
    zl: np.ndarray
    zu: np.ndarray
    zm: np.ndarray
    max_terms: tuple[int, ...]
    mean_terms: tuple[int, ...]
    iterations: np.ndarray
    converged: np.ndarray
    dual_residual: np.ndarray
    primal_residual: np.ndarray
    mu: np.ndarray
    smooth: np.ndarray  # False where a weighted power mean's sum fell to ~0


class BatchedIPM:
    """Built once per data set and terms; :meth:`solve` per weight vector (normalised to sum 1)."""

    def __init__(self, data: FrameData, terms: Sequence[Term]) -> None:
        self.terms = list(terms)
        span = data.f_max - data.f_min
        self.n_t, self.n_j, self.n_m = data.moment_arms.shape
        a = data.moment_arms * span[:, None, :]
        rhs = data.torques - np.einsum("tjm,tm->tj", data.moment_arms, data.f_min)
        # equality rows scaled to unit max-norm (multipliers scaled back on output)
        self.row_scale = 1.0 / np.maximum(np.abs(a).max(axis=2), 1e-12)
        self.a = a * self.row_scale[:, :, None]
        self.r = rhs * self.row_scale
        self.ga = np.stack([t.a * span for t in self.terms])  # g = ga x + gb, scaled x
        self.gb = np.stack([t.a * data.f_min + t.b for t in self.terms])
        zero = np.zeros_like(span)
        self.c = np.stack([np.stack([t.c1, t.c2, t.c3]) if t.kind == "mean" else np.stack([zero] * 3)
                           for t in self.terms])  # (K, 3, n_t, n_m)
        self.root = np.array([t.root for t in self.terms])
        self.kind = [t.kind for t in self.terms]

    # -- objective pieces ------------------------------------------------------------------
    def _mean(self, idx: np.ndarray, w: np.ndarray, x: np.ndarray, frames: np.ndarray | slice,
              hessian: bool = True) -> tuple[np.ndarray, ...]:
        """Value (n), gradient (n, m), Hessian diagonal (n, m) and low-rank part (n, m, m) of
        sum_k w_k phi_k over the frames ``frames`` and the weighted mean terms ``idx``; and the
        smallest power-mean sum per frame (for p > 1)."""
        n = x.shape[0]
        if len(idx) == 0:
            z = np.zeros_like(x)
            return np.zeros(n), z, z, None, np.full(n, np.inf)
        ga, gb = self.ga[idx][:, frames], self.gb[idx][:, frames]
        c1, c2, c3 = (self.c[idx, j][:, frames] for j in range(3))
        p = self.root[idx][:, None]
        g = ga * x[None] + gb
        h = g * (c1 + g * (c2 + g * c3))
        dh = (c1 + g * (2.0 * c2 + 3.0 * c3 * g)) * ga
        s = h.sum(axis=2)  # (K, n)
        linear = p == 1.0
        sp = np.where(linear, 1.0, np.maximum(s, S_FLOOR))
        val = np.where(linear, s, sp ** (1.0 / p))
        smallest = np.where(linear | (s <= 0), np.where(linear, np.inf, 0.0), val).min(axis=0)
        q1 = np.where(linear, 1.0, sp ** (1.0 / p - 1.0) / p) * w[:, None]
        f = val.T @ w
        grad = np.einsum("kt,ktm->tm", q1, dh)
        if not hessian:
            return f, grad, None, None, smallest
        d2h = (2.0 * c2 + 6.0 * c3 * g) * ga * ga
        diag = np.einsum("kt,ktm->tm", q1, d2h)
        q2 = np.where(linear, 0.0, (1.0 / p) * (1.0 / p - 1.0) * sp ** (1.0 / p - 2.0)) * w[:, None]
        low = np.einsum("kt,ktm,ktl->tml", q2, dh, dh)
        return f, grad, diag, low, smallest

    # -- solve -----------------------------------------------------------------------------
    def solve(self, weights: np.ndarray, warm: IPMResult | None = None, tol: float = 1e-10,
              max_iter: int = 80) -> IPMResult:
        w = np.asarray(weights, dtype=float)
        mean_idx = np.array([k for k in range(len(w)) if w[k] > 0 and self.kind[k] == "mean"], dtype=int)
        max_idx = np.array([k for k in range(len(w)) if w[k] > 0 and self.kind[k] == "max"], dtype=int)
        w_mean, w_max = w[mean_idx], w[max_idx]
        n_t, n_m, n_j, n_s = self.n_t, self.n_m, self.n_j, len(max_idx)
        ma, mb = self.ga[max_idx], self.gb[max_idx]  # (n_s, n_t, n_m)
        ma_t, mb_t = np.moveaxis(ma, 0, 1), np.moveaxis(mb, 0, 1)  # (n_t, n_s, n_m)
        n_y = n_m + n_s
        m_ineq = 2 * n_m + n_s * n_m

        if warm is not None and warm.max_terms == tuple(max_idx.tolist()):
            x = np.clip(warm.x, WARM_SHIFT, 1 - WARM_SHIFT)
            nu = warm.nu / self.row_scale
            zl, zu, zm = (np.maximum(v, WARM_SHIFT_Z) for v in (warm.zl, warm.zu, warm.zm))
            s = warm.s.copy()
            mu0 = 1e-4
        else:
            x = np.full((n_t, n_m), 0.5)
            nu = np.zeros((n_t, n_j))
            s = np.zeros((n_t, n_s))
            mu0 = 0.1
            zl = mu0 / x
            zu = mu0 / (1.0 - x)
            zm = None
        gm = ma_t * x[:, None, :] + mb_t
        if n_s:
            s = np.maximum(s, gm.max(axis=2) + 1e-2 * np.maximum(1.0, np.abs(gm).max(axis=2)))
            if zm is None:
                zm = mu0 / (s[:, :, None] - gm)
        else:
            zm = np.zeros((n_t, 0, n_m))
        # slacks of the upper bounds and max rows, as variables (1 - x and s - g lose their
        # digits to cancellation near an active row)
        su_ = 1.0 - x
        sm_ = s[:, :, None] - gm

        iterations = np.zeros(n_t, dtype=int)
        done = np.zeros(n_t, dtype=bool)
        smooth = np.ones(n_t, dtype=bool)
        res_d, res_p, mu_out = np.full(n_t, np.inf), np.full(n_t, np.inf), np.full(n_t, np.inf)
        eye_idx = np.arange(n_m)
        for _ in range(max_iter + 1):
            act = np.flatnonzero(~done)
            if len(act) == 0:
                break
            xa, sa, nua, zla, zua, zma = x[act], s[act], nu[act], zl[act], zu[act], zm[act]
            du, dm = su_[act], sm_[act]
            aa, ra = self.a[act], self.r[act]
            mat, mbt = ma_t[act], mb_t[act]
            n = len(act)
            f, grad, hdiag, hlow, smallest = self._mean(mean_idx, w_mean, xa, act)
            dl = xa
            ru = (1.0 - xa) - du
            rm = (sa[:, :, None] - (mat * xa[:, None, :] + mbt)) - dm
            # residuals
            rdx = grad + np.einsum("tjm,tj->tm", aa, nua) - zla + zua + np.einsum("tkm,tkm->tm", zma, mat)
            rds = w_max[None, :] - zma.sum(axis=2)
            rp = np.einsum("tjm,tm->tj", aa, xa) - ra
            comp = (dl * zla).sum(1) + (du * zua).sum(1) + (dm * zma).sum(axis=(1, 2))
            mu = comp / m_ineq
            scale_d = 1.0 + np.abs(grad).max(axis=1)
            rd_inf = np.maximum(np.abs(rdx).max(axis=1), np.abs(rds).max(axis=1, initial=0.0)) / scale_d
            rp_inf = np.maximum.reduce([np.abs(rp).max(axis=1) / (1.0 + np.abs(ra).max(axis=1)),
                                        np.abs(ru).max(axis=1),
                                        np.abs(rm).reshape(len(act), -1).max(axis=1, initial=0.0)])
            res_d[act], res_p[act], mu_out[act] = rd_inf, rp_inf, mu
            ok = (rd_inf <= tol) & (rp_inf <= tol) & (mu <= 0.1 * tol)
            smooth[act] = smallest > PHI_MIN
            bad = ~np.isfinite(rd_inf + rp_inf + mu)
            finished = ok | bad
            done[act[finished]] = True
            keep = ~finished
            if not keep.any() or _ == max_iter:
                break
            # restrict to the frames still iterating
            act = act[keep]
            xa, sa, nua, zla, zua, zma = xa[keep], sa[keep], nua[keep], zla[keep], zua[keep], zma[keep]
            aa, mat = aa[keep], mat[keep]
            dl, du, dm = dl[keep], du[keep], dm[keep]
            rdx, rds, rp, mu, ru, rm = rdx[keep], rds[keep], rp[keep], mu[keep], ru[keep], rm[keep]
            rd_now = rd_inf[keep]
            hdiag, hlow = hdiag[keep], (hlow[keep] if hlow is not None else None)
            n = len(act)
            iterations[act] += 1
            # condensed KKT matrix [[M, A'^T], [A', 0]] with M = H + sum_j (z_j/d_j) grad d_j grad d_j^T
            sl, su, sm = zla / dl, zua / du, zma / dm
            kkt = np.zeros((n, n_y + n_j, n_y + n_j))
            if hlow is not None:
                kkt[:, :n_m, :n_m] = hlow
            kkt[:, eye_idx, eye_idx] += hdiag + sl + su + (sm * mat * mat).sum(axis=1)
            if n_s:
                kkt[:, :n_m, n_m:n_y] = -np.swapaxes(sm * mat, 1, 2)
                kkt[:, n_m:n_y, :n_m] = -(sm * mat)
                sidx = np.arange(n_m, n_y)
                kkt[:, sidx, sidx] = sm.sum(axis=2)
            kkt[:, n_y:, :n_m] = aa
            kkt[:, :n_m, n_y:] = np.swapaxes(aa, 1, 2)
            lu = _Factor(kkt)

            def direction(tl: np.ndarray, tu: np.ndarray, tm: np.ndarray) -> tuple[np.ndarray, ...]:
                """Newton step for complementarity targets d_j z_j + (dd_j z_j + d_j dz_j) = t_j + d_j z_j
                (t: the change of d z wanted: sigma mu - d z - correction)."""
                # the slack rows' residuals enter through d_j + dd_j = (row value) + (its change)
                vl, vu, vm = tl / dl, (tu - zua * ru) / du, (tm - zma * rm) / dm
                rhs = np.zeros((n, n_y + n_j))
                rhs[:, :n_m] = -rdx + vl - vu - (vm * mat).sum(axis=1)
                rhs[:, n_m:n_y] = -rds + vm.sum(axis=2)
                rhs[:, n_y:] = -rp
                sol = lu.solve(rhs)
                dx, ds, dnu = sol[:, :n_m], sol[:, n_m:n_y], sol[:, n_y:]
                ddl, ddu = dx, -dx + ru
                ddm = ds[:, :, None] - mat * dx[:, None, :] + rm
                dzl = (tl - zla * ddl) / dl
                dzu = (tu - zua * ddu) / du
                dzm = (tm - zma * ddm) / dm
                return dx, ds, dnu, ddl, ddu, ddm, dzl, dzu, dzm

            def step(d: np.ndarray, dd: np.ndarray) -> np.ndarray:
                ratio = np.where(dd < 0, -d / np.where(dd < 0, dd, -1.0), np.inf)
                return ratio.reshape(n, -1).min(axis=1, initial=np.inf)

            # predictor (affine scaling)
            pl, pu, pm = -dl * zla, -du * zua, -dm * zma
            dx, ds, dnu, ddl, ddu, ddm, dzl, dzu, dzm = direction(pl, pu, pm)
            ap = np.minimum(1.0, np.minimum.reduce([step(dl, ddl), step(du, ddu), step(dm, ddm)]))
            ad = np.minimum(1.0, np.minimum.reduce([step(zla, dzl), step(zua, dzu), step(zma, dzm)]))
            mu_aff = (((dl + ap[:, None] * ddl) * (zla + ad[:, None] * dzl)).sum(1)
                      + ((du + ap[:, None] * ddu) * (zua + ad[:, None] * dzu)).sum(1)
                      + ((dm + ap[:, None, None] * ddm) * (zma + ad[:, None, None] * dzm)).sum(axis=(1, 2))) / m_ineq
            sigma = np.clip((mu_aff / mu) ** 3, 0.0, 1.0)
            # the barrier parameter never far ahead of stationarity (else the multipliers of the
            # near-active rows freeze before the dual residual is met), and never below what the
            # tolerance asks for
            target = np.maximum(sigma * mu, np.minimum(0.1 * mu, 1e-2 * rd_now)) + 1e-3 * tol
            # corrector: centring and the second-order term of the predictor
            cl = target[:, None] - dl * zla - ddl * dzl
            cu = target[:, None] - du * zua - ddu * dzu
            cm = target[:, None, None] - dm * zma - ddm * dzm
            dx, ds, dnu, ddl, ddu, ddm, dzl, dzu, dzm = direction(cl, cu, cm)
            ap = np.minimum(1.0, TAU * np.minimum.reduce([step(dl, ddl), step(du, ddu), step(dm, ddm)]))
            ad = np.minimum(1.0, TAU * np.minimum.reduce([step(zla, dzl), step(zua, dzu), step(zma, dzm)]))
            # one step length for primal and dual variables (the objective is nonlinear), cut
            # back until the residual of the perturbed KKT conditions (target mu) decreases: the
            # Newton direction is a descent direction of its norm; without this a warm start
            # can cycle on a strongly curved power mean
            al = np.minimum(ap, ad)
            mbt = mbt[keep]
            ra_k = ra[keep]

            def residual(sel: np.ndarray, a_: np.ndarray) -> np.ndarray:
                a1, a2 = a_[:, None], a_[:, None, None]
                xt = xa[sel] + a1 * dx[sel]
                st = sa[sel] + a1 * ds[sel]
                nut = nua[sel] + a1 * dnu[sel]
                zlt, zut, zmt = zla[sel] + a1 * dzl[sel], zua[sel] + a1 * dzu[sel], zma[sel] + a2 * dzm[sel]
                dut, dmt = du[sel] + a1 * ddu[sel], dm[sel] + a2 * ddm[sel]
                _, gr, _, _, _ = self._mean(mean_idx, w_mean, xt, act[sel], hessian=False)
                mt = mat[sel]
                t1, t2 = target[sel][:, None], target[sel][:, None, None]
                parts = [gr + np.einsum("tjm,tj->tm", aa[sel], nut) - zlt + zut + np.einsum("tkm,tkm->tm", zmt, mt),
                         w_max[None, :] - zmt.sum(axis=2), np.einsum("tjm,tm->tj", aa[sel], xt) - ra_k[sel],
                         (1.0 - xt) - dut, xt * zlt - t1, dut * zut - t1]
                sq = sum((q.reshape(len(xt), -1) ** 2).sum(axis=1) for q in parts)
                if n_s:
                    sq = sq + (((st[:, :, None] - (mt * xt[:, None, :] + mbt[sel])) - dmt) ** 2).sum(axis=(1, 2))
                    sq = sq + ((dmt * zmt - t2) ** 2).sum(axis=(1, 2))
                return np.sqrt(sq)

            sq0 = sum((q.reshape(n, -1) ** 2).sum(axis=1) for q in (rdx, rds, rp, ru, rm, dl * zla - target[:, None],
                                                                  du * zua - target[:, None],
                                                                  dm * zma - target[:, None, None]))
            norm0 = np.sqrt(sq0)  # the residual at the current point (alpha = 0)
            trial = np.arange(n)
            for _cut in range(LINE_SEARCH_CUTS):
                worse = residual(trial, al[trial]) > (1.0 - 1e-4 * al[trial]) * norm0[trial]
                trial = trial[worse]
                if len(trial) == 0:
                    break
                if _cut < LINE_SEARCH_CUTS - 1:
                    al[trial] *= 0.5
            x[act] = xa + al[:, None] * dx
            s[act] = sa + al[:, None] * ds
            nu[act] = nua + al[:, None] * dnu
            zl[act] = zla + al[:, None] * dzl
            zu[act] = zua + al[:, None] * dzu
            zm[act] = zma + al[:, None, None] * dzm
            su_[act] = du + al[:, None] * ddu
            sm_[act] = dm + al[:, None, None] * ddm
        converged = (res_d <= tol) & (res_p <= tol) & (mu_out <= 0.1 * tol) & smooth
        return IPMResult(x=x, s=s, nu=nu * self.row_scale, zl=zl, zu=zu, zm=zm,
                         max_terms=tuple(max_idx.tolist()), mean_terms=tuple(mean_idx.tolist()),
                         iterations=iterations, converged=converged, dual_residual=res_d, primal_residual=res_p,
                         mu=mu_out, smooth=smooth)


class _Factor:
    """A stack of KKT matrices for two right-hand sides per iteration (LU with partial pivoting
    each time: an explicit inverse loses the digits the near-active rows' z/d ~ 1/mu need)."""

    def __init__(self, mats: np.ndarray) -> None:
        self.mats = mats

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        return np.linalg.solve(self.mats, rhs[:, :, None])[:, :, 0]
