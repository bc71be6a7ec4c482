"""gaitflow.model.functions held against OpenSim 4.6 (test-only reference) and CasADi AD.

Every supported function element of every shipped .osim, and synthetic ones covering each type
and spline size (2, 3, 4, 5 and more points: SimmSpline's end conditions change below 4), is
evaluated at about 50 abscissae inside and outside its knot range (knots, midpoints, the end
knots, 1e-13 inside them, 1e-9 and far outside) and compared with OpenSim's ``calcValue`` and
``calcDerivative`` (orders 1 and 2): the OpenSim objects are deserialised from the same XML, and
the TransformAxis / MovingPathPoint / CoordinateCouplerConstraint functions are also reached in
the models OpenSim loads. Tolerance everywhere: |ours - reference| <= 1e-12 * max(1, |reference|)
(1e-12 absolute below magnitude 1, relative above); in practice the numpy path is bit-identical.

OpenSim runs in a child interpreter (``function_values`` of tests/opensim_ref.py, through the
``opensim_ref`` fixture):
its wheel bundles a libcasadi with the same soname as the casadi wheel, so the two cannot share
a process. This module therefore never imports opensim, and imports casadi only inside tests.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gaitflow.errors import DataError, ModelError
from gaitflow.model.functions import (
    FUNCTION_TYPES,
    ROUNDOFF_ERROR,
    Constant,
    Function,
    LinearFunction,
    MultiplierFunction,
    NaturalCubicSpline,
    PiecewiseLinearFunction,
    PolynomialFunction,
    SimmSpline,
    find_function,
    from_dict,
    read_function,
    to_dict,
)

ROOT = Path(__file__).resolve().parents[3]
DATA = ROOT / "data"
ALL_OSIM = sorted(DATA.rglob("*.osim"))
TOL = 1e-12


def _close(ours: Any, reference: Any, tol: float = TOL) -> bool:
    ours = np.asarray(ours, dtype=float)
    reference = np.asarray(reference, dtype=float)
    return bool(np.all(np.abs(ours - reference) <= tol * np.maximum(1.0, np.abs(reference))))


def _worst(ours: Any, reference: Any) -> float:
    ours = np.asarray(ours, dtype=float)
    reference = np.asarray(reference, dtype=float)
    return float(np.max(np.abs(ours - reference) / np.maximum(1.0, np.abs(reference))))


# ---------------------------------------------------------------------------------------------
# cases: function elements, their holders, sample abscissae
# ---------------------------------------------------------------------------------------------


def _knots(f: Function) -> np.ndarray | None:
    while isinstance(f, MultiplierFunction):
        f = f.function
    return getattr(f, "x", None)


def _samples(f: Function) -> np.ndarray:
    """~50 abscissae: inside (knots, midpoints, grid, 1e-13 inside the ends) and outside."""
    knots = _knots(f)
    if knots is None:
        return np.linspace(-4.0, 4.0, 50)
    a, b = float(knots[0]), float(knots[-1])
    w = b - a
    points = [
        np.linspace(a, b, 21),
        knots,
        (knots[1:] + knots[:-1]) / 2,
        [a + 1e-13, b - 1e-13],  # OpenSim's "on the end knot" band (ROUNDOFF_ERROR = 2e-13)
        [a - 1e-9, b + 1e-9, a - 0.3 * w, b + 0.3 * w, a - w, b + w, a - 10.0, b + 10.0],
    ]
    return np.unique(np.concatenate([np.asarray(p, dtype=float) for p in points]))


def _in_end_band(f: Function, xs: np.ndarray) -> np.ndarray:
    """Abscissae strictly within ROUNDOFF_ERROR of an end knot (where CasADi may differ)."""
    knots = _knots(f)
    if knots is None:
        return np.zeros(xs.shape, dtype=bool)
    out = np.zeros(xs.shape, dtype=bool)
    for end in (knots[0], knots[-1]):
        gap = np.abs(xs - end)
        out |= (gap > 0) & (gap <= ROUNDOFF_ERROR)
    return out


def _version(path: Path) -> str:
    return ET.parse(path).getroot().get("Version", "40000")


def _elements(path: Path) -> list[ET.Element]:
    """Every supported function element of a model (nested ones too), in document order."""
    return [e for e in ET.parse(path).getroot().iter() if e.tag in FUNCTION_TYPES]


def _holders(path: Path) -> dict[str, tuple[Function, str]]:
    """key -> (gaitflow function, OpenSim owner kind) for every function holder in the model."""
    root = ET.parse(path).getroot()
    out: dict[str, tuple[Function, str]] = {}
    for joint in root.iter("CustomJoint"):
        for axis in joint.findall("SpatialTransform/TransformAxis"):
            f = find_function(axis, source=str(path))
            assert f is not None
            out[f"{joint.get('name')}/{axis.get('name')}"] = (f, "axis")
    for point in root.iter("MovingPathPoint"):
        for prop in ("x_location", "y_location", "z_location"):
            f = find_function(point, name=prop, source=str(path))
            assert f is not None
            key = f"{point.get('name')}/{prop}"
            assert key not in out
            out[key] = (f, "point")
    for constraint in root.iter("CoordinateCouplerConstraint"):
        f = find_function(constraint, source=str(path))
        assert f is not None
        out[str(constraint.get("name"))] = (f, "coupler")
    return out


def _synthetic_xml() -> list[tuple[str, str]]:
    """(version, xml) of hand-made functions covering every type and layout."""
    rng = np.random.default_rng(20240613)
    cases: list[tuple[str, str]] = []

    def numbers(values: Any) -> str:
        return " ".join(repr(float(v)) for v in values)

    for n in (2, 3, 4, 5, 6, 9, 17):
        x = np.sort(rng.uniform(-2.0, 2.0, n))
        x = x[0] + np.cumsum(np.r_[0.0, np.maximum(np.diff(x), 0.05)])  # avoid very close knots
        y = rng.normal(0.0, 0.05, n)
        for tag in ("SimmSpline", "NaturalCubicSpline", "PiecewiseLinearFunction"):
            cases.append(("40000", f"<{tag} name='s{n}'><x>{numbers(x)}</x><y>{numbers(y)}</y></{tag}>"))
    for coefficients in ([0.7], [2.0, -1.0], [1.0, 2.0, 3.0], [0.0108, -0.0252, -0.0328, 0.0791, -1.5e-8]):
        cases.append(("40500", f"<PolynomialFunction><coefficients>{numbers(coefficients)}</coefficients>"
                               "</PolynomialFunction>"))
    cases.append(("40000", "<LinearFunction><coefficients>-0.5 0.25</coefficients></LinearFunction>"))
    cases.append(("40000", "<LinearFunction/>"))  # OpenSim default: slope 1, intercept 0
    cases.append(("40000", "<Constant><value>-0.125</value></Constant>"))
    spline = "<x>-1 -0.2 0.3 1.4</x><y>0.01 0.02 -0.01 0.03</y>"
    cases.append(("30000", f"<MultiplierFunction><function><MultiplierFunction><function><SimmSpline>{spline}"
                           "</SimmSpline></function><scale>1.5</scale></MultiplierFunction></function>"
                           "<scale>0.9</scale></MultiplierFunction>"))  # 3.x layout, nested
    cases.append(("40000", f"<MultiplierFunction name='m'><function><SimmSpline name='function'>{spline}"
                           "</SimmSpline></function><scale>-2.5</scale></MultiplierFunction>"))  # 4.x layout
    cases.append(("40000", "<MultiplierFunction><function><PolynomialFunction name='function'><coefficients>"
                           "1 2 3</coefficients></PolynomialFunction></function></MultiplierFunction>"))  # scale 1
    return cases


class Reference:
    """Our functions, their samples and OpenSim's values for them."""

    def __init__(self, opensim_ref: Any, workdir: Path) -> None:
        self.shipped: dict[str, list[tuple[ET.Element, Function, np.ndarray]]] = {}
        self.holders: dict[str, dict[str, tuple[Function, np.ndarray]]] = {}
        self.synthetic: list[tuple[str, Function, np.ndarray]] = []
        sets, models = [], []
        for path in ALL_OSIM:
            key = str(path.relative_to(DATA))
            rows = []
            for element in _elements(path):
                f = read_function(element, source=str(path))
                rows.append((element, f, _samples(f)))
            self.shipped[key] = rows
            sets.append({"version": _version(path), "orders": [0, 1, 2],
                         "xml": [ET.tostring(e, encoding="unicode") for e, _, _ in rows],
                         "xs": [xs.tolist() for _, _, xs in rows]})
            holders = {k: (f, _samples(f)) for k, (f, _) in _holders(path).items()}
            self.holders[key] = holders
            models.append({"key": key, "path": str(path), "xs": {k: xs.tolist() for k, (_, xs) in holders.items()}})
        by_version: dict[str, list[int]] = {}
        for i, (version, xml) in enumerate(_synthetic_xml()):
            f = read_function(ET.fromstring(xml))
            self.synthetic.append((xml, f, _samples(f)))
            by_version.setdefault(version, []).append(i)
        self.synthetic_sets = []
        for version, indices in sorted(by_version.items()):
            self.synthetic_sets.append(indices)
            sets.append({"version": version, "orders": [0, 1, 2, 3],
                         "xml": [self.synthetic[i][0] for i in indices],
                         "xs": [self.synthetic[i][2].tolist() for i in indices]})
        result = opensim_ref("function_values", sets=sets, models=models, workdir=str(workdir))
        self.shipped_values = dict(zip(self.shipped, result["sets"][: len(ALL_OSIM)]))
        self.synthetic_values: list[dict] = [{}] * len(self.synthetic)
        for indices, values in zip(self.synthetic_sets, result["sets"][len(ALL_OSIM):]):
            for i, v in zip(indices, values):
                self.synthetic_values[i] = v
        self.models = result["models"]


