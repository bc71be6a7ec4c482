"""OpenSim ``Function`` objects of one coordinate, evaluated exactly as OpenSim 4 does.

OpenSim models describe coordinate-dependent geometry with Function objects: the
TransformAxis functions of a CustomJoint (knee translations as splines of the knee angle),
the ``x/y/z_location`` of a MovingPathPoint, the ``coupled_coordinates_function`` of a
CoordinateCouplerConstraint. This module reads them from the .osim XML and evaluates them
with the same values and the same first and second derivatives as OpenSim, for

* numbers and numpy arrays (elementwise, vectorised; returns a float for a scalar input and
  an array of the input's shape otherwise), and
* CasADi ``SX``/``MX``/``DM`` expressions (elementwise), built from ``casadi.if_else`` and
  comparisons, so algorithmic differentiation gives the exact derivative in every segment.

The definitions follow OpenSim's own implementation (``OpenSim/Common``), verified against
the opensim Python package in the unit tests:

``SimmSpline`` (``NaturalCubicSpline`` and ``natCubicSpline`` are registered by OpenSim 4 as
    aliases of it): the SIMM cubic spline (Forsythe, Malcolm & Moler ``spline``): an
    interpolating C2 cubic whose end conditions set the third derivative at each end to
    that of the cubic through the first (last) four points (divided differences); with three
    points that third derivative is zero, so the spline is the interpolating parabola; with
    two points it is the straight line. Knot spacings are floored at
    ``TINY_NUMBER = 1e-7`` (gaitflow requires strictly increasing x). Outside
    ``[x[0], x[-1]]`` it continues along the **tangent line** at the end knot: value
    ``y0 + (x - x0) * b0``, first derivative ``b0``, second derivative 0. Within
    ``ROUNDOFF_ERROR = 2e-13`` inside an end knot OpenSim returns the knot's own values
    (``y``, ``b``, ``2c``); the numpy path reproduces that band exactly, the CasADi path
    uses the end segment's polynomial there (keeps derivatives consistent; differs by
    <= 2e-13 * |slope|). Interior segments are located with OpenSim's binary search, so a
    value exactly on an interior knot uses the same segment OpenSim does.
``PiecewiseLinearFunction``: linear interpolation, extrapolated with the end segments'
    slopes; its derivative is the segment slope (second and higher derivatives 0).
``PolynomialFunction``: ``SimTK::Function::Polynomial``; coefficients are listed **from the
    highest power to the constant** (``<coefficients>a b c</coefficients>`` is
    ``a x^2 + b x + c``), evaluated by Horner's scheme.
``LinearFunction``: ``<coefficients>slope intercept</coefficients>``.
``Constant``: ``<value>``.
``MultiplierFunction``: ``scale * inner(x)`` (derivatives scaled likewise); OpenSim reads
    the inner function only from a ``<function>`` wrapper, in 3.x and 4.x files alike.

XML layouts: OpenSim 4 writes a TransformAxis function as ``<SimmSpline name="function">``,
OpenSim 3 as ``<function><SimmSpline>..``; MovingPathPoint locations, coupler functions and
MultiplierFunction inners are wrapped in every version (``<x_location><SimmSpline>..``).
:func:`find_function` accepts either layout for any holder.

casadi is imported on the first symbolic evaluation only, so the numeric path also works in
a process that cannot load casadi (e.g. one that loaded the opensim wheel, which bundles a
libcasadi of the same soname).

Anything else (``GCVSpline``, ``StepFunction``, ``Sine``, ...) is a :class:`ModelError`:
gaitflow does not evaluate a function it cannot reproduce exactly.
"""

from __future__ import annotations

import abc
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from gaitflow.errors import DataError, ModelError

__all__ = [
    "Function",
    "Constant",
    "LinearFunction",
    "SimmSpline",
    "NaturalCubicSpline",
    "PiecewiseLinearFunction",
    "PolynomialFunction",
    "MultiplierFunction",
    "read_function",
    "find_function",
    "to_dict",
    "from_dict",
    "FUNCTION_TYPES",
    "TINY_NUMBER",
    "ROUNDOFF_ERROR",
]

#: OpenSim's SimmMacros.h: knot spacings are floored at this value.
TINY_NUMBER = 0.0000001
#: OpenSim's SimmMacros.h: |x - x_end| <= this counts as "on the end knot".
ROUNDOFF_ERROR = 0.0000000000002


