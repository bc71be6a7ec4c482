"""The three-muscle counterexample of Becanovic et al. (2022): inverse KKT returns the weights
of max-bilevel, i.e. the objective with the largest prediction error of all retrievable ones.

One joint, three muscles: A = [1 1 1], tau = 1, f in [0, 1]^3,
phi_1 = 1/2 f^T diag(5, 1.25, 1) f, phi_2 = 1/2 f^T diag(1.25, 5, 1) f, one measurement
f* = (1/3, 1/3, 1/3). For w = (w_1, 1 - w_1) the direct problem minimises 1/2 sum_i d_i f_i^2
with d = (1.25 + 3.75 w_1, 5 - 3.75 w_1, 1), so (interior optimum) f_i = (1/d_i) / sum_j (1/d_j):
the Pareto set is this curve for w_1 in [0, 1]. The distance ||f(w) - f*|| is symmetric about
w_1 = 1/2, largest there (f = (8/41, 8/41, 25/41), distance 0.33855) and smallest at the
vertices (f = (0.4, 0.1, 0.5) or (0.1, 0.4, 0.5), distance sqrt(0.08667) = 0.29439): bilevel
picks a vertex, max-bilevel w = (1/2, 1/2). Inverse KKT minimises ||D(w) f* + lambda 1||^2,
i.e. the spread of d/3; d_1 + d_2 = 6.25 for every w, so the spread is least at d_1 = d_2:
w = (1/2, 1/2), the max-bilevel weights (residual 0.57835; 1.05629 at a vertex).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from gaitflow.ioc.bilevel import bilevel
from gaitflow.ioc.inverse_kkt import inverse_kkt, kkt_residual
from gaitflow.studies.force_sharing.direct import DirectSolver
from gaitflow.studies.force_sharing.objectives import FrameData, Term

__all__ = ["counterexample_problem", "run_counterexample", "plot_counterexample", "COLUMNS"]

COLUMNS = ["method", "w_1", "w_2", "f_1", "f_2", "f_3", "distance", "kkt_residual"]
D1 = np.array([5.0, 1.25, 1.0])
D2 = np.array([1.25, 5.0, 1.0])
F_STAR = np.full(3, 1.0 / 3.0)


def counterexample_problem() -> DirectSolver:
    data = FrameData(muscles=("m1", "m2", "m3"), coordinates=("joint",), moment_arms=np.ones((1, 1, 3)),
                     torques=np.ones((1, 1)), f_min=np.zeros((1, 3)), f_max=np.ones((1, 3)), vmt=np.zeros((1, 3)),
                     f0=np.ones(3), pcsa=np.ones(3), mass=np.ones(3))
    one, zero = np.ones((1, 3)), np.zeros((1, 3))
    terms = [Term("phi_1", "mean", one, zero, zero, 0.5 * D1[None], zero),
             Term("phi_2", "mean", one, zero, zero, 0.5 * D2[None], zero)]
    return DirectSolver(data, terms)


def run_counterexample(resolution: int = 20, n_starts: int = 2,
                       n_curve: int = 101) -> tuple[pd.DataFrame, dict[str, Any]]:
    """The table of the counterexample (rows bilevel, max_bilevel, ikkt) and a dict with the
    Pareto curve for the figure."""
    solver = counterexample_problem()
    ref = F_STAR[None]
    rows = []
    for method, maximise in (("bilevel", False), ("max_bilevel", True)):
        res = bilevel(solver, ref, resolution=resolution, n_starts=n_starts, maximise=maximise)
        rows.append((method, res.weights, res.solution.forces[0]))
    ik = inverse_kkt(solver, ref)
    rows.append(("ikkt", ik.weights, solver.solve(ik.weights).forces[0]))
    table = pd.DataFrame([{"method": m, "w_1": w[0], "w_2": w[1], "f_1": f[0], "f_2": f[1], "f_3": f[2],
                           "distance": float(np.linalg.norm(f - F_STAR)),
                           "kkt_residual": kkt_residual(solver, ref, w)} for m, w, f in rows], columns=COLUMNS)
    w1 = np.linspace(0.0, 1.0, n_curve)
    curve, warm = [], None
    for a in w1:
        warm = solver.solve([a, 1 - a], warm=warm)
        curve.append(warm.forces[0])
    curve = np.array(curve)
    return table, {"w_1": w1, "forces": curve}


def plot_counterexample(table: pd.DataFrame, curve: dict[str, Any], path: str | Path) -> None:
    """Force simplex {f >= 0, f_1 + f_2 + f_3 = 1} (barycentric) with the Pareto set, the
    measurement and each method's prediction; beside it the distance along the Pareto set."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    corners = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, np.sqrt(3) / 2]])

    def xy(f: np.ndarray) -> np.ndarray:
        f = np.atleast_2d(f)
        return (f / f.sum(axis=1, keepdims=True)) @ corners

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 5.5))
    ax.fill(*corners.T, color="0.95", edgecolor="0.3")
    for c, name in zip(corners, ("f_1 = 1", "f_2 = 1", "f_3 = 1")):
        ax.annotate(name, c, textcoords="offset points", xytext=(0, -12 if c[1] == 0 else 5), ha="center")
    pareto = xy(curve["forces"])
    ax.plot(*pareto.T, "k-", lw=2, label="Pareto set (w_1 from 0 to 1)")
    ax.plot(*xy(F_STAR)[0], "k*", ms=14, label="measurement f*")
    markers = {"bilevel": ("o", "tab:blue"), "max_bilevel": ("s", "tab:red"), "ikkt": ("x", "tab:green")}
    for _, row in table.iterrows():
        m, c = markers[row["method"]]
        ax.plot(*xy(row[["f_1", "f_2", "f_3"]].to_numpy(float))[0], m, color=c, ms=10, mew=2,
                label=f"{row['method']}: w = ({row['w_1']:.2f}, {row['w_2']:.2f}), d = {row['distance']:.3f}")
    ax.set_aspect("equal")
    ax.axis("off")
    ax.legend(loc="upper center", fontsize=7, bbox_to_anchor=(0.5, 0.0), ncol=1, frameon=False)
    ax.set_title("force simplex f_1 + f_2 + f_3 = 1 (A f = tau)")
    dist = np.linalg.norm(curve["forces"] - F_STAR, axis=1)
    ax2.plot(curve["w_1"], dist, "k-")
    for _, row in table.iterrows():
        m, c = markers[row["method"]]
        ax2.plot(row["w_1"], row["distance"], m, color=c, ms=10, mew=2, label=row["method"])
    ax2.set_xlabel("w_1 (w_2 = 1 - w_1)")
    ax2.set_ylabel("||f(w) - f*||")
    ax2.set_title("prediction error along the Pareto set")
    ax2.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120, format="png")
    plt.close(fig)