@pytest.fixture(scope="module")
def reference(opensim_ref: Any, tmp_path_factory: pytest.TempPathFactory) -> Reference:
    return Reference(opensim_ref, tmp_path_factory.mktemp("opensim_functions"))


def _expected_class(f: Function) -> str:
    return "SimmSpline" if isinstance(f, SimmSpline) else f.type_name  # NaturalCubicSpline alias


def _check_against(f: Function, xs: np.ndarray, ref: dict, label: str, orders=(0, 1, 2)) -> None:
    assert ref["class"] == _expected_class(f), label
    for order in orders:
        ours = f.derivative(xs, order)
        assert _close(ours, ref[str(order)]), (label, order, _worst(ours, ref[str(order)]))


# ---------------------------------------------------------------------------------------------
# against OpenSim
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("model", [str(p.relative_to(DATA)) for p in ALL_OSIM])
def test_every_shipped_function_matches_opensim(reference: Reference, model: str) -> None:
    rows = reference.shipped[model]
    values = reference.shipped_values[model]
    assert rows and len(rows) == len(values)
    for (element, f, xs), ref in zip(rows, values):
        _check_against(f, xs, ref, f"{model}: <{element.tag} name={element.get('name')!r}>")


@pytest.mark.parametrize("model", [str(p.relative_to(DATA)) for p in ALL_OSIM])
def test_functions_reached_in_loaded_models_match_opensim(reference: Reference, model: str) -> None:
    """TransformAxis, MovingPathPoint and coupler functions as the loaded OpenSim model holds them."""
    holders = reference.holders[model]
    got = reference.models[model]
    assert sorted(holders) == got["keys"]  # the same holders, found the same way
    for key, (f, xs) in holders.items():
        _check_against(f, xs, got["values"][key], f"{model}: {key}")


