"""Wrap objects of an OpenSim model and the wrapping of one path segment over them.

The surfaces are read from the ``<WrapObjectSet>`` of every body (OpenSim 3 and 4 layouts;
the ground's too) and keep OpenSim's names. Each wrap object lives in a frame fixed to its
body: ``rotation`` (3x3, body <- wrap, from ``xyz_body_rotation``, body-fixed X-Y-Z) and
``translation`` (m, in the body frame).

The wrapping of one straight segment reproduces OpenSim 4.6 step by step (checked against
the installed opensim package, including in a debugger), so that musculotendon lengths agree
with ``GeometryPath::getLength`` to round-off:

* :class:`WrapCylinder` (``WrapCylinder::wrapLine``): the axis is the wrap frame's z axis,
  the cylinder is centred on z = 0.

  - No wrap ("insideRadius") if an end point is within the radius of the *infinite* cylinder.
  - Penetration test: the closest approach between the segment and the axis *segment*
    z in [-length/2, length/2] is closer than the radius and lies strictly between the two
    end points.
  - ``quadrant`` "all": wrap (mandatory) iff the segment penetrates.
  - ``quadrant`` "+x", "-y", ... : if either end point is on the active side, the wrap is
    mandatory when the segment penetrates; otherwise it wraps only if the end points are on
    opposite sides and the segment's closest point is not on the active side. If *both* end
    points are on the inactive side it always wraps, round the active side (possibly the
    long way round).
  - Tangent points are found in the plane normal to the axis, then slid along the axis to
    the plane through both end points and the "apex" of the cylinder between them.
  - The wrap is dropped when both tangent points lie beyond the ends (|z| > length/2); one
    tangent point beyond an end still wraps (on the infinite cylinder).
  - The surface path is a helix of length ``sqrt((radius*angle)**2 + axial_distance**2)``.
  - Only when the muscle path has more than one PathWrap, the tangent points are moved
    along the axis until the straight parts meet the helix (sampled every 2 mm) within
    0.1 degree, up to 100 iterations, with OpenSim's 1.5 over-relaxation; the helix point
    used for the second tangent point is evaluated after the first one moved and moves
    with it, as in OpenSim.

* :class:`WrapSphere` (``WrapSphere::wrapLine``): great-circle wrap between the tangent
  points, quadrant rule as for the cylinder (OpenSim's own, including its negative surface
  length for far-side wraps).

:class:`WrapEllipsoid` and :class:`WrapTorus` are read (so models using them load) but their
wrapping is not implemented: :func:`wrap_line` raises :class:`ModelError` for them.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gaitflow.errors import ModelError
from gaitflow.io.files import parse_xml, xml_numbers, xml_text
from gaitflow.muscles.muscle_set import osim_defaults
from gaitflow.muscles.vec3 import add as _add
from gaitflow.muscles.vec3 import axpy as _axpy
from gaitflow.muscles.vec3 import cross as _cross
from gaitflow.muscles.vec3 import det3 as _det3
from gaitflow.muscles.vec3 import dist2 as _dist2
from gaitflow.muscles.vec3 import dot as _dot
from gaitflow.muscles.vec3 import mul as _mul
from gaitflow.muscles.vec3 import sub as _sub

__all__ = [
    "NO_WRAP",
    "INSIDE_RADIUS",
    "WRAPPED",
    "MANDATORY_WRAP",
    "WrapCylinder",
    "WrapSphere",
    "WrapEllipsoid",
    "WrapTorus",
    "WrapObject",
    "WrapResult",
    "read_wrap_objects",
    "wrap_line",
    "body_fixed_xyz",
]

# OpenSim's WrapObject::WrapAction codes.
NO_WRAP = 0
INSIDE_RADIUS = 1
WRAPPED = 2
MANDATORY_WRAP = 3

_QUADRANTS = {
    "-x": (0, -1), "-X": (0, -1),
    "x": (0, 1), "+x": (0, 1), "X": (0, 1), "+X": (0, 1),
    "-y": (1, -1), "-Y": (1, -1),
    "y": (1, 1), "+y": (1, 1), "Y": (1, 1), "+Y": (1, 1),
    "-z": (2, -1), "-Z": (2, -1),
    "z": (2, 1), "+z": (2, 1), "Z": (2, 1), "+Z": (2, 1),
    "all": (0, 0), "ALL": (0, 0), "All": (0, 0), "Unassigned": (0, 0),
}


# --------------------------------------------------------------------------- data classes
class _WrapBase:
    """Quadrant handling shared by the wrap objects (no fields of its own)."""

    name: str
    quadrant: str
    rotation: np.ndarray
    translation: np.ndarray

    @property
    def wrap_axis(self) -> int:
        return _QUADRANTS[self.quadrant][0]

    @property
    def wrap_sign(self) -> int:
        """0 = unconstrained, +1/-1 = only the +/- side of ``wrap_axis`` is used."""
        return _QUADRANTS[self.quadrant][1]

    def __post_init__(self) -> None:
        if self.quadrant not in _QUADRANTS:
            raise ModelError(
                f"{type(self).__name__} {self.name!r}: quadrant {self.quadrant!r} is not one of "
                "'all', '+x', '-x', '+y', '-y', '+z', '-z'"
            )
        if self.quadrant == "Unassigned":
            self.quadrant = "all"
        self.rotation = np.asarray(self.rotation, dtype=float).reshape(3, 3)
        self.translation = np.asarray(self.translation, dtype=float).reshape(3)


@dataclass
class WrapCylinder(_WrapBase):
    """Cylinder along the wrap frame's z axis, centred at its origin (m)."""

    name: str
    body: str
    rotation: np.ndarray  # (3, 3) body <- wrap
    translation: np.ndarray  # (3,) m, wrap origin in the body frame
    radius: float = 1.0
    length: float = 1.0
    quadrant: str = "all"
    active: bool = True


