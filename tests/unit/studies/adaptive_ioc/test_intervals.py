"""The weights' intervals of the gradient bilevel IOC (issue 17): the table and figure written by
rule adaptive_ioc_methods against w +- z sqrt(diag(Cov)) computed here with numpy from the same
Jacobian, a flat direction (a weight the signals hardly depend on) gets a wide interval and is
marked not identified, and the bootstrap summary by hand."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gaitflow.studies.adaptive_ioc.bilevel import bootstrap_summary, laplace_covariance, signal_noise
from gaitflow.studies.adaptive_ioc.intervals import interval_table, plot_intervals, write_intervals
from gaitflow.studies.adaptive_ioc.walking import SIGNALS

Z95 = 1.959963984540054  # normal quantile 0.975
NOISE = {"angle_rad": np.radians(1.0), "grf_bw": 0.01}
WEIGHTS = np.array([0.5, 0.8, 1.2, 0.3])


def _participant(flat: int | None, seed: int = 3):
    """Jacobians of the five signals (24 samples each, O(0.1) rad or BW per unit weight) and small
    residuals; weight ``flat``'s column scaled by 1e-3 (the signals hardly depend on it)."""
    rng = np.random.default_rng(seed)
    jac = {s: 0.1 * rng.standard_normal((24, 4)) for s in SIGNALS}
    if flat is not None:
        for j in jac.values():
            j[:, flat] *= 1e-3
    residual = {s: 1e-3 * rng.standard_normal(24) for s in SIGNALS}
    return jac, residual


def _metadata(jac, residual, truth=None):
    noise = signal_noise(NOISE)
    at_noise = laplace_covariance(WEIGHTS, residual, jac, noise=noise)
    return {"weights": WEIGHTS.tolist(), "bilevel_status": "converged",
            "weight_uncertainty": laplace_covariance(WEIGHTS, residual, jac).as_dict(0.95),
            "weight_identifiability": {**at_noise.as_dict(0.95), "noise": noise}}


def _by_hand(jac):
    """Cov = (sum_s J_s^T J_s / noise_s^2)^-1 with numpy's inverse, and w +- z sd."""
    info = sum(j.T @ j / (NOISE["grf_bw"] if s.startswith("grf") else NOISE["angle_rad"]) ** 2
               for s, j in jac.items())
    sd = np.sqrt(np.diag(np.linalg.inv(info)))
    return WEIGHTS - Z95 * sd, WEIGHTS + Z95 * sd, sd


def test_signal_noise_maps_angles_and_forces() -> None:
    noise = signal_noise({"angle_rad": 0.02, "grf_bw": 0.03})
    assert noise == {"hip": 0.02, "knee": 0.02, "ankle": 0.02, "grf_x": 0.03, "grf_y": 0.03}