def test_synthetic_functions_match_opensim(reference: Reference) -> None:
    """Every type, spline sizes 2..17, both XML layouts of MultiplierFunction, third derivatives."""
    seen = set()
    for (xml, f, xs), ref in zip(reference.synthetic, reference.synthetic_values):
        seen.add(f.type_name)
        _check_against(f, xs, ref, xml)
        if getattr(f, "max_order", None) == 2:  # splines, and multipliers of them
            assert "order must be 1 or 2" in ref["3"]  # OpenSim refuses; so do we
            with pytest.raises(ValueError, match="order 2"):
                f.derivative(xs, 3)
        else:
            assert _close(f.derivative(xs, 3), ref["3"]), xml
    assert seen == {t.type_name for t in FUNCTION_TYPES.values()}


def test_polynomial_coefficients_run_from_highest_power(reference: Reference) -> None:
    f = read_function(ET.fromstring("<PolynomialFunction><coefficients>1 2 3</coefficients></PolynomialFunction>"))
    assert f(2.0) == 11.0 and f.derivative(2.0) == 6.0 and f.derivative(2.0, 2) == 2.0
    index = next(i for i, (xml, _, _) in enumerate(reference.synthetic) if "1.0 2.0 3.0" in xml)
    xs = reference.synthetic[index][2]
    assert _close(reference.synthetic_values[index]["0"], xs**2 + 2 * xs + 3)