@dataclass
class WrapSphere(_WrapBase):
    """Sphere centred at the wrap frame's origin (m)."""

    name: str
    body: str
    rotation: np.ndarray
    translation: np.ndarray
    radius: float = 0.05
    quadrant: str = "all"
    active: bool = True


@dataclass
class WrapEllipsoid(_WrapBase):
    """Ellipsoid with semi-axes ``dimensions`` (m) along the wrap frame's axes (not wrapped yet)."""

    name: str
    body: str
    rotation: np.ndarray
    translation: np.ndarray
    dimensions: np.ndarray = field(default_factory=lambda: np.full(3, 0.05))
    quadrant: str = "all"
    active: bool = True


@dataclass
class WrapTorus(_WrapBase):
    """Torus in the wrap frame's xy plane (m; not wrapped yet)."""

    name: str
    body: str
    rotation: np.ndarray
    translation: np.ndarray
    inner_radius: float = 0.01
    outer_radius: float = 0.05
    quadrant: str = "all"
    active: bool = True


WrapObject = WrapCylinder | WrapSphere | WrapEllipsoid | WrapTorus


@dataclass
class WrapResult:
    """Wrapping of one segment, in the wrap object's *body* frame (m).

    ``code`` is one of NO_WRAP, INSIDE_RADIUS, WRAPPED, MANDATORY_WRAP. ``r1``/``r2`` are the
    tangent points (first/last contact), ``length`` the length of the path on the surface,
    ``surface`` points on the surface from r1 towards r2 (r1 first, r2 excluded).
    """

    code: int
    r1: tuple[float, float, float] | None = None
    r2: tuple[float, float, float] | None = None
    length: float = 0.0
    surface: list[tuple[float, float, float]] = field(default_factory=list)


# --------------------------------------------------------------------------- reading
def body_fixed_xyz(angles: np.ndarray | list[float]) -> np.ndarray:
    """Rotation matrix of body-fixed X-Y-Z angles (SimTK setRotationToBodyFixedXYZ)."""
    a, b, c = (float(v) for v in angles)
    ca, sa, cb, sb, cc, sc = math.cos(a), math.sin(a), math.cos(b), math.sin(b), math.cos(c), math.sin(c)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    ry = np.array([[cb, 0.0, sb], [0.0, 1.0, 0.0], [-sb, 0.0, cb]])
    rz = np.array([[cc, -sc, 0.0], [sc, cc, 0.0], [0.0, 0.0, 1.0]])
    return rx @ ry @ rz


def _floats(
    element: ET.Element, name: str, n: int, default: list[float], path: Path, owner: str
) -> list[float]:
    values = xml_numbers(element.find(name), n, f"{owner}: <{name}>", path)
    return list(default) if values is None else values


