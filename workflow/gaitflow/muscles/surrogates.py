"""Polynomial surrogates of musculotendon length (Falisse et al. 2019; OpenSim's FunctionBasedPath).

A multivariate polynomial l(q) of total degree <= ``order`` in the coordinates a muscle spans
gives the length (m) and, by exact differentiation, the moment arms r_j = -dl/dq_j, smooth and
cheap inside optimisers (numpy or CasADi). Terms follow OpenSim's MultivariatePolynomialFunction
ordering: ascending powers with the *last* coordinate varying fastest, i.e. for three coordinates
``for i in 0..n: for j in 0..n-i: for k in 0..n-i-j: c * x^i * y^j * z^k``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gaitflow.errors import DataError
from gaitflow.io.files import parse_xml

__all__ = [
    "MultivariatePolynomial",
    "fit_length_polynomial",
    "polynomial_exponents",
    "read_function_based_paths",
]


def polynomial_exponents(dimension: int, order: int) -> np.ndarray:
    """Exponent rows (n_terms x dimension) in OpenSim's MultivariatePolynomialFunction order."""
    if dimension < 1 or order < 0:
        raise ValueError(f"dimension must be >= 1 and order >= 0 (got {dimension}, {order})")

    def rows(dim: int, budget: int) -> list[tuple[int, ...]]:
        if dim == 1:
            return [(p,) for p in range(budget + 1)]
        return [(p, *rest) for p in range(budget + 1) for rest in rows(dim - 1, budget - p)]

    return np.array(rows(dimension, order), dtype=int)


@dataclass
class MultivariatePolynomial:
    """l(q) = sum_t c_t prod_j q_j^e_tj over ``coordinates`` (rad or m); value in m."""

    coordinates: list[str]
    exponents: np.ndarray  # (n_terms, d) int
    coefficients: np.ndarray  # (n_terms,)

    @classmethod
    def of_order(cls, coordinates: Sequence[str], order: int, coefficients: Sequence[float]) -> MultivariatePolynomial:
        exps = polynomial_exponents(len(coordinates), order)
        coefs = np.asarray(coefficients, dtype=float)
        if coefs.size != len(exps):
            raise DataError(f"{coefs.size} coefficients for {len(coordinates)} coordinates of order {order}: "
                            f"expected {len(exps)}")
        return cls(list(coordinates), exps, coefs)

    @property
    def order(self) -> int:
        return int(self.exponents.sum(axis=1).max())

    def _monomials(self, q: Any) -> Any:
        """(n, n_terms) monomials of numeric q (n, d); or a CasADi row for a symbolic vector."""
        if isinstance(q, np.ndarray) or np.isscalar(q) or isinstance(q, list):
            return _monomial_matrix(np.atleast_2d(np.asarray(q, dtype=float)), self.exponents)
        import casadi as ca

        terms = []
        for row in self.exponents:
            term = 1
            for j, p in enumerate(row):
                if p:
                    term = term * q[j] ** int(p)
            terms.append(term)
        return ca.vertcat(*terms)

    def __call__(self, q: Any) -> Any:
        """Length (m) at q: numeric (n, d) -> (n,), or a CasADi expression of a d-vector."""
        m = self._monomials(q)
        if isinstance(m, np.ndarray):
            return m @ self.coefficients
        return _dot(self.coefficients, m)

    def gradient(self, q: np.ndarray) -> np.ndarray:
        """dl/dq (n, d) at numeric q (n, d). Moment arms are its negative."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.zeros_like(q)
        for j in range(q.shape[1]):
            e = self.exponents.copy()
            factor = e[:, j].astype(float)
            e[:, j] = np.maximum(e[:, j] - 1, 0)
            out[:, j] = _monomial_matrix(q, e) @ (self.coefficients * factor)
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"coordinates": self.coordinates, "exponents": self.exponents.tolist(),
                "coefficients": self.coefficients.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> MultivariatePolynomial:
        return cls(list(d["coordinates"]), np.asarray(d["exponents"], dtype=int), np.asarray(d["coefficients"], float))


def _monomial_matrix(q: np.ndarray, exponents: np.ndarray) -> np.ndarray:
    """(n, n_terms) products prod_j q_j^e_tj of numeric q (n, d): the same numbers as
    ``np.prod(q[:, None, :] ** exponents, axis=2)`` (same powers, multiplied in the same order),
    from a table of each coordinate's powers instead of n x n_terms x d powers."""
    exponents = np.asarray(exponents, dtype=int)
    if exponents.size == 0 or q.shape[1] == 0:
        return np.prod(q[:, None, :] ** exponents[None, :, :], axis=2)
    powers = np.arange(int(exponents.max()) + 1)
    out = None
    for j in range(q.shape[1]):
        table = q[:, j][:, None] ** powers[None, :]  # (n, max + 1), elementwise pow as before
        column = table[:, exponents[:, j]]
        out = column if out is None else out * column
    return out