def test_no_opensim_log_in_data(reference: Reference) -> None:
    assert not list(DATA.rglob("opensim.log"))


# ---------------------------------------------------------------------------------------------
# the SimmSpline construction and extrapolation rule, stated by hand
# ---------------------------------------------------------------------------------------------


def test_simm_spline_rules() -> None:
    x, y = [0.0, 1.0, 2.5, 3.0, 4.0], [0.0, 1.0, 0.5, 2.0, 1.0]
    f = SimmSpline(x, y)
    b, c, d = f.coefficients
    assert _close(f(np.array(x)), y)  # interpolates
    # outside: the tangent line at the end knot, zero curvature
    assert f(-2.0) == y[0] - 2.0 * b[0] and f.derivative(-2.0) == b[0] and f.derivative(-2.0, 2) == 0.0
    assert f(6.0) == y[-1] + 2.0 * b[-1] and f.derivative(6.0) == b[-1] and f.derivative(6.0, 2) == 0.0
    # inside: C2 at the interior knots, and the end conditions match the third derivative (6 d)
    # of the end segments to that of the cubic through the first/last four points
    for knot in x[1:-1]:
        for order in (0, 1, 2):
            assert abs(f.derivative(knot - 1e-9, order) - f.derivative(knot + 1e-9, order)) < 1e-7
    for xs, ys, seg in ((x[:4], y[:4], 0), (x[-4:], y[-4:], len(x) - 2)):
        cubic = np.polyfit(xs, ys, 3)[0]
        assert abs(d[seg] - cubic) < 1e-12
    # three points: zero third derivative at both ends, i.e. the interpolating parabola;
    # two points: the straight line
    three = SimmSpline([0.0, 1.0, 3.0], [0.0, 1.0, 0.0])
    assert np.all(np.abs(three.coefficients[2]) < 1e-15)  # d = 0
    grid = np.linspace(0.0, 3.0, 7)
    assert _close(three(grid), np.polyval(np.polyfit([0.0, 1.0, 3.0], [0.0, 1.0, 0.0], 2), grid))
    assert SimmSpline([0.0, 1.0], [1.0, 3.0]).affine == (2.0, 1.0)


def test_end_knot_band_and_symbolic_consistency() -> None:
    ca = pytest.importorskip("casadi")
    f = SimmSpline([0.0, 0.5, 1.2, 2.0], [0.1, 0.3, 0.2, 0.6])
    b, c, _ = f.coefficients
    inside = 1e-13  # within OpenSim's ROUNDOFF_ERROR of x[0]: OpenSim returns the knot values
    assert f(inside) == 0.1 and f.derivative(inside) == b[0] and f.derivative(inside, 2) == 2 * c[0]
    x = ca.SX.sym("x")
    g = ca.Function("g", [x], [f(x), ca.jacobian(f(x), x)])
    value, slope = (float(v) for v in g(inside))
    assert abs(value - 0.1) <= ROUNDOFF_ERROR * abs(b[0]) and abs(slope - b[0]) < 1e-12
    value, slope = (float(v) for v in g(0.0))  # on the knot itself: exact, derivative b[0]
    assert value == 0.1 and slope == b[0]