def _wrap_object(element: ET.Element, body: str, template: ET.Element | None, path: Path) -> WrapObject:
    kind, name = element.tag, element.get("name", "")
    owner = f"{kind} {name!r} on body {body!r}"

    def prop(tag: str) -> ET.Element:
        if element.find(tag) is None and template is not None and template.find(tag) is not None:
            return template
        return element

    def num(tag: str, default: float) -> float:
        return _floats(prop(tag), tag, 1, [default], path, owner)[0]

    def vec(tag: str, default: list[float]) -> np.ndarray:
        return np.array(_floats(prop(tag), tag, 3, default, path, owner))

    quadrant = xml_text(prop("quadrant").find("quadrant")) or "Unassigned"
    active = xml_text(prop("active").find("active")).lower() != "false"
    common = dict(
        name=name,
        body=body,
        rotation=body_fixed_xyz(vec("xyz_body_rotation", [0.0, 0.0, 0.0])),
        translation=vec("translation", [0.0, 0.0, 0.0]),
        quadrant=quadrant,
        active=active,
    )
    try:
        if kind == "WrapCylinder":
            obj: WrapObject = WrapCylinder(**common, radius=num("radius", 1.0), length=num("length", 1.0))
            if obj.radius < 0 or obj.length < 0:
                raise ModelError(f"{path}: {owner} has a negative radius or length")
        elif kind == "WrapSphere":
            obj = WrapSphere(**common, radius=num("radius", 0.05))
        elif kind == "WrapEllipsoid":
            obj = WrapEllipsoid(**common, dimensions=vec("dimensions", [0.05, 0.05, 0.05]))
        elif kind == "WrapTorus":
            obj = WrapTorus(
                **common, inner_radius=num("inner_radius", 0.01), outer_radius=num("outer_radius", 0.05)
            )
        else:
            raise ModelError(
                f"{path}: wrap object {name!r} on body {body!r} has type {kind}, which gaitflow "
                "does not know (WrapCylinder, WrapSphere, WrapEllipsoid, WrapTorus)"
            )
    except ModelError as exc:
        if str(exc).startswith(str(path)):
            raise
        raise ModelError(f"{path}: {exc}") from exc
    return obj


def wrap_object_elements(model: ET.Element) -> list[tuple[str, ET.Element]]:
    """(body name, wrap object element) for every body (3.x/4.x BodySet, 4.x Ground)."""
    owners = list(model.findall("BodySet/objects/Body")) + list(model.findall("Ground"))
    found = []
    for owner in owners:
        body = owner.get("name") or ("ground" if owner.tag == "Ground" else "")
        for element in owner.findall("WrapObjectSet/objects/*"):
            found.append((body, element))
    return found


def read_wrap_objects(osim_path: str | os.PathLike[str]) -> dict[str, WrapObject]:
    """Every wrap object of an .osim model by name (first one wins if a name repeats).

    Raises :class:`DataError` for an unreadable file or a malformed number and
    :class:`ModelError` for an unknown wrap object type or an invalid quadrant.
    """
    path = Path(osim_path)
    model = parse_xml(path, "Model", "an OpenSim model file")
    return _read_wrap_objects(model, path)


def _read_wrap_objects(model: ET.Element, path: Path) -> dict[str, WrapObject]:
    templates = osim_defaults(model)
    objects: dict[str, WrapObject] = {}
    for body, element in wrap_object_elements(model):
        obj = _wrap_object(element, body, templates.get(element.tag), path)
        objects.setdefault(obj.name, obj)
    return objects


# --------------------------------------------------------------------------- vector helpers
Vec = tuple  # (x, y, z) floats; plain tuples are much faster than numpy for 3-vectors


def _norm(a: Vec) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


_EPS = 2.220446049250313e-16  # SimTK::Eps


def _unit_or_zero(a: Vec) -> tuple[Vec, float]:
    """(a/|a|, |a|), or the zero vector if |a| < machine epsilon (WrapMath::NormalizeOrZero)."""
    mag = _norm(a)
    if mag >= _EPS:
        inv = 1.0 / mag
        return (a[0] * inv, a[1] * inv, a[2] * inv), mag
    return (0.0, 0.0, 0.0), mag


def _unit(a: Vec) -> Vec:
    """a/|a| (NaN for a zero vector, as SimTK::UnitVec3)."""
    mag = _norm(a)
    if mag == 0.0:
        return (math.nan, math.nan, math.nan)
    return (a[0] / mag, a[1] / mag, a[2] / mag)


def _acos(x: float) -> float:
    """acos with C semantics: NaN outside [-1, 1] (round-off) instead of an exception."""
    if x != x or x > 1.0 or x < -1.0:
        return math.nan
    return math.acos(x)


def _sign(x: float) -> int:
    """OpenSim's DSIGN: +1 for x >= 0, else -1."""
    return 1 if x >= 0.0 else -1