def _dot(coefficients: np.ndarray, column: Any) -> Any:
    import casadi as ca

    return ca.dot(ca.DM(coefficients), column)


def read_function_based_paths(path: str | Path) -> dict[str, MultivariatePolynomial]:
    """OpenSim FunctionBasedPath set (``Set_FunctionBasedPath_``): muscle -> length polynomial."""
    path = Path(path)
    root = parse_xml(path, "Set_FunctionBasedPath_", "a FunctionBasedPath set")
    out: dict[str, MultivariatePolynomial] = {}
    for element in root.iter("FunctionBasedPath"):
        muscle = element.get("name", "").rstrip("/").split("/")[-1]
        coords = [p.rstrip("/").split("/")[-1] for p in (element.findtext("coordinate_paths") or "").split()]
        poly = element.find("./length_function/MultivariatePolynomialFunction")
        if poly is None:
            raise DataError(f"FunctionBasedPath {muscle!r} has no MultivariatePolynomialFunction length", path=path)
        dimension = int((poly.findtext("dimension") or "0").strip())
        order = int((poly.findtext("order") or "0").strip())
        coefs = [float(v) for v in (poly.findtext("coefficients") or "").split()]
        if dimension != len(coords):
            raise DataError(f"FunctionBasedPath {muscle!r}: dimension {dimension} but {len(coords)} coordinates",
                            path=path)
        out[muscle] = MultivariatePolynomial.of_order(coords, order, coefs)
    return out


def fit_length_polynomial(
    coordinates: Sequence[str],
    q: np.ndarray,
    length: np.ndarray,
    moment_arms: np.ndarray | None = None,
    *,
    order: int = 5,
    moment_arm_weight: float = 1.0,
) -> tuple[MultivariatePolynomial, dict[str, float]]:
    """Least-squares fit of l(q) (and, if given, of r = -dl/dq) on samples.

    q: (n, d) samples (rad/m); length: (n,) m; moment_arms: (n, d) m. Returns the polynomial and
    RMS/max fit errors of length and moment arms (m) on the samples.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    length = np.asarray(length, dtype=float)
    d = q.shape[1]
    if d != len(coordinates):
        raise ValueError(f"q has {d} columns for {len(coordinates)} coordinates")
    exps = polynomial_exponents(d, order)
    probe = MultivariatePolynomial(list(coordinates), exps, np.zeros(len(exps)))
    rows = [probe._monomials(q)]
    rhs = [length]
    if moment_arms is not None:
        for j in range(d):
            e = exps.copy()
            factor = e[:, j].astype(float)
            e[:, j] = np.maximum(e[:, j] - 1, 0)
            m = _monomial_matrix(q, e) * factor
            rows.append(-moment_arm_weight * m)
            rhs.append(moment_arm_weight * np.asarray(moment_arms, dtype=float)[:, j])
    a = np.vstack(rows)
    b = np.concatenate(rhs)
    coefs, *_ = np.linalg.lstsq(a, b, rcond=None)
    poly = MultivariatePolynomial(list(coordinates), exps, coefs)
    err = poly(q) - length
    stats = {"length_rms_m": float(np.sqrt(np.mean(err**2))), "length_max_m": float(np.abs(err).max())}
    if moment_arms is not None:
        merr = -poly.gradient(q) - moment_arms
        stats.update({"moment_arm_rms_m": float(np.sqrt(np.mean(merr**2))),
                      "moment_arm_max_m": float(np.abs(merr).max())})
    return poly, stats