def test_table_and_figure_intervals_are_w_plus_minus_z_sd(tmp_path) -> None:
    jac, residual = _participant(flat=2)
    lo, hi, sd = _by_hand(jac)
    rows = [{"subject": "p05", "init": "ones", "metadata": _metadata(jac, residual),
             "true_weights": [0.5, 0.8, 1.0, 0.3]}]
    paths = write_intervals(interval_table(rows), tmp_path)
    assert [p.name for p in paths] == ["table_weight_intervals.csv", "table_weight_intervals.md",
                                       "fig_weight_intervals.png"]
    assert all(p.stat().st_size > 0 for p in paths)
    back = pd.read_csv(paths[0])
    noise_rows = back[back["source"] == "laplace_noise"].sort_values("weight")
    assert noise_rows["lower"].to_numpy() == pytest.approx(lo, rel=1e-9)
    assert noise_rows["upper"].to_numpy() == pytest.approx(hi, rel=1e-9)
    assert noise_rows["sd"].to_numpy() == pytest.approx(sd, rel=1e-9)
    # the flat w3: a wide interval (half width ~100x the weight), not identified; the others narrow
    rel = noise_rows["relative_half_width"].to_numpy()
    assert rel[2] > 10 and np.all(rel[[0, 1, 3]] < 0.1), rel
    assert noise_rows["identified"].tolist() == [True, True, False, True]
    # the interval of the flat weight covers its (wrong) truth, the others' their own
    assert noise_rows["covers_truth"].tolist() == [True, True, True, True]
    # the residual-based rows: from the residuals' variance (N = 120, K = 4), also by hand
    res_rows = back[back["source"] == "laplace_residual"].sort_values("weight")
    sig2 = {s: np.sum(r ** 2) / r.size * 120 / 116 for s, r in residual.items()}
    sd_r = np.sqrt(np.diag(np.linalg.inv(sum(jac[s].T @ jac[s] / sig2[s] for s in SIGNALS))))
    assert res_rows["upper"].to_numpy() == pytest.approx(WEIGHTS + Z95 * sd_r, rel=1e-9)
    # the figure's error bars (top axes, laplace_residual then laplace_noise) span the same intervals
    fig = plot_intervals(interval_table(rows))
    top = fig.axes[0]
    noise_bars = top.containers[1]
    segments = noise_bars.lines[2][0].get_segments()
    assert np.array([seg[0][1] for seg in segments]) == pytest.approx(lo, rel=1e-9)
    assert np.array([seg[1][1] for seg in segments]) == pytest.approx(hi, rel=1e-9)
    assert noise_bars.get_label() == "laplace_noise"


def test_a_well_posed_participant_identifies_every_weight() -> None:
    jac, residual = _participant(flat=None)
    table = interval_table([{"subject": "p01", "init": "ones", "metadata": _metadata(jac, residual),
                             "true_weights": None}])
    noise_rows = table[table["source"] == "laplace_noise"]
    assert noise_rows["identified"].all()
    assert noise_rows["covers_truth"].isna().all()  # no true weights: nothing to cover
    # no bootstrap in the metadata: no bootstrap rows
    assert set(table["source"]) == {"laplace_residual", "laplace_noise"}


def test_bootstrap_summary_by_hand() -> None:
    draws = np.column_stack([np.arange(1.0, 41.0), 2 * np.arange(1.0, 41.0)])  # 40 resamples, 2 weights
    s = bootstrap_summary(draws, 0.95)
    assert s["resamples"] == 40
    assert s["mean"] == pytest.approx([20.5, 41.0])
    assert s["weight_sd"] == pytest.approx([np.std(np.arange(1, 41), ddof=1), 2 * np.std(np.arange(1, 41), ddof=1)])
    # numpy's linear percentile: position 0.025 * 39 = 0.975 -> 1.975; 0.975 * 39 = 38.025 -> 39.025
    assert s["lower"] == pytest.approx([1.975, 3.95]) and s["upper"] == pytest.approx([39.025, 78.05])
    rows = [{"subject": "p09", "init": "ones", "true_weights": [10.0, 30.0],
             "metadata": {"weights": [20.0, 40.0], "weight_bootstrap": s, "bilevel_status": "converged"}}]
    t = interval_table(rows)
    assert t["source"].tolist() == ["bootstrap_noise"] * 2
    assert t["lower"].tolist() == pytest.approx([1.975, 3.95])
    assert t["covers_truth"].tolist() == [True, True]


def test_the_figure_wraps_participants_four_per_row() -> None:
    jac, residual = _participant(flat=None)
    rows = [{"subject": f"p{i:02d}", "init": "ones", "metadata": _metadata(jac, residual), "true_weights": None}
            for i in range(1, 6)]
    fig = plot_intervals(interval_table(rows))
    shown = [ax for ax in fig.axes if ax.get_visible()]
    assert len(fig.axes) == 16 and len(shown) == 10  # 2 rows of 4 columns, each a weights over a width axes
    assert [ax.get_title() for ax in shown if ax.get_title()] == [f"p{i:02d} / ones (converged)" for i in range(1, 6)]