def _closest_point_on_line(pt: Vec, line_pt: Vec, line: Vec) -> tuple[Vec, float]:
    """WrapMath::GetClosestPointOnLineToPoint: closest point and parameter t along ``line``."""
    v1, mag = _unit_or_zero(_sub(pt, line_pt))
    v2, mag2 = _unit_or_zero(line)
    t = _dot(v1, v2) * mag
    closest = _axpy(line_pt, t, v2)
    return closest, (t / mag2 if mag2 != 0.0 else math.nan)


def _dist2_point_to_line(point: Vec, line_pt: Vec, line_dir: Vec) -> float:
    d = _sub(line_pt, point)
    n = _unit(line_dir)
    return _dist2(d, _mul(_dot(d, n), n))


_NAN3 = (math.nan, math.nan, math.nan)


def _intersect_lines(p1: Vec, p2: Vec, p3: Vec, p4: Vec) -> tuple[Vec, float, Vec, float]:
    """WrapMath::IntersectLines: closest points of lines p1p2 and p3p4 and their parameters."""
    vec1, mag1 = _unit_or_zero(_sub(p2, p1))
    vec2, mag2 = _unit_or_zero(_sub(p4, p3))
    cross = _cross(vec1, vec2)
    denom = _dot(cross, cross)
    if abs(denom) <= 2e-13:  # EQUAL_WITHIN_ERROR(denom, 0): parallel
        return _NAN3, math.nan, _NAN3, math.nan
    row0 = _sub(p3, p1)
    t = _det3(row0, vec1, cross) / denom
    p_int2 = _axpy(p3, t, vec2)
    s = _det3(row0, vec2, cross) / denom
    p_int1 = _axpy(p1, s, vec1)
    s = s / mag1 if mag1 != 0.0 else math.nan
    t = t / mag2 if mag2 != 0.0 else math.nan
    return p_int1, s, p_int2, t


_LINE_EPSILON = 1e-5


def _intersect_segment_plane(pt1: Vec, pt2: Vec, normal: Vec, d: float) -> Vec | None:
    """WrapMath::IntersectLineSegPlane: intersection of segment pt1-pt2 with n.x + d = 0."""
    vec = _sub(pt2, pt1)
    dotprod = _dot(vec, normal)
    if not abs(dotprod) >= _LINE_EPSILON:  # also rejects NaN
        return None
    t = (-d - normal[0] * pt1[0] - normal[1] * pt1[1] - normal[2] * pt1[2]) / dotprod
    if t < -_LINE_EPSILON or t > 1.0 + _LINE_EPSILON:
        return None
    return _axpy(pt1, t, vec)


def _rotate(axis: Vec, angle: float, v: Vec) -> Vec:
    """v rotated by ``angle`` about ``axis`` (normalised; SimTK setRotationFromAngleAboutNonUnitVector)."""
    mag = _norm(axis)
    if mag == 0.0:
        return _NAN3
    k = (axis[0] / mag, axis[1] / mag, axis[2] / mag)
    c, s = math.cos(angle), math.sin(angle)
    kxv = _cross(k, v)
    kdv = _dot(k, v)
    return (
        v[0] * c + kxv[0] * s + k[0] * kdv * (1.0 - c),
        v[1] * c + kxv[1] * s + k[1] * kdv * (1.0 - c),
        v[2] * c + kxv[2] * s + k[2] * kdv * (1.0 - c),
    )


# --------------------------------------------------------------------------- cylinder
_P0 = (0.0, 0.0, -1.0)
_DN = (0.0, 0.0, 1.0)
_TANGENCY_THRESHOLD = 0.1 * math.pi / 180.0
_MAX_ITERATIONS = 100
_SEGMENT = 0.002  # m, OpenSim's surface sampling step


def _cylinder_tangent_candidates(point: Vec, axis_point: Vec, radius: float) -> tuple[Vec, Vec, float]:
    """The two tangent points from ``point`` in the plane normal to the axis, and |point-axis|."""
    vv, dist_axis = _unit_or_zero(_sub(point, axis_point))
    sin_theta = radius / dist_axis
    dist = radius * sin_theta
    pp = _axpy(axis_point, dist, vv)
    dist = math.sqrt(radius * radius - dist * dist)
    uu = _cross(_DN, vv)
    return _axpy(pp, dist, uu), _axpy(pp, -dist, uu), dist_axis


