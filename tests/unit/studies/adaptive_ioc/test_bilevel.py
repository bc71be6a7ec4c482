"""Gradient bilevel IOC on the SYNTHETIC participant (known weights w = 0.5, the study's quick
test size: 6 intervals, 60 surrogate samples of order 3, inner tol 1e-8, CasADi's virtual machine):
the KKT sensitivity dz*/dw against central finite differences of the inner solution, an active-set
change detected, and the recovery of the known weights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitflow.config import load_yaml, validate_config
from gaitflow.ioc.sensitivity import active_set_change, classify_bounds, ocp_sensitivity
from gaitflow.studies.adaptive_ioc.bilevel import WalkingSignals, gradient_bilevel, reference_vector
from gaitflow.studies.adaptive_ioc.references import reference_signals
from gaitflow.studies.adaptive_ioc.stages import prepare_ioc
from tests.benchmarks import adaptive_ioc_synthetic as harness

ROOT = Path(__file__).resolve().parents[4]
TRUTH = np.array([0.5, 0.5, 0.5, 0.5])
MIXED = np.array([0.1, 2.0, 0.1, 2.0])
#: a point on the way from the mixed start (the bilevel's second iterate), away from the kink of
#: the solution map at the truth (where the one-sided differences differ by 40 %)
POINT = np.array([0.15231412, 1.26558917, 0.37870673, 1.53842921])
NAMES = ["w1", "w2", "w3", "w4"]


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GAITFLOW_COMPILE", "0")
        config = validate_config(load_yaml(ROOT / "config/config.yaml"), ROOT / "workflow/schemas/config.schema.yaml")
        settings = harness.settings_of(config, 6, 60, 3)
        inputs, subject = harness.synthetic_inputs(tmp_path_factory.mktemp("synthetic"), config, settings)
        prep = prepare_ioc("synthetic", inputs, subject, settings, MIXED, adaptive=False)
        yield prep


def test_sensitivity_matches_central_differences(synthetic) -> None:
    ioc = synthetic.ioc
    sol = ioc.solve("predict", POINT, warm_start=synthetic.prediction)
    sol = ioc.solve("predict", POINT, warm_start=sol)  # converged again from its own solution
    sens = ocp_sensitivity(ioc.ocp, sol, ioc.parameters("predict", POINT), NAMES)
    assert sens.residual < 1e-8
    signals = WalkingSignals(ioc)
    jac = signals.jacobian(sol, sens.dx)
    h = 1e-4
    for k in range(4):
        e = h * np.eye(4)[k]
        plus, minus = (ioc.solve("predict", POINT + s * e, warm_start=sol) for s in (1, -1))
        assert plus.report.success and minus.report.success
        fd = (plus.raw["x"] - minus.raw["x"]) / (2 * h)
        # decision vector (scaled states and controls): within 1e-2 of its largest derivative
        assert np.max(np.abs(fd - sens.dx[:, k])) < 1e-2 * np.max(np.abs(fd)), k
        sp, sm = signals.values(plus), signals.values(minus)
        for s in jac:
            fd_s = (sp[s] - sm[s]) / (2 * h)
            assert np.max(np.abs(fd_s - jac[s][:, k])) < 1e-2 * max(np.max(np.abs(fd_s)), 1e-6), (k, s)


def test_active_set_change_is_detected_and_predicted(synthetic) -> None:
    ioc = synthetic.ioc
    sol = synthetic.prediction
    sens = ocp_sensitivity(ioc.ocp, sol, ioc.parameters("predict", MIXED), NAMES, degenerate_tol=1e-4)
    step = POINT - MIXED
    t, why = sens.step_to_change(step)
    assert 0 < t < 1 and why  # the linear prediction leaves the active set inside the step
    other = ioc.solve("predict", POINT, warm_start=sol)
    ocp = ioc.ocp
    after = classify_bounds(other.raw["x"], ocp._lbx, ocp._ubx, other.raw["lam_x"], degenerate_tol=1e-4)
    changed = active_set_change(sens.bounds, after, ignore_weak=True)
    assert changed.size > 0
    # and a tiny step keeps it (strictly active or free entries only)
    near = ioc.solve("predict", MIXED + 1e-6 * step, warm_start=sol)
    same = classify_bounds(near.raw["x"], ocp._lbx, ocp._ubx, near.raw["lam_x"], degenerate_tol=1e-4)
    assert active_set_change(sens.bounds, same, ignore_weak=True).size == 0


def test_recovers_the_known_weights_from_the_mixed_start(synthetic) -> None:
    ioc = synthetic.ioc
    ref = reference_vector(reference_signals(synthetic.reference, ioc.problem, ioc.task.mass))
    res = gradient_bilevel(ioc, ref, MIXED, synthetic.prediction, true_weights=TRUTH, max_iterations=30)
    error = np.linalg.norm(res.weights - TRUTH) / np.linalg.norm(TRUTH)
    assert error < 1e-3, (res.weights, res.log[["iteration", "fitness", "status"]])
    assert res.fitness < 1e-3
    # every accepted iteration: one inner solve and one sensitivity solve (plus rejected trials and
    # the branch check): far fewer than the adaptive-reference IOC's two solves per update
    assert res.inner_solves <= 40 and res.sensitivity_solves <= 30


def test_methods_table_by_hand() -> None:
    from gaitflow.studies.adaptive_ioc.bilevel import methods_table

    def meta(w, solves, sens=0):
        return {"weights": w, "errors": {"rmse_sum": 0.01}, "dc_solves": solves, "sensitivity_solves": sens,
                "wall_s": 2.0, "synthetic": True}

    rows = [{"subject": "synthetic", "init": "mixed", "method": "adaptive_ioc",
             "metadata": meta([0.5, 0.5, 0.5, 0.6], 60), "true_weights": [0.5] * 4},
            {"subject": "synthetic", "init": "mixed", "method": "gradient_bilevel",
             "metadata": {**meta([0.5, 0.5, 0.5, 0.5], 20, 12),
                          "weight_bootstrap": {"inner_solves": 150, "wall_s": 0.5}}, "true_weights": [0.5] * 4},
            {"subject": "m", "init": "ones", "method": "gradient_bilevel", "metadata": meta([1, 1, 1, 1], 10, 5),
             "true_weights": None}]
    t = methods_table(rows)
    assert t["weight_error"].iloc[0] == pytest.approx(0.1 / 1.0)  # |(0, 0, 0, 0.1)| / |(0.5,) * 4|
    assert t["weight_error"].iloc[1] == 0.0 and np.isnan(t["weight_error"].iloc[2])
    assert t["solves_vs_adaptive_ioc"].tolist()[:2] == [1.0, 3.0] and np.isnan(t["solves_vs_adaptive_ioc"].iloc[2])
    assert t["sensitivity_solves"].tolist() == [0, 12, 5]
    # the bootstrap of the intervals is not the identification's cost: its time and solves apart
    assert t["wall_s"].tolist() == [2.0, 1.5, 2.0] and t["bootstrap_solves"].tolist() == [0, 150, 0]


def test_laplace_covariance_by_hand() -> None:
    """Two signals, linear in two weights: sigma_s^2 = |r_s|^2 / n_s * N / (N - K) and
    Cov = (sum_s J_s^T J_s / sigma_s^2)^-1, worked out by hand."""
    from gaitflow.studies.adaptive_ioc.bilevel import laplace_covariance

    j_a = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])  # n_a = 3
    j_b = np.array([[2.0, 0.0], [0.0, 0.0], [0.0, 0.0]])  # n_b = 3
    r_a, r_b = np.array([0.1, -0.1, 0.2]), np.array([0.3, 0.0, 0.0])
    fit = laplace_covariance([0.5, 0.5], {"a": r_a, "b": r_b}, {"a": j_a, "b": j_b})
    # N = 6, K = 2: sigma_a^2 = 0.06 / 3 * 6 / 4 = 0.03, sigma_b^2 = 0.09 / 3 * 1.5 = 0.045
    assert fit.sigma2 == pytest.approx({"a": 0.03, "b": 0.045})
    info = np.array([[2.0, 1.0], [1.0, 2.0]]) / 0.03 + np.array([[4.0, 0.0], [0.0, 0.0]]) / 0.045
    assert fit.covariance == pytest.approx(np.linalg.inv(info))
    lo, hi = fit.interval(0.95)
    assert hi - lo == pytest.approx(2 * 1.959964 * np.sqrt(np.diag(np.linalg.inv(info))), rel=1e-6)


#: reference noise of the bootstrap test: 1 deg on the joint angles, 1 % body weight on the GRF
NOISE = {"hip": np.radians(1.0), "knee": np.radians(1.0), "ankle": np.radians(1.0), "grf_x": 0.01, "grf_y": 0.01}


def test_laplace_covariance_matches_a_bootstrap(synthetic) -> None:
    """The known weights' own prediction (cold from the reference's trajectories at w = 0.5; at 6
    intervals it ends on another local optimum than the reference's chain, so its signals are the
    noise-free reference here) plus Gaussian noise (NOISE, seed 1); the weights identified by the
    gradient bilevel from the truth, their Laplace SD against the SD of 50 residual-bootstrap
    re-identifications (2 warm chord Gauss-Newton steps each): within a factor 1.5 for every weight
    (measured 0.96-1.32; Laplace SD of w1 0.14, of w2-w4 0.016-0.022)."""
    from gaitflow.studies.adaptive_ioc.bilevel import bootstrap_weights, laplace_covariance

    ioc = synthetic.ioc
    truth_sol = ioc.solve("predict", TRUTH, guess=synthetic.guess)
    assert truth_sol.report.success
    signals = WalkingSignals(ioc)
    clean = signals.values(truth_sol)
    rng = np.random.default_rng(1)
    noisy = {s: v + NOISE[s] * rng.standard_normal(v.size) for s, v in clean.items()}
    res = gradient_bilevel(ioc, noisy, TRUTH, truth_sol, true_weights=TRUTH, max_iterations=10)
    fitted = signals.values(res.solution)
    fit = laplace_covariance(res.weights, {s: fitted[s] - noisy[s] for s in fitted}, res.jacobian)
    # the residuals give back the noise's SD (70 samples, 4 weights)
    for s, sd in NOISE.items():
        assert 0.5 * sd < np.sqrt(fit.sigma2[s]) < 1.5 * sd, s
    boot, solves = bootstrap_weights(ioc, noisy, fit, res.solution, res.jacobian, 50, seed=2, iterations=2)
    assert solves == 100
    ratio = boot.std(axis=0, ddof=1) / fit.sd
    assert np.all((ratio > 1 / 1.5) & (ratio < 1.5)), (ratio, fit.sd)
    # and the interval covers the truth (it is about 2 sd wide each side)
    lo, hi = fit.interval(0.95)
    assert np.all((lo < TRUTH) & (TRUTH < hi)), (lo, hi)
    # the same at the stated noise (the form the rule reports as weight_identifiability, the one that
    # holds on noise-free references): the Laplace SD at NOISE against a parametric bootstrap over NOISE
    from gaitflow.studies.adaptive_ioc.intervals import interval_table

    at_noise = laplace_covariance(res.weights, {s: fitted[s] - noisy[s] for s in fitted}, res.jacobian, noise=NOISE)
    assert at_noise.sd == pytest.approx(fit.sd, rel=0.5)  # the residuals' SD is the noise's (above)
    pboot, _ = bootstrap_weights(ioc, noisy, at_noise, res.solution, res.jacobian, 50, seed=3, iterations=2,
                                 noise=NOISE)
    ratio = pboot.std(axis=0, ddof=1) / at_noise.sd
    assert np.all((ratio > 1 / 1.5) & (ratio < 1.5)), (ratio, at_noise.sd)
    # the torso weight w1 is the flat direction here: its interval several times the others'
    assert at_noise.sd[0] > 3 * at_noise.sd[1:].max(), at_noise.sd
    meta = {"weights": res.weights.tolist(), "weight_identifiability": at_noise.as_dict(0.95)}
    table = interval_table([{"subject": "synthetic", "init": "truth", "metadata": meta, "true_weights": TRUTH}])
    assert table["relative_half_width"].idxmax() == 0  # w1's row