# ---------------------------------------------------------------------------------------------
# CasADi
# ---------------------------------------------------------------------------------------------


def _unique_functions(reference: Reference) -> list[tuple[Function, np.ndarray, dict | None]]:
    seen: dict[str, tuple[Function, np.ndarray, dict | None]] = {}
    for model, rows in reference.shipped.items():
        for (_, f, xs), ref in zip(rows, reference.shipped_values[model]):
            seen.setdefault(json.dumps(f.to_dict()), (f, xs, ref))
    for (_, f, xs), ref in zip(reference.synthetic, reference.synthetic_values):
        seen.setdefault(json.dumps(f.to_dict()), (f, xs, ref))
    return list(seen.values())


def test_casadi_matches_numpy_and_opensim(reference: Reference) -> None:
    """SX value and explicit derivatives equal numpy; AD jacobian/hessian equal derivative()
    and OpenSim's calcDerivative (same 1e-12 tolerance; points within 2e-13 of an end knot,
    where OpenSim returns the knot values, excluded: see test_end_knot_band...)."""
    ca = pytest.importorskip("casadi")
    x = ca.SX.sym("x")
    cases = _unique_functions(reference)
    assert len(cases) > 50
    for f, xs, ref in cases:
        value = f(x)
        first, second = f.derivative(x, 1), f.derivative(x, 2)
        jac = ca.jacobian(value, x)
        hess = ca.hessian(value, x)[0]
        fun = ca.Function("f", [x], [value, first, second, jac, hess, ca.jacobian(first, x)])
        keep = ~_in_end_band(f, xs)
        row = ca.DM(xs[keep]).T
        out = [np.array(v).ravel() for v in fun(row)]
        numeric = [f(xs[keep]), f.derivative(xs[keep], 1), f.derivative(xs[keep], 2)]
        label = repr(f)[:120]
        for got, want in zip(out[:3], numeric):
            assert _close(got, want), (label, _worst(got, want))
        for got, want in ((out[3], numeric[1]), (out[4], numeric[2]), (out[5], numeric[2])):
            assert _close(got, want), (label, _worst(got, want))
        if ref is not None:
            for got, order in ((out[3], "1"), (out[4], "2")):
                assert _close(got, np.asarray(ref[order])[keep]), (label, order)


def test_casadi_kinds_and_shapes() -> None:
    ca = pytest.importorskip("casadi")
    f = MultiplierFunction(SimmSpline([0.0, 1.0, 2.0, 3.5], [0.0, 0.2, -0.1, 0.4]), 2.0)
    xs = np.array([-1.0, 0.3, 1.0, 2.7, 5.0])
    mx = ca.MX.sym("q", 5)
    fun = ca.Function("f", [mx], [f(mx), f.derivative(mx, 1), ca.jacobian(f(mx), mx)])
    value, slope, jac = fun(xs)
    assert _close(np.array(value).ravel(), f(xs)) and _close(np.array(slope).ravel(), f.derivative(xs))
    assert _close(np.diag(np.array(jac)), f.derivative(xs))
    dm = f(ca.DM(xs))
    assert isinstance(dm, ca.DM) and _close(np.array(dm).ravel(), f(xs))
    sx = ca.SX.sym("q", 2, 3)
    assert f(sx).shape == (2, 3) and Constant(1.5)(sx).shape == (2, 3)
    assert float(ca.Function("c", [sx], [Constant(1.5)(sx)])(np.zeros((2, 3)))[1, 2]) == 1.5


# ---------------------------------------------------------------------------------------------
# numpy kinds, properties, JSON, errors, XML layouts
# ---------------------------------------------------------------------------------------------