def _cylinder_wrap(
    cyl: WrapCylinder, p1: Vec, p2: Vec, single_wrap: bool, want_surface: bool
) -> WrapResult:
    """WrapCylinder::wrapLine in the wrap frame (see the module docstring)."""
    radius = cyl.radius
    r_squared = radius * radius
    wrap_axis, wrap_sign = cyl.wrap_axis, cyl.wrap_sign
    constrained = wrap_sign != 0
    far_side_wrap = False
    long_wrap = False
    return_code = WRAPPED

    if _dist2_point_to_line(p1, _P0, _DN) < r_squared or _dist2_point_to_line(p2, _P0, _DN) < r_squared:
        return WrapResult(INSIDE_RADIUS)

    half = 0.5 * cyl.length
    near12, t12, near00, _ = _intersect_lines(p1, p2, (0.0, 0.0, -half), (0.0, 0.0, half))
    penetrates = _dist2(near12, near00) < r_squared and t12 > 0.0 and t12 < 1.0

    if not constrained:
        if penetrates:
            return_code = MANDATORY_WRAP
        else:
            return WrapResult(NO_WRAP)

    p11, _ = _closest_point_on_line(p1, _P0, _DN)
    p22, _ = _closest_point_on_line(p2, _P0, _DN)
    r1a, r1b, p11_dist = _cylinder_tangent_candidates(p1, p11, radius)
    r2a, r2b, p22_dist = _cylinder_tangent_candidates(p2, p22, radius)

    if constrained:
        s1, s2 = _sign(p1[wrap_axis]), _sign(p2[wrap_axis])
        if s1 == wrap_sign or s2 == wrap_sign:
            if penetrates:
                return_code = MANDATORY_WRAP
            elif s1 != s2 and _sign(near12[wrap_axis]) != wrap_sign:
                return_code = WRAPPED
            else:
                return WrapResult(NO_WRAP)

        r1am, r1bm = _sub(r1a, p11), _sub(r1b, p11)
        r2am, r2bm = _sub(r2a, p22), _sub(r2b, p22)
        alpha = _acos(_dot(r1am, r2bm) / (_norm(r1am) * _norm(r2bm)))
        beta = _acos(_dot(r1bm, r2am) / (_norm(r1bm) * _norm(r2am)))
        alpha_gt_beta = alpha > beta

        on1a = _sign(r1a[wrap_axis]) == wrap_sign
        on1b = _sign(r1b[wrap_axis]) == wrap_sign
        if on1a and on1b:
            if _sign(r2a[wrap_axis]) == wrap_sign:
                r1, r2, far_side_wrap = r1b, r2a, not alpha_gt_beta
            else:
                r1, r2, far_side_wrap = r1a, r2b, alpha_gt_beta
        elif on1a:
            r1, r2, far_side_wrap = r1a, r2b, alpha_gt_beta
        elif on1b:
            r1, r2, far_side_wrap = r1b, r2a, not alpha_gt_beta
        elif _sign(r2a[wrap_axis]) == wrap_sign:
            r1, r2, far_side_wrap = r1b, r2a, not alpha_gt_beta
        elif _sign(r2b[wrap_axis]) == wrap_sign:
            r1, r2, far_side_wrap = r1a, r2b, alpha_gt_beta
        elif alpha_gt_beta:  # none of the four candidates is on the active side
            r1, r2, far_side_wrap = r1a, r2b, True
        else:
            r1, r2, far_side_wrap = r1b, r2a, True

        sum_musc = _add(_sub(r1, p1), _sub(r2, p2))
        sum_r = _add(_sub(r1, p11), _sub(r2, p22))
        if _dot(sum_r, sum_musc) < 0.0:
            long_wrap = True
    else:
        r1am, _ = _unit_or_zero(_sub(r1a, p11))
        r1bm, _ = _unit_or_zero(_sub(r1b, p11))
        r2am, _ = _unit_or_zero(_sub(r2a, p22))
        r2bm, _ = _unit_or_zero(_sub(r2b, p22))
        dot1, dot2 = _dot(r1am, r2am), _dot(r1am, r2bm)
        dot3, dot4 = _dot(r1bm, r2am), _dot(r1bm, r2bm)
        if dot1 > dot2 and dot1 > dot3 and dot1 > dot4:
            r1, r2 = r1a, r2a
        elif dot2 > dot3 and dot2 > dot4:
            r1, r2 = r1a, r2b
        elif dot3 > dot4:
            r1, r2 = r1b, r2a
        else:
            r1, r2 = r1b, r2b

    # Apex: the cylinder edge between the tangent points, on the side of the path.
    t = p11_dist / (p11_dist + p22_dist)
    mpt = _axpy(p1, t, _sub(p2, p1))
    axispt, _ = _closest_point_on_line(mpt, _P0, _DN)
    l1, _ = _unit_or_zero(_sub(p1, axispt))
    l2, _ = _unit_or_zero(_sub(p2, axispt))
    plane_normal, _ = _unit_or_zero(_unit(_cross(l1, l2)))
    vert1, _ = _unit_or_zero(_cross(_DN, plane_normal))
    vert2, _ = _unit_or_zero(_cross(plane_normal, _DN))
    apex1 = _axpy(axispt, radius, vert1)
    apex2 = _axpy(axispt, radius, vert2)
    first_closer = _dist2(mpt, apex1) < _dist2(mpt, apex2)
    if far_side_wrap:
        apex = apex2 if first_closer else apex1
    else:
        apex = apex1 if first_closer else apex2

    # Slide r1/r2 along their lines of tangency to the plane through p1, p2 and the apex.
    uu, _ = _unit_or_zero(_sub(p1, apex))
    vv, _ = _unit_or_zero(_sub(p2, apex))
    plane_normal = _unit(_cross(uu, vv))
    d = -p1[0] * plane_normal[0] - p1[1] * plane_normal[1] - p1[2] * plane_normal[2]
    r1p = _intersect_segment_plane(_axpy(r1, -10.0, _DN), _axpy(r1, 10.0, _DN), plane_normal, d)
    r2p = _intersect_segment_plane(_axpy(r2, -10.0, _DN), _axpy(r2, 10.0, _DN), plane_normal, d)
    # OpenSim passes the point p22 as the line *direction* here (the axis, unless p22 is
    # the origin); kept for identical results.
    if r1p is not None:
        foot, _ = _closest_point_on_line(r1p, p11, p22)
        if _dist2(foot, p22) < _dist2(p11, p22):
            r1 = r1p
    if r2p is not None:
        foot, _ = _closest_point_on_line(r2p, p11, p22)
        if _dist2(foot, p11) < _dist2(p22, p11):
            r2 = r2p

    if (r1[2] < -half or r1[2] > half) and (r2[2] < -half or r2[2] > half):
        return WrapResult(NO_WRAP)

    r1, r2, length, surface = _cylinder_spiral(radius, p1, p2, r1, r2, long_wrap, single_wrap, want_surface)
    return WrapResult(return_code, r1, r2, length, surface)


