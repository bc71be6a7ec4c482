"""The three-muscle counterexample of Becanovic et al. (2022), derived by hand.

A = [1 1 1], tau = 1, f in [0, 1]^3, phi_1 = 1/2 f^T diag(5, 1.25, 1) f,
phi_2 = 1/2 f^T diag(1.25, 5, 1) f, measurement f* = (1/3, 1/3, 1/3).

Direct problem for w = (w_1, 1 - w_1): minimise 1/2 sum_i d_i f_i^2 with
d = (1.25 + 3.75 w_1, 5 - 3.75 w_1, 1) subject to sum_i f_i = 1. Stationarity d_i f_i = lambda
gives f_i = (1/d_i) / sum_j (1/d_j) (inside [0, 1], so no bound is active).

- w_1 = 0: d = (1.25, 5, 1), 1/d = (0.8, 0.2, 1), sum 2: f = (0.4, 0.1, 0.5);
  ||f - f*||^2 = (1/15)^2 + (7/30)^2 + (1/6)^2 = 0.0866667, distance 0.294392. w_1 = 1 mirrors it.
- w_1 = 1/2: d = (3.125, 3.125, 1), 1/d = (0.32, 0.32, 1), sum 1.64: f = (8/41, 8/41, 25/41);
  distance sqrt(2 (1/3 - 8/41)^2 + (25/41 - 1/3)^2) = 0.338547.
  The distance is symmetric in w_1 <-> 1 - w_1 and grows towards 1/2, so bilevel returns a vertex
  (distance 0.294392) and max-bilevel w = (1/2, 1/2) (distance 0.338547).
- Inverse KKT: residual r_i = d_i / 3 - lambda (lambda free): min over lambda is the spread of
  d/3 around its mean; d_1 + d_2 = 6.25 for every w, so the spread is least at d_1 = d_2, i.e.
  w = (1/2, 1/2): d/3 = (25/24, 25/24, 1/3), mean 29/36, residual
  sqrt(2 (25/24 - 29/36)^2 + (1/3 - 29/36)^2) = sqrt(0.334491) = 0.578352.
  At a vertex: d/3 = (5/12, 5/3, 1/3), mean 29/36: residual sqrt(1.115741) = 1.056287.
So inverse KKT returns the max-bilevel weights: the largest prediction error of all Pareto points.
"""

from __future__ import annotations

import numpy as np
import pytest

from gaitflow.studies.force_sharing.counterexample import COLUMNS, plot_counterexample, run_counterexample


@pytest.fixture(scope="module")
def result():
    return run_counterexample(resolution=10, n_curve=21)


def test_counterexample_numbers(result):
    table, _ = result
    assert list(table.columns) == COLUMNS and list(table["method"]) == ["bilevel", "max_bilevel", "ikkt"]
    row = table.set_index("method")
    # bilevel: a vertex (both are optimal; the grid lists w = (0, 1) first)
    assert sorted([row.loc["bilevel", "w_1"], row.loc["bilevel", "w_2"]]) == pytest.approx([0.0, 1.0], abs=1e-6)
    assert sorted(row.loc["bilevel", ["f_1", "f_2"]]) == pytest.approx([0.1, 0.4], abs=1e-6)
    assert row.loc["bilevel", "f_3"] == pytest.approx(0.5, abs=1e-6)
    assert row.loc["bilevel", "distance"] == pytest.approx(np.sqrt(0.0866667), abs=1e-6)
    assert row.loc["bilevel", "kkt_residual"] == pytest.approx(np.sqrt(1.115741), abs=1e-5)
    for method in ("max_bilevel", "ikkt"):
        assert row.loc[method, ["w_1", "w_2"]].to_numpy(float) == pytest.approx([0.5, 0.5], abs=1e-6)
        assert row.loc[method, ["f_1", "f_2", "f_3"]].to_numpy(float) == pytest.approx([8 / 41, 8 / 41, 25 / 41],
                                                                                      abs=1e-6)
        assert row.loc[method, "distance"] == pytest.approx(0.338547, abs=1e-6)
        assert row.loc[method, "kkt_residual"] == pytest.approx(np.sqrt(0.334491), abs=1e-5)
    # the study's finding: inverse KKT = max-bilevel = the largest error
    assert row.loc["ikkt", "distance"] > row.loc["bilevel", "distance"]


def test_counterexample_pareto_curve_and_figure(result, tmp_path):
    table, curve = result
    w1 = curve["w_1"]
    d = np.column_stack([1.25 + 3.75 * w1, 5 - 3.75 * w1, np.ones_like(w1)])
    exact = (1 / d) / (1 / d).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(curve["forces"], exact, atol=1e-7)
    plot_counterexample(table, curve, tmp_path / "ce.png")
    assert (tmp_path / "ce.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