def test_numpy_kinds_and_shapes() -> None:
    f = SimmSpline([0.0, 1.0, 2.0], [0.0, 1.0, 0.0])
    assert isinstance(f(0.5), float) and isinstance(f(np.float64(0.5)), float) and isinstance(f(1), float)
    grid = np.linspace(-1.0, 3.0, 12).reshape(3, 4)
    assert f(grid).shape == (3, 4) and f.derivative(grid, 2).shape == (3, 4)
    assert np.array_equal(f(grid).ravel(), [f(v) for v in grid.ravel()])  # vectorised == scalar
    assert f(np.array(0.5)).shape == ()
    assert np.isnan(f(np.nan))
    with pytest.raises(ValueError):
        f.derivative(0.5, -1)
    with pytest.raises(TypeError):
        f.derivative(0.5, True)


def test_properties() -> None:
    assert LinearFunction(1.0, 0.0).is_identity and LinearFunction().is_identity
    assert not LinearFunction(-1.0, 0.0).is_identity and LinearFunction(-1.0, 0.0).affine == (-1.0, 0.0)
    assert MultiplierFunction(LinearFunction(), 1.0).is_identity
    assert not MultiplierFunction(LinearFunction(), 0.9).is_identity
    assert Constant(0.3).is_constant and Constant(0.3).constant_value == 0.3
    assert MultiplierFunction(Constant(0.0), 0.97).constant_value == 0.0
    assert SimmSpline([-2.0944, 0.1745], [0.0014, 0.0014]).constant_value == 0.0014
    assert SimmSpline([0.0, 1.0, 2.0], [0.5, 0.5, 0.5]).constant_value == 0.5
    assert SimmSpline([0.0, 1.0, 2.0], [0.5, 0.6, 0.5]).affine is None
    assert PolynomialFunction([0.0, 2.0, 1.0]).affine == (2.0, 1.0)
    assert PolynomialFunction([3.0, 0.0, 1.0]).affine is None
    assert not PiecewiseLinearFunction([0.0, 1.0, 2.0], [0.0, 1.0, 0.0]).is_constant
    assert SimmSpline([0.0, 1.0], [0.0, 1.0]).domain == (0.0, 1.0)


def test_dict_round_trip_is_exact() -> None:
    count = 0
    for path in ALL_OSIM:
        for element in _elements(path):
            f = read_function(element, source=str(path))
            back = from_dict(json.loads(json.dumps(to_dict(f))))
            assert back == f and type(back) is type(f)
            xs = _samples(f)
            for order in (0, 1, 2):
                assert np.array_equal(back.derivative(xs, order), f.derivative(xs, order))
            count += 1
    assert count > 400
    nested = MultiplierFunction(MultiplierFunction(NaturalCubicSpline([0, 1, 2], [1, 0, 1]), 2.0), 0.5)
    assert from_dict(json.loads(json.dumps(nested.to_dict()))) == nested


def test_unsupported_function_types_are_model_errors() -> None:
    gcv = ET.fromstring("<GCVSpline name='knee_tx'><degree>5</degree><x>0 1</x><y>0 1</y></GCVSpline>")
    with pytest.raises(ModelError, match=r"GCVSpline.*knee_tx"):
        read_function(gcv, source="model.osim")
    axis = ET.fromstring("<TransformAxis name='translation1'><coordinates>knee_angle_r</coordinates>"
                         "<function><StepFunction/></function></TransformAxis>")
    with pytest.raises(ModelError, match="StepFunction"):
        find_function(axis)
    wrapped = ET.fromstring("<MultiplierFunction><function><Sine/></function><scale>2</scale></MultiplierFunction>")
    with pytest.raises(ModelError, match="Sine"):
        read_function(wrapped)
    with pytest.raises(ModelError, match="GCVSpline"):
        from_dict({"type": "GCVSpline", "x": [0, 1], "y": [0, 1]})