def _spiral_point(r1a: Vec, axial_vec: Vec, uu: Vec, ax: Vec, sense: float, t: float, theta: float,
                  radius: float) -> Vec:
    """WrapCylinder::_calc_spiral_wrap_point: point at fraction t along the helix."""
    radial = _rotate(ax, sense * t * theta, uu)
    return (
        r1a[0] + radius * radial[0] + t * axial_vec[0],
        r1a[1] + radius * radial[1] + t * axial_vec[1],
        r1a[2] + radius * radial[2] + t * axial_vec[2],
    )


def _adjust_tangent_point(pt1: Vec, r1: Vec, w1: Vec) -> Vec | None:
    """WrapCylinder::_adjust_tangent_point: the moved tangent point, or None if tangent enough."""
    pr_vec, _ = _unit_or_zero(_sub(r1, pt1))
    rw_vec, _ = _unit_or_zero(_sub(w1, r1))
    alpha = _acos(pr_vec[2])  # . dn
    omega = _acos(rw_vec[2])
    if not abs(alpha - omega) > _TANGENCY_THRESHOLD:
        return None
    p1a, _ = _closest_point_on_line(pt1, r1, _DN)
    w1a, _ = _closest_point_on_line(w1, r1, _DN)
    _, _, p1aw1a_int, _ = _intersect_lines(pt1, w1, p1a, w1a)
    return _axpy(r1, 1.5, _sub(p1aw1a_int, r1))


