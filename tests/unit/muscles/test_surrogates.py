"""Polynomial length surrogates: OpenSim's term order, exact gradients, fits with known answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gaitflow.muscles.surrogates import (
    MultivariatePolynomial,
    fit_length_polynomial,
    polynomial_exponents,
    read_function_based_paths,
)

DATA = Path(__file__).resolve().parents[3] / "data"
FBP = DATA / "opensim_rajagopal_walk/subject_walk_scaled_FunctionBasedPathSet.xml"


def test_term_count_and_order() -> None:
    exps = polynomial_exponents(3, 5)
    assert len(exps) == 56  # C(5 + 3, 3)
    assert exps[:3].tolist() == [[0, 0, 0], [0, 0, 1], [0, 0, 2]]  # last coordinate fastest
    assert exps.sum(axis=1).max() == 5


def test_matches_opensim_multivariate_polynomial(opensim_ref) -> None:
    polys = read_function_based_paths(FBP)
    assert len(polys) == 80
    rng = np.random.default_rng(0)
    for name in ("addbrev_r", "bflh_r", "soleus_r", "recfem_l"):
        poly = polys[name]
        points = rng.uniform(-0.8, 0.8, (20, len(poly.coordinates)))
        ref = opensim_ref("multivariate_polynomial", coefficients=poly.coefficients.tolist(),
                          dimension=len(poly.coordinates), order=poly.order, points=points.tolist())
        np.testing.assert_allclose(poly(points), ref["values"], rtol=1e-12, atol=1e-15, err_msg=name)


def test_gradient_and_casadi_agree_with_finite_differences() -> None:
    import casadi as ca

    poly = read_function_based_paths(FBP)["bflh_r"]
    d = len(poly.coordinates)
    q = np.array([[0.3, -0.6, 0.1, 0.2][:d]])
    h = 1e-6
    fd = np.array([(poly(q + h * e) - poly(q - h * e))[0] / (2 * h) for e in np.eye(d)])
    np.testing.assert_allclose(poly.gradient(q)[0], fd, atol=1e-8)
    x = ca.SX.sym("q", d)
    f = ca.Function("l", [x], [poly(x), ca.gradient(poly(x), x)])
    value, grad = f(q[0])
    assert float(value) == pytest.approx(float(poly(q)[0]), abs=1e-14)
    np.testing.assert_allclose(np.array(grad).ravel(), poly.gradient(q)[0], atol=1e-13)


def test_fit_recovers_a_polynomial_exactly() -> None:
    rng = np.random.default_rng(1)
    truth = MultivariatePolynomial.of_order(["a", "b"], 3, rng.normal(size=10))
    q = rng.uniform(-1, 1, (200, 2))
    fitted, stats = fit_length_polynomial(["a", "b"], q, truth(q), -truth.gradient(q), order=3)
    np.testing.assert_allclose(fitted.coefficients, truth.coefficients, atol=1e-10)
    assert stats["length_rms_m"] < 1e-12 and stats["moment_arm_rms_m"] < 1e-12
    again = MultivariatePolynomial.from_dict(fitted.to_dict())
    np.testing.assert_array_equal(again(q), fitted(q))