# Function class names known to OpenSim 4 (Function subclasses registered by osimCommon and
# osimSimulation). They identify function elements in the XML; only some are supported.
_KNOWN_FUNCTION_TAGS = frozenset(
    {
        "Constant",
        "LinearFunction",
        "SimmSpline",
        "NaturalCubicSpline",
        "natCubicSpline",
        "PiecewiseLinearFunction",
        "PiecewiseConstantFunction",
        "PolynomialFunction",
        "MultiplierFunction",
        "GCVSpline",
        "StepFunction",
        "Sine",
        "ExpressionBasedFunction",
        "MultivariatePolynomialFunction",
        "SmoothSegmentedFunction",
        "ActiveForceLengthCurve",
        "FiberForceLengthCurve",
        "FiberCompressiveForceLengthCurve",
        "FiberCompressiveForceCosPennationCurve",
        "ForceVelocityCurve",
        "ForceVelocityInverseCurve",
        "TendonForceLengthCurve",
    }
)
# Property names OpenSim uses for a single function held by an object.
_FUNCTION_PROPERTIES = frozenset(
    {"function", "x_location", "y_location", "z_location", "coupled_coordinates_function"}
)


# ---------------------------------------------------------------------------------------------
# evaluation helpers
# ---------------------------------------------------------------------------------------------


def _is_symbolic(x: Any) -> bool:
    """A CasADi SX/MX/DM, recognised without importing casadi (see _casadi)."""
    return type(x).__module__.split(".")[0] == "casadi"


def _casadi() -> Any:
    """casadi, imported on first symbolic use only.

    The numeric path never needs it, so this module also works in a process where casadi
    cannot be loaded (e.g. next to the opensim package, which bundles its own libcasadi).
    """
    import casadi

    return casadi


def _check_order(order: Any) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
        raise TypeError(f"derivative order must be an int, got {order!r}")
    if order < 0:
        raise ValueError(f"derivative order must be >= 0, got {order}")
    return int(order)


def _sym_full(x: Any, value: float) -> Any:
    """A constant CasADi matrix of x's type and shape (a branch value for if_else)."""
    return type(x).ones(x.size1(), x.size2()) * float(value)