def _cylinder_spiral(
    radius: float,
    p1: Vec,
    p2: Vec,
    r1: Vec,
    r2: Vec,
    far_side_wrap: bool,
    single_wrap: bool,
    want_surface: bool,
) -> tuple[Vec, Vec, float, list[Vec]]:
    """WrapCylinder::_make_spiral_path: helix r1 -> r2 (tangent points adjusted if needed)."""
    sense = -1.0 if far_side_wrap else 1.0
    iterations = 0
    while True:
        r1a, _ = _closest_point_on_line(r1, _P0, _DN)
        r2a, _ = _closest_point_on_line(r2, _P0, _DN)
        axial_vec = _sub(r2a, r1a)
        axial_dist = _norm(axial_vec)
        uu = _mul(1.0 / radius, _sub(r1, r1a))
        vv = _mul(1.0 / radius, _sub(r2, r2a))
        # OpenSim 4.6: the angle from r1 to r2 about the axis is signed (atan2), and a far-side
        # wrap takes 2 pi minus it -- more than a full turn when that angle is negative.
        theta = math.atan2(_cross(uu, vv)[2], _dot(uu, vv))
        if far_side_wrap:
            theta = 2.0 * math.pi - theta
        x = radius * theta
        length = math.sqrt(x * x + axial_dist * axial_dist)
        ax = _DN
        segments = int(length / _SEGMENT) if length == length else 1
        segments = max(segments, 1)
        if single_wrap or segments < 2 or iterations >= _MAX_ITERATIONS:
            break
        t = 1.0 / segments
        w1 = _spiral_point(r1a, axial_vec, uu, ax, sense, t, theta, radius)
        new_r1 = _adjust_tangent_point(p1, r1, w1)
        if new_r1 is not None:
            # OpenSim evaluates the point for r2 after moving r1, and it moves with r1
            # (checked against OpenSim 4.6 in a debugger): shift the helix's base likewise.
            r1a = _add(r1a, _sub(new_r1, r1))
            r1 = new_r1
        w2 = _spiral_point(r1a, axial_vec, uu, ax, sense, 1.0 - t, theta, radius)
        new_r2 = _adjust_tangent_point(p2, r2, w2)
        if new_r2 is not None:
            r2 = new_r2
        if new_r1 is None and new_r2 is None:
            break
        iterations += 1
    surface: list[Vec] = []
    if want_surface:
        surface = [
            _spiral_point(r1a, axial_vec, uu, ax, sense, i / segments, theta, radius) for i in range(segments)
        ]
    return r1, r2, length, surface


# --------------------------------------------------------------------------- sphere
def _sphere_wrap(sph: WrapSphere, p1: Vec, p2: Vec, want_surface: bool) -> WrapResult:
    """WrapSphere::wrapLine in the wrap frame (sphere centred at the origin)."""
    radius = sph.radius
    wrap_axis, wrap_sign = sph.wrap_axis, sph.wrap_sign
    return_code = WRAPPED
    far_side_wrap = False
    p1_mag, p2_mag = _norm(p1), _norm(p2)
    if p1_mag < radius or p2_mag < radius:
        return WrapResult(INSIDE_RADIUS)
    ri = _sub(p1, p2)
    mp = _mul(-1.0, p2)
    a = _dot(ri, ri)
    b = -2.0 * _dot(mp, ri)
    c = _dot(mp, mp) - radius * radius
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return WrapResult(NO_WRAP)
    l1 = (-b + math.sqrt(disc)) / (2.0 * a)
    l2 = (-b - math.sqrt(disc)) / (2.0 * a)
    if not (0.0 < l1 < 1.0) or not (0.0 < l2 < 1.0) or l1 < l2:
        return WrapResult(NO_WRAP)

    p1p2, _ = _unit_or_zero(ri)
    np2, _ = _unit_or_zero(p2)
    hp2 = _cross(p1p2, np2)
    if _norm(hp2) < 0.00001:
        # OpenSim reuses the previous call's tangent points here (state it keeps between
        # evaluations); gaitflow has no such state.
        raise ModelError(
            f"WrapSphere {sph.name!r}: the path passes through the sphere's centre; "
            "OpenSim's result depends on its previous evaluation"
        )
    n, _ = _unit_or_zero(hp2)

    def candidates(point: Vec, mag: float) -> tuple[Vec, Vec]:
        y, _ = _unit_or_zero(_mul(-1.0, point))
        z = _cross(n, y)
        a1 = math.asin(radius / mag)
        reach = mag * math.cos(a1)
        # column 1 of [n y z] * Rx(+-a1): y cos(a1) -/+ z sin(a1)
        ca, sa = math.cos(a1), math.sin(a1)
        col_pos = (y[0] * ca - z[0] * sa, y[1] * ca - z[1] * sa, y[2] * ca - z[2] * sa)
        col_neg = (y[0] * ca + z[0] * sa, y[1] * ca + z[1] * sa, y[2] * ca + z[2] * sa)
        return _axpy(point, reach, col_pos), _axpy(point, reach, col_neg)

    r1a, r1b = candidates(p1, p1_mag)
    r2a, r2b = candidates(p2, p2_mag)
    r1am, _ = _unit_or_zero(r1a)
    r1bm, _ = _unit_or_zero(r1b)
    r2am, _ = _unit_or_zero(r2a)
    r2bm, _ = _unit_or_zero(r2b)
    j1, j2, j3, j4 = _dot(r1am, r2am), _dot(r1am, r2bm), _dot(r1bm, r2am), _dot(r1bm, r2bm)
    if j1 > j2 and j1 > j3 and j1 > j4:
        r1, r2, r11, r22 = r1a, r2a, r1b, r2b
    elif j2 > j3 and j2 > j4:
        r1, r2, r11, r22 = r1a, r2b, r1b, r2a
    elif j3 > j4:
        r1, r2, r11, r22 = r1b, r2a, r1a, r2b
    else:
        r1, r2, r11, r22 = r1b, r2b, r1a, r2a

    if wrap_sign != 0:
        s1, s2 = _sign(p1[wrap_axis]), _sign(p2[wrap_axis])
        if s1 == wrap_sign or s2 == wrap_sign:
            mm, tt = _closest_point_on_line((0.0, 0.0, 0.0), p1, p1p2)
            tt = -tt
            if _dot(mm, mm) < radius * radius and 0.0 < tt < 1.0:
                return_code = MANDATORY_WRAP
            elif s1 != s2 and _sign(mm[wrap_axis]) != wrap_sign:
                return_code = WRAPPED
            else:
                return WrapResult(NO_WRAP)
        if s1 != wrap_sign or s2 != wrap_sign:
            wrapaxis = tuple(float(wrap_sign) if i == wrap_axis else 0.0 for i in range(3))
            sum_musc, _ = _unit_or_zero(_add(_mul(-1.0, p1), _mul(-1.0, p2)))
            if _dot(r1am, sum_musc) > _dot(r1bm, sum_musc):
                r1, r11 = r1a, r1b
            else:
                r1, r11 = r1b, r1a
            if _dot(r2am, sum_musc) > _dot(r2bm, sum_musc):
                r2, r22 = r2a, r2b
            else:
                r2, r22 = r2b, r2a
            sum_musc, _ = _unit_or_zero(_add(_sub(r1, p1), _sub(r2, p2)))
            if _dot(sum_musc, wrapaxis) < 0.0:
                r1, r2 = r11, r22
            sum_musc = _add(_sub(r1, p1), _sub(r2, p2))
            sum_r = _add(r1, r2)
            if _dot(sum_r, sum_musc) < 0.0:
                far_side_wrap = True

    r1n, _ = _unit_or_zero(r1)
    r2n, _ = _unit_or_zero(r2)
    angle = _acos(_dot(r1n, r2n))
    if far_side_wrap:
        angle = -(2.0 * math.pi - angle)
    length = radius * angle
    surface: list[Vec] = []
    if want_surface:
        axis, _ = _unit_or_zero(_cross(r1n, r2n))
        segments = max(int(length / _SEGMENT), 1)
        surface = [r1] + [_rotate(axis, angle * (i + 1) / segments, r1) for i in range(segments - 1)]
    return WrapResult(return_code, r1, r2, length, surface)


