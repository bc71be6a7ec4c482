"""3-vectors as (x, y, z) tuples: the arithmetic shared by the scalar wrapping code
(:mod:`gaitflow.muscles.wrapping`, plain floats: much faster than numpy for single 3-vectors) and
its vectorised twin (:mod:`gaitflow.muscles.batch`, each component an (n,) array). Only operators
here, so that both get the same floating-point operations in the same order; square roots and
trigonometry stay in each module (``math`` for floats, numpy for arrays)."""

from __future__ import annotations

from typing import Any

Vec = tuple  # (x, y, z): floats, or (n,) float arrays


def sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def mul(s: Any, a: Vec) -> Vec:
    return (s * a[0], s * a[1], s * a[2])


def axpy(a: Vec, s: Any, b: Vec) -> Vec:
    """a + s * b"""
    return (a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2])


def dot(a: Vec, b: Vec) -> Any:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def dist2(a: Vec, b: Vec) -> Any:
    """|a - b|^2"""
    d0, d1, d2 = a[0] - b[0], a[1] - b[1], a[2] - b[2]
    return d0 * d0 + d1 * d1 + d2 * d2


def det3(r0: Vec, r1: Vec, r2: Vec) -> Any:
    """Determinant of the 3x3 matrix with rows r0, r1, r2."""
    return (
        r0[0] * (r1[1] * r2[2] - r1[2] * r2[1])
        - r0[1] * (r1[0] * r2[2] - r1[2] * r2[0])
        + r0[2] * (r1[0] * r2[1] - r1[1] * r2[0])
    )