def _opensim_segment(knots: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Segment index k (x in [knots[k], knots[k+1]]) exactly as OpenSim's binary search picks it.

    ``xs`` is 1-D; values are clipped to the knot range (callers overwrite out-of-range
    results). The loop runs over bisection steps (about log2(n)), never over samples.
    """
    n = knots.size
    k = np.zeros(xs.shape, dtype=np.intp)
    if n < 3:
        return k
    xs = np.clip(xs, knots[0], knots[-1])
    lo = np.zeros(xs.shape, dtype=np.intp)
    hi = np.full(xs.shape, n, dtype=np.intp)
    active = np.arange(xs.size)
    while active.size:
        mid = (lo[active] + hi[active]) // 2
        xa = xs[active]
        below = xa < knots[mid]
        above = ~below & (xa > knots[np.minimum(mid + 1, n - 1)])
        hi[active[below]] = mid[below]
        lo[active[above]] = mid[above]
        done = ~(below | above)
        k[active[done]] = mid[done]
        active = active[~done]
    return k


def _sym_segment_tree(x: Any, knots: np.ndarray, leaf: Callable[[int], Any]) -> Any:
    """OpenSim's binary search unrolled into nested ``if_else``: leaf(k) on segment k."""
    ca = _casadi()
    n = knots.size
    if n < 3:
        return leaf(0)

    def node(lo: int, hi: int) -> Any:
        if hi - lo == 1:
            return leaf(lo)
        mid = (lo + hi) // 2
        expr = leaf(mid)
        if mid + 1 < n - 1:  # "x > knots[mid+1]" cannot happen for x <= knots[-1] otherwise
            expr = ca.if_else(x > float(knots[mid + 1]), node(mid, hi), expr)
        return ca.if_else(x < float(knots[mid]), node(lo, mid), expr)

    return node(0, n)


def _as_float_array(values: Any, what: str) -> np.ndarray:
    try:
        array = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{what} must be numbers, got {values!r}") from exc
    if array.ndim != 1:
        raise DataError(f"{what} must be a 1-D list of numbers, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise DataError(f"{what} must be finite, got {array.tolist()}")
    return array


def _as_float(value: Any, what: str) -> float:
    if isinstance(value, bool):
        raise DataError(f"{what} must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise DataError(f"{what} must be a number, got {value!r}") from exc
    if not math.isfinite(number):
        raise DataError(f"{what} must be finite, got {number}")
    return number


def _check_knots(x: Any, y: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    xa = _as_float_array(x, f"{what} x")
    ya = _as_float_array(y, f"{what} y")
    if xa.size != ya.size:
        raise DataError(f"{what}: x holds {xa.size} values but y holds {ya.size}")
    if xa.size < 2:
        raise DataError(f"{what} needs at least 2 points, got {xa.size}")
    if np.any(np.diff(xa) <= 0.0):
        bad = int(np.flatnonzero(np.diff(xa) <= 0.0)[0])
        raise DataError(
            f"{what}: x must be strictly increasing, but x[{bad}] = {xa[bad]!r} "
            f">= x[{bad + 1}] = {xa[bad + 1]!r}"
        )
    xa.setflags(write=False)
    ya.setflags(write=False)
    return xa, ya


# ---------------------------------------------------------------------------------------------
# classes
# ---------------------------------------------------------------------------------------------


class Function(abc.ABC):
    """A scalar function y = f(x) of one coordinate value x (SI units of that coordinate).

    ``f(x)`` and ``f.derivative(x, order)`` accept a float, a numpy array (elementwise) or a
    CasADi SX/MX/DM expression (elementwise) and return the same kind.
    """

    #: the OpenSim class name (XML tag) of this function
    type_name: str = "Function"

    @abc.abstractmethod
    def __call__(self, x: Any) -> Any:
        """Value f(x)."""

    @abc.abstractmethod
    def derivative(self, x: Any, order: int = 1) -> Any:
        """d^order f / dx^order at x (order 0 is the value)."""

    @abc.abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable description; :func:`from_dict` rebuilds the same function."""

    @property
    def affine(self) -> tuple[float, float] | None:
        """(slope, intercept) if the function is affine everywhere (math exact), else None."""
        return None

    @property
    def constant_value(self) -> float | None:
        """The value if the function is constant everywhere, else None."""
        line = self.affine
        if line is not None and line[0] == 0.0:
            return line[1]
        return None

    @property
    def is_constant(self) -> bool:
        return self.constant_value is not None

    @property
    def is_identity(self) -> bool:
        """True for f(x) = x (e.g. ``LinearFunction`` with slope 1, intercept 0)."""
        return self.affine == (1.0, 0.0)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Function):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(repr(self.to_dict()))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.to_dict()!r})"


class _Evaluated(Function):
    """Dispatches inputs to a numpy (1-D float array) or a CasADi implementation."""

    #: highest derivative order OpenSim provides (None: any)
    max_order: int | None = None

    def __call__(self, x: Any) -> Any:
        return self._evaluate(x, 0)

    def derivative(self, x: Any, order: int = 1) -> Any:
        order = _check_order(order)
        if self.max_order is not None and order > self.max_order:
            raise ValueError(
                f"{self.type_name} derivatives are defined up to order {self.max_order} "
                f"(as in OpenSim), got {order}"
            )
        return self._evaluate(x, order)

    def _evaluate(self, x: Any, order: int) -> Any:
        if _is_symbolic(x):
            return self._sym(x, order)
        array = np.asarray(x, dtype=float)
        out = self._np(array.reshape(-1), order).reshape(array.shape)
        if array.ndim == 0 and not isinstance(x, np.ndarray):
            return float(out)
        return out

    @abc.abstractmethod
    def _np(self, x: np.ndarray, order: int) -> np.ndarray:
        """Evaluation on a 1-D float array."""

    @abc.abstractmethod
    def _sym(self, x: Any, order: int) -> Any:
        """Evaluation on a CasADi expression."""


class Constant(_Evaluated):
    """OpenSim ``Constant``: f(x) = value."""

    type_name = "Constant"

    def __init__(self, value: float = 0.0) -> None:
        self.value = _as_float(value, "Constant value")

    def _np(self, x: np.ndarray, order: int) -> np.ndarray:
        return np.full(x.shape, self.value if order == 0 else 0.0)

    def _sym(self, x: Any, order: int) -> Any:
        return _sym_full(x, self.value if order == 0 else 0.0)

    @property
    def affine(self) -> tuple[float, float]:
        return (0.0, self.value)

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type_name, "value": self.value}


class LinearFunction(_Evaluated):
    """OpenSim ``LinearFunction``: f(x) = slope * x + intercept."""

    type_name = "LinearFunction"

    def __init__(self, slope: float = 1.0, intercept: float = 0.0) -> None:
        self.slope = _as_float(slope, "LinearFunction slope")
        self.intercept = _as_float(intercept, "LinearFunction intercept")

    def _np(self, x: np.ndarray, order: int) -> np.ndarray:
        if order == 0:
            return self.slope * x + self.intercept
        return np.full(x.shape, self.slope if order == 1 else 0.0)

    def _sym(self, x: Any, order: int) -> Any:
        if order == 0:
            return self.slope * x + self.intercept
        return _sym_full(x, self.slope if order == 1 else 0.0)

    @property
    def affine(self) -> tuple[float, float]:
        return (self.slope, self.intercept)

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type_name, "slope": self.slope, "intercept": self.intercept}


class PolynomialFunction(_Evaluated):
    """OpenSim ``PolynomialFunction`` (``SimTK::Function::Polynomial``).

    ``coefficients`` run from the highest power down to the constant term, as in the XML:
    ``[a, b, c]`` is ``a x^2 + b x + c``.
    """

    type_name = "PolynomialFunction"

    def __init__(self, coefficients: Sequence[float] = (1.0,)) -> None:
        coefficients = _as_float_array(coefficients, "PolynomialFunction coefficients")
        if coefficients.size == 0:
            raise DataError("PolynomialFunction needs at least one coefficient")
        coefficients.setflags(write=False)
        self.coefficients = coefficients

    def _derivative_coefficients(self, order: int) -> list[float]:
        # SimTK: coeff_i *= (p - i - j) for j < order, Horner over i <= p - order.
        p = self.coefficients.size - 1
        out = []
        for i in range(p - order + 1):
            coeff = float(self.coefficients[i])
            for j in range(order):
                coeff *= p - i - j
            out.append(coeff)
        return out

    def _np(self, x: np.ndarray, order: int) -> np.ndarray:
        value = np.zeros(x.shape)
        for coeff in self._derivative_coefficients(order):
            value = value * x + coeff
        return value

    def _sym(self, x: Any, order: int) -> Any:
        value = _sym_full(x, 0.0)
        for coeff in self._derivative_coefficients(order):
            value = value * x + coeff
        return value

    @property
    def affine(self) -> tuple[float, float] | None:
        c = self.coefficients
        if c.size > 2 and np.any(c[:-2] != 0.0):
            return None
        if c.size == 1:
            return (0.0, float(c[0]))
        return (float(c[-2]), float(c[-1]))

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type_name, "coefficients": self.coefficients.tolist()}


class _Knotted(_Evaluated):
    """Shared parts of the functions defined by (x, y) points."""

    def __init__(self, x: Sequence[float], y: Sequence[float]) -> None:
        self._x, self._y = _check_knots(x, y, self.type_name)
        self._compute()

    @abc.abstractmethod
    def _compute(self) -> None: ...

    @property
    def x(self) -> np.ndarray:
        """Knot abscissae (read-only)."""
        return self._x

    @property
    def y(self) -> np.ndarray:
        """Knot ordinates (read-only)."""
        return self._y

    @property
    def domain(self) -> tuple[float, float]:
        """(x[0], x[-1]); outside it the function is extrapolated linearly."""
        return float(self._x[0]), float(self._x[-1])

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type_name, "x": self._x.tolist(), "y": self._y.tolist()}

    def _regions(self, x: np.ndarray) -> tuple[np.ndarray, ...]:
        """OpenSim's tests in order: below, above, on the first knot, on the last knot."""
        x0, xn = self._x[0], self._x[-1]
        below = x < x0
        above = x > xn
        inside = ~below & ~above
        near_first = inside & (np.abs(x - x0) <= ROUNDOFF_ERROR)
        near_last = inside & ~near_first & (np.abs(x - xn) <= ROUNDOFF_ERROR)
        return below, above, near_first, near_last

    def _linear_ends(self, out: np.ndarray, x: np.ndarray, order: int) -> tuple[np.ndarray, ...]:
        """Overwrite ``out`` (value, order 0, or slope, order 1) where OpenSim does not use the
        segment polynomial: outside the knots the tangent lines at the end knots (slope ``_b``), on
        an end knot that knot's own value/slope. Returns the regions for order-2 callers."""
        xk, y, b = self._x, self._y, self._b
        below, above, near_first, near_last = self._regions(x)
        n1 = xk.size - 1
        if order == 0:
            out[below] = y[0] + (x[below] - xk[0]) * b[0]
            out[above] = y[n1] + (x[above] - xk[n1]) * b[n1]
            out[near_first] = y[0]
            out[near_last] = y[n1]
        elif order == 1:
            out[below | near_first] = b[0]
            out[above | near_last] = b[n1]
        return below, above, near_first, near_last


class SimmSpline(_Knotted):
    """OpenSim ``SimmSpline``: SIMM's interpolating cubic spline, tangent-line extrapolation.

    On segment k (``x[k] <= x <= x[k+1]``, dx = x - x[k]):
    ``f = y[k] + dx*(b[k] + dx*(c[k] + dx*d[k]))``; coefficients as OpenSim's
    ``SimmSpline::calcCoefficients`` computes them (see the module docstring).
    """

    type_name = "SimmSpline"
    max_order = 2

    def _compute(self) -> None:
        self._b, self._c, self._d = _simm_coefficients(self._x, self._y)

    @property
    def coefficients(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """OpenSim's (b, c, d) arrays (length n; b[-1], c[-1] are end-knot slope, c)."""
        return self._b.copy(), self._c.copy(), self._d.copy()

    @property
    def affine(self) -> tuple[float, float] | None:
        b, c, d = self._b, self._c, self._d
        if np.any(c != 0.0) or np.any(d != 0.0) or np.any(b != b[0]):
            return None
        slope = float(b[0])
        return (slope, float(self._y[0] - slope * self._x[0]))

    def _np(self, x: np.ndarray, order: int) -> np.ndarray:
        xk, y, b, c, d = self._x, self._y, self._b, self._c, self._d
        k = _opensim_segment(xk, x)
        dx = x - xk[k]
        if order == 0:
            out = y[k] + dx * (b[k] + dx * (c[k] + dx * d[k]))
        elif order == 1:
            out = b[k] + dx * (2.0 * c[k] + 3.0 * dx * d[k])
        else:
            out = 2.0 * c[k] + 6.0 * dx * d[k]
        below, above, near_first, near_last = self._linear_ends(out, x, order)
        if order == 2:
            out[below | above] = 0.0
            out[near_first] = 2.0 * c[0]
            out[near_last] = 2.0 * c[-1]
        return out

    def _sym(self, x: Any, order: int) -> Any:
        xk, y, b, c, d = self._x, self._y, self._b, self._c, self._d
        n1 = xk.size - 1

        def leaf(k: int) -> Any:
            dx = x - float(xk[k])
            bk, ck, dk = float(b[k]), float(c[k]), float(d[k])
            if order == 0:
                return float(y[k]) + dx * (bk + dx * (ck + dx * dk))
            if order == 1:
                return bk + dx * (2.0 * ck + 3.0 * dx * dk)
            return 2.0 * ck + 6.0 * dx * dk

        ca = _casadi()
        inner = _sym_segment_tree(x, xk, leaf)
        if order == 0:
            left = float(y[0]) + (x - float(xk[0])) * float(b[0])
            right = float(y[n1]) + (x - float(xk[n1])) * float(b[n1])
        elif order == 1:
            left, right = _sym_full(x, b[0]), _sym_full(x, b[n1])
        else:
            left = right = _sym_full(x, 0.0)
        return ca.if_else(x < float(xk[0]), left, ca.if_else(x > float(xk[n1]), right, inner))


class NaturalCubicSpline(SimmSpline):
    """OpenSim 3 ``NaturalCubicSpline``: OpenSim 4 reads it as a :class:`SimmSpline`.

    (Its OpenSim 3 implementation was the same SIMM spline, not a natural spline.)
    """

    type_name = "NaturalCubicSpline"


class PiecewiseLinearFunction(_Knotted):
    """OpenSim ``PiecewiseLinearFunction``: linear interpolation, end-slope extrapolation."""

    type_name = "PiecewiseLinearFunction"

    def _compute(self) -> None:
        x, y = self._x, self._y
        b = np.empty(x.size)
        for i in range(x.size - 1):
            b[i] = (y[i + 1] - y[i]) / max(TINY_NUMBER, x[i + 1] - x[i])
        b[-1] = b[-2]
        b.setflags(write=False)
        self._b = b

    @property
    def affine(self) -> tuple[float, float] | None:
        if np.any(self._b != self._b[0]):
            return None
        slope = float(self._b[0])
        return (slope, float(self._y[0] - slope * self._x[0]))

    def _np(self, x: np.ndarray, order: int) -> np.ndarray:
        xk, y, b = self._x, self._y, self._b
        if order >= 2:
            return np.zeros(x.shape)
        k = _opensim_segment(xk, x)
        out = y[k] + (x - xk[k]) * b[k] if order == 0 else b[k].astype(float)
        self._linear_ends(out, x, order)
        return out

    def _sym(self, x: Any, order: int) -> Any:
        xk, y, b = self._x, self._y, self._b
        if order >= 2:
            return _sym_full(x, 0.0)
        n1 = xk.size - 1

        def leaf(k: int) -> Any:
            if order == 0:
                return float(y[k]) + (x - float(xk[k])) * float(b[k])
            return _sym_full(x, b[k])

        ca = _casadi()
        inner = _sym_segment_tree(x, xk, leaf)
        if order == 0:
            left = float(y[0]) + (x - float(xk[0])) * float(b[0])
            right = float(y[n1]) + (x - float(xk[n1])) * float(b[n1])
        else:  # the end slopes (OpenSim reports them on the end knots too)
            left, right = _sym_full(x, b[0]), _sym_full(x, b[n1])
        return ca.if_else(x < float(xk[0]), left, ca.if_else(x > float(xk[n1]), right, inner))


class MultiplierFunction(_Evaluated):
    """OpenSim ``MultiplierFunction``: f(x) = scale * inner(x)."""

    type_name = "MultiplierFunction"

    def __init__(self, function: Function, scale: float = 1.0) -> None:
        if not isinstance(function, Function):
            raise TypeError(f"MultiplierFunction wraps a Function, got {function!r}")
        self.function = function
        self.scale = _as_float(scale, "MultiplierFunction scale")
        self.max_order = getattr(function, "max_order", None)

    def _np(self, x: np.ndarray, order: int) -> np.ndarray:
        inner = self.function.derivative(x, order) if order else self.function(x)
        return np.asarray(inner, dtype=float) * self.scale

    def _sym(self, x: Any, order: int) -> Any:
        inner = self.function.derivative(x, order) if order else self.function(x)
        return inner * self.scale

    @property
    def affine(self) -> tuple[float, float] | None:
        line = self.function.affine
        if line is None:
            return None
        return (self.scale * line[0], self.scale * line[1])

    @property
    def is_identity(self) -> bool:
        return self.scale == 1.0 and self.function.is_identity

    def to_dict(self) -> dict[str, Any]:
        return {"type": self.type_name, "scale": self.scale, "function": self.function.to_dict()}


# ---------------------------------------------------------------------------------------------
# SimmSpline coefficients: OpenSim's SimmSpline::calcCoefficients, operation for operation
# ---------------------------------------------------------------------------------------------


def _simm_coefficients(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = x.size
    xs = [float(v) for v in x]
    ys = [float(v) for v in y]
    b = [0.0] * n
    c = [0.0] * n
    d = [0.0] * n
    if n == 2:
        t = max(TINY_NUMBER, xs[1] - xs[0])
        b[0] = b[1] = (ys[1] - ys[0]) / t
    else:
        nm1, nm2 = n - 1, n - 2
        # tridiagonal system: b = diagonal, d = off-diagonal, c = right-hand side
        d[0] = max(TINY_NUMBER, xs[1] - xs[0])
        c[1] = (ys[1] - ys[0]) / d[0]
        for i in range(1, nm1):
            d[i] = max(TINY_NUMBER, xs[i + 1] - xs[i])
            b[i] = 2.0 * (d[i - 1] + d[i])
            c[i + 1] = (ys[i + 1] - ys[i]) / d[i]
            c[i] = c[i + 1] - c[i]
        # end conditions: third derivatives at the ends from divided differences
        b[0] = -d[0]
        b[nm1] = -d[nm2]
        c[0] = 0.0
        c[nm1] = 0.0
        if n > 3:
            d31 = max(TINY_NUMBER, xs[3] - xs[1])
            d20 = max(TINY_NUMBER, xs[2] - xs[0])
            d1 = max(TINY_NUMBER, xs[nm1] - xs[n - 3])
            d2 = max(TINY_NUMBER, xs[nm2] - xs[n - 4])
            d30 = max(TINY_NUMBER, xs[3] - xs[0])
            d3 = max(TINY_NUMBER, xs[nm1] - xs[n - 4])
            c[0] = c[2] / d31 - c[1] / d20
            c[nm1] = c[nm2] / d1 - c[n - 3] / d2
            c[0] = c[0] * d[0] * d[0] / d30
            c[nm1] = -c[nm1] * d[nm2] * d[nm2] / d3
        # forward elimination
        for i in range(1, n):
            t = d[i - 1] / b[i - 1]
            b[i] -= t * d[i - 1]
            c[i] -= t * c[i - 1]
        # back substitution
        c[nm1] /= b[nm1]
        for j in range(nm1):
            i = nm2 - j
            c[i] = (c[i] - d[i] * c[i + 1]) / b[i]
        # polynomial coefficients
        b[nm1] = (ys[nm1] - ys[nm2]) / d[nm2] + d[nm2] * (c[nm2] + 2.0 * c[nm1])
        for i in range(nm1):
            b[i] = (ys[i + 1] - ys[i]) / d[i] - d[i] * (c[i + 1] + 2.0 * c[i])
            d[i] = (c[i + 1] - c[i]) / d[i]
            c[i] *= 3.0
        c[nm1] *= 3.0
        d[nm1] = d[nm2]
    arrays = tuple(np.array(v, dtype=float) for v in (b, c, d))
    for array in arrays:
        array.setflags(write=False)
    return arrays  # type: ignore[return-value]


# ---------------------------------------------------------------------------------------------
# XML
# ---------------------------------------------------------------------------------------------

#: XML tag -> class (tags OpenSim 4 reads as that class)
FUNCTION_TYPES: dict[str, type[Function]] = {
    "Constant": Constant,
    "LinearFunction": LinearFunction,
    "SimmSpline": SimmSpline,
    "NaturalCubicSpline": NaturalCubicSpline,
    "natCubicSpline": NaturalCubicSpline,
    "PiecewiseLinearFunction": PiecewiseLinearFunction,
    "PolynomialFunction": PolynomialFunction,
    "MultiplierFunction": MultiplierFunction,
}


def _describe(element: ET.Element) -> str:
    name = element.get("name")
    text = f"<{element.tag} name={name!r}>" if name else f"<{element.tag}>"
    line = getattr(element, "sourceline", None)  # lxml, or a parser that records lines
    return f"{text} (line {line})" if line else text


def _line(element: ET.Element) -> int | None:
    line = getattr(element, "sourceline", None)
    return line if isinstance(line, int) else None


def _is_function_element(element: ET.Element) -> bool:
    tag = element.tag
    if not isinstance(tag, str):  # comments / processing instructions
        return False
    return tag in _KNOWN_FUNCTION_TAGS or tag.endswith(("Function", "Spline"))


def _numbers(element: ET.Element, child: str) -> list[float] | None:
    """Whitespace-separated numbers of <child>, None if the child is absent."""
    node = element.find(child)
    if node is None:
        return None
    text = (node.text or "").strip()
    try:
        values = [float(w) for w in text.split()]
    except ValueError as exc:
        raise DataError(f"<{child}> must hold numbers, got {text!r}", line=_line(node)) from exc
    if not all(math.isfinite(v) for v in values):
        raise DataError(f"<{child}> must hold finite numbers, got {text!r}", line=_line(node))
    return values


def read_function(element: ET.Element, *, source: str | None = None) -> Function:
    """The Function an OpenSim function element describes (``<SimmSpline>``, ``<Constant>``...).

    Missing properties take OpenSim's defaults (``Constant`` 0, ``LinearFunction`` 1 0,
    ``PolynomialFunction`` 1, ``MultiplierFunction`` scale 1). ``source`` (the file) prefixes
    error messages. Unsupported types raise :class:`ModelError`, malformed ones
    :class:`DataError`.
    """
    tag = element.tag
    cls = FUNCTION_TYPES.get(tag) if isinstance(tag, str) else None
    if cls is None:
        supported = ", ".join(sorted(set(FUNCTION_TYPES) - {"natCubicSpline"}))
        where = f"{source}: " if source else ""
        raise ModelError(
            f"{where}unsupported OpenSim function {_describe(element)}: gaitflow evaluates only "
            f"functions it reproduces exactly as OpenSim does ({supported})"
        )
    try:
        if cls is Constant:
            value = _numbers(element, "value")
            if value is not None and len(value) != 1:
                raise DataError(f"<value> must hold one number, got {len(value)}")
            return Constant(value[0] if value else 0.0)
        if cls is LinearFunction:
            coefficients = _numbers(element, "coefficients")
            if coefficients is None:
                coefficients = [1.0, 0.0]
            if len(coefficients) != 2:
                raise DataError(
                    f"<coefficients> must hold 2 numbers (slope intercept), got {len(coefficients)}"
                )
            return LinearFunction(*coefficients)
        if cls is PolynomialFunction:
            coefficients = _numbers(element, "coefficients")
            return PolynomialFunction([1.0] if coefficients is None else coefficients)
        if cls is MultiplierFunction:
            scale = _numbers(element, "scale")
            if scale is not None and len(scale) != 1:
                raise DataError(f"<scale> must hold one number, got {len(scale)}")
            # OpenSim reads the inner function only from the <function> wrapper, in 3.x and
            # 4.x files alike; a bare <SimmSpline name="function"> child is ignored by it.
            wrapper = element.find("function")
            inner_elements = [] if wrapper is None else [e for e in wrapper if isinstance(e.tag, str)]
            if len(inner_elements) != 1:
                bare = [c for c in element if _is_function_element(c)]
                hint = (
                    f" (OpenSim ignores {_describe(bare[0])} outside a <function> wrapper)"
                    if bare and not inner_elements
                    else ""
                )
                raise DataError(
                    f"needs exactly one inner function in <function>, found "
                    f"{len(inner_elements)}{hint}"
                )
            inner = read_function(inner_elements[0], source=source)
            return MultiplierFunction(inner, scale[0] if scale else 1.0)
        # SimmSpline, NaturalCubicSpline, PiecewiseLinearFunction
        x = _numbers(element, "x") or []
        y = _numbers(element, "y") or []
        return cls(x, y)  # type: ignore[call-arg]
    except DataError as exc:  # name the element (and the file, line) once, outermost first
        raise DataError(
            f"{_describe(element)}: {exc.reason}", path=source, line=exc.line or _line(element)
        ) from exc


def _property_function(
    parent: ET.Element, name: str, source: str | None
) -> ET.Element | None:
    """Element of the function in property ``name``: 4.x ``<F name=..>``, 3.x ``<name><F/>``."""
    found: list[ET.Element] = []
    for child in parent:
        if child.tag == name:
            elements = [e for e in child if isinstance(e.tag, str)]
            if len(elements) > 1:
                raise DataError(
                    f"<{parent.tag}>/<{name}> holds {len(elements)} elements, expected one function",
                    path=source,
                    line=_line(child),
                )
            found.extend(elements)
        elif _is_function_element(child) and child.get("name") == name:
            found.append(child)
    if not found:
        return None
    if len(found) > 1:
        raise DataError(
            f"<{parent.tag}> holds {len(found)} functions named {name!r}",
            path=source,
            line=_line(parent),
        )
    return found[0]


def find_function(
    parent: ET.Element, *, name: str | None = None, source: str | None = None
) -> Function | None:
    """The Function held by ``parent``, or None if it holds none.

    ``parent`` is the element that holds the function, in any of OpenSim's layouts: a
    wrapper (``<function>``, ``<x_location>``, ``<coupled_coordinates_function>``) whose
    child is the function; or the owner (``<TransformAxis>``, ``<CoordinateCouplerConstraint>``)
    holding it as ``<SimmSpline name="function">`` (OpenSim 4 TransformAxis) or wrapped,
    ``<function><SimmSpline>..`` (OpenSim 3; coupler functions in every version). For an
    owner with several functions (``<MovingPathPoint>``), pass the property ``name``
    (``"x_location"``); several candidates without ``name`` are a DataError. A wrapper
    holding an unknown element is read as a function (so it is a ModelError naming it).
    """
    if name is not None:
        element = _property_function(parent, name, source)
        return None if element is None else read_function(element, source=source)
    children = [c for c in parent if isinstance(c.tag, str)]
    direct = [c for c in children if _is_function_element(c)]
    if not direct and parent.tag in _FUNCTION_PROPERTIES and len(children) == 1:
        direct = children  # a wrapper: its one child is the function, whatever its type
    if len(direct) == 1:
        return read_function(direct[0], source=source)
    if len(direct) > 1:
        names = [c.get("name") or c.tag for c in direct]
        raise DataError(
            f"<{parent.tag}> holds several functions {names}: pass name= to choose one",
            path=source,
            line=_line(parent),
        )
    wrappers = [
        c for c in children if any(isinstance(e.tag, str) for e in c)
        and (c.tag in _FUNCTION_PROPERTIES or any(_is_function_element(e) for e in c))
    ]
    if len(wrappers) > 1:
        raise DataError(
            f"<{parent.tag}> holds several functions {[w.tag for w in wrappers]}: "
            "pass name= to choose one",
            path=source,
            line=_line(parent),
        )
    if wrappers:
        return find_function(parent, name=wrappers[0].tag, source=source)
    return None


# ---------------------------------------------------------------------------------------------
# JSON
# ---------------------------------------------------------------------------------------------


def to_dict(function: Function) -> dict[str, Any]:
    """JSON-serialisable description of ``function`` (see :func:`from_dict`)."""
    return function.to_dict()


def from_dict(data: Mapping[str, Any]) -> Function:
    """The Function described by ``to_dict`` output (e.g. read back from a JSON sidecar)."""
    if not isinstance(data, Mapping) or "type" not in data:
        raise DataError(f"a function description is a mapping with a 'type', got {data!r}")
    kind = data["type"]
    cls = FUNCTION_TYPES.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ModelError(
            f"unsupported function type {kind!r} (supported: "
            f"{', '.join(sorted(set(FUNCTION_TYPES) - {'natCubicSpline'}))})"
        )
    fields = {
        Constant: ("value",),
        LinearFunction: ("slope", "intercept"),
        PolynomialFunction: ("coefficients",),
        MultiplierFunction: ("function", "scale"),
    }.get(cls, ("x", "y"))
    missing = [f for f in fields if f not in data]
    extra = sorted(set(data) - set(fields) - {"type"})
    if missing or extra:
        raise DataError(
            f"{kind} description: missing keys {missing}, unexpected keys {extra}", key=kind
        )
    if cls is MultiplierFunction:
        return MultiplierFunction(from_dict(data["function"]), data["scale"])
    return cls(*(data[f] for f in fields))  # type: ignore[call-arg]