# --------------------------------------------------------------------------- entry point
def wrap_line(
    obj: WrapObject,
    p1_body: Vec,
    p2_body: Vec,
    *,
    single_wrap: bool,
    want_surface: bool = False,
) -> WrapResult:
    """Wrap the segment p1-p2 (in the wrap object's *body* frame) over ``obj`` (WrapObject::wrapPathSegment).

    ``single_wrap`` is True when the path has exactly one PathWrap (OpenSim then skips the
    tangent-point refinement of WrapCylinder). The result's points are in the body frame.
    """
    rot, tr = obj.rotation, obj.translation
    # body -> wrap frame: R^T (p - t)
    d1 = (p1_body[0] - tr[0], p1_body[1] - tr[1], p1_body[2] - tr[2])
    d2 = (p2_body[0] - tr[0], p2_body[1] - tr[1], p2_body[2] - tr[2])
    rt = rot.T.tolist()
    q1 = (_dot(rt[0], d1), _dot(rt[1], d1), _dot(rt[2], d1))
    q2 = (_dot(rt[0], d2), _dot(rt[1], d2), _dot(rt[2], d2))
    if isinstance(obj, WrapCylinder):
        result = _cylinder_wrap(obj, q1, q2, single_wrap, want_surface)
    elif isinstance(obj, WrapSphere):
        result = _sphere_wrap(obj, q1, q2, want_surface)
    else:
        raise ModelError(
            f"{type(obj).__name__} {obj.name!r}: wrapping over this surface type is not implemented "
            "(gaitflow wraps WrapCylinder and WrapSphere)"
        )
    if result.code > NO_WRAP and result.r1 is not None:
        r = rot.tolist()

        def to_body(p: Vec) -> Vec:
            return (_dot(r[0], p) + tr[0], _dot(r[1], p) + tr[1], _dot(r[2], p) + tr[2])

        result.r1 = to_body(result.r1)
        result.r2 = to_body(result.r2)
        result.surface = [to_body(p) for p in result.surface]
    return result