@pytest.mark.parametrize(
    ("xml", "match"),
    [
        ("<SimmSpline name='s'><x>0 1 2</x><y>0 1</y></SimmSpline>", "3 values but y holds 2"),
        ("<SimmSpline name='s'><x>0 one 2</x><y>0 1 2</y></SimmSpline>", "must hold numbers"),
        ("<SimmSpline name='s'><x>0 2 1</x><y>0 1 2</y></SimmSpline>", "strictly increasing"),
        ("<SimmSpline name='s'><x>0</x><y>1</y></SimmSpline>", "at least 2 points"),
        ("<SimmSpline name='s'/>", "at least 2 points"),
        ("<PiecewiseLinearFunction><x>0 nan</x><y>0 1</y></PiecewiseLinearFunction>", "finite"),
        ("<LinearFunction><coefficients>1 2 3</coefficients></LinearFunction>", "2 numbers"),
        ("<MultiplierFunction><scale>2</scale></MultiplierFunction>", "exactly one inner function"),
        ("<MultiplierFunction><SimmSpline name='function'><x>0 1</x><y>0 1</y></SimmSpline></MultiplierFunction>",
         "OpenSim ignores <SimmSpline name='function'> outside a <function> wrapper"),
        ("<MultiplierFunction><function><SimmSpline><x>0 1</x><y>0</y></SimmSpline></function></MultiplierFunction>",
         r"<MultiplierFunction>: <SimmSpline>: SimmSpline: x holds 2"),
    ],
)
def test_malformed_functions_are_data_errors(xml: str, match: str) -> None:
    with pytest.raises(DataError, match=match) as info:
        read_function(ET.fromstring(xml), source="models/knee.osim")
    assert str(info.value).startswith("models/knee.osim: ")


def test_from_dict_rejects_bad_descriptions() -> None:
    with pytest.raises(DataError):
        from_dict({"type": "SimmSpline", "x": [0, 1]})
    with pytest.raises(DataError):
        from_dict({"type": "Constant", "value": 1.0, "extra": 2})
    with pytest.raises(DataError):
        from_dict(["SimmSpline"])  # type: ignore[arg-type]


def test_find_function_layouts() -> None:
    spline = "<x>0 1 2</x><y>0 1 0</y>"
    expected = SimmSpline([0, 1, 2], [0, 1, 0])
    layouts = [
        f"<TransformAxis name='t'><coordinates>q</coordinates><axis>1 0 0</axis>"
        f"<SimmSpline name='function'>{spline}</SimmSpline></TransformAxis>",  # 4.x
        f"<TransformAxis name='t'><coordinates>q</coordinates><function><SimmSpline name='f3'>{spline}"
        "</SimmSpline></function></TransformAxis>",  # 3.x
        f"<function><SimmSpline>{spline}</SimmSpline></function>",  # the wrapper itself
        f"<x_location><SimmSpline>{spline}</SimmSpline></x_location>",
        f"<CoordinateCouplerConstraint name='c'><coupled_coordinates_function><SimmSpline>{spline}"
        "</SimmSpline></coupled_coordinates_function></CoordinateCouplerConstraint>",
        f"<CoordinateCouplerConstraint name='c'><SimmSpline name='coupled_coordinates_function'>{spline}"
        "</SimmSpline></CoordinateCouplerConstraint>",
    ]
    for xml in layouts:
        assert find_function(ET.fromstring(xml)) == expected, xml
    point3 = ET.fromstring(f"<MovingPathPoint name='p'><x_location><SimmSpline>{spline}</SimmSpline></x_location>"
                           "<y_location><Constant><value>0.5</value></Constant></y_location></MovingPathPoint>")
    point4 = ET.fromstring(f"<MovingPathPoint name='p'><SimmSpline name='x_location'>{spline}</SimmSpline>"
                           "<Constant name='y_location'><value>0.5</value></Constant></MovingPathPoint>")
    for point in (point3, point4):
        assert find_function(point, name="x_location") == expected
        assert find_function(point, name="y_location") == Constant(0.5)
        assert find_function(point, name="z_location") is None
        with pytest.raises(DataError, match="name="):
            find_function(point)
    assert find_function(ET.fromstring("<TransformAxis><coordinates/><function/></TransformAxis>")) is None
    assert find_function(ET.fromstring("<TransformAxis><coordinates>q</coordinates></TransformAxis>")) is None
