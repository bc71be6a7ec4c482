"""Musculotendon path geometry of an OpenSim model, given the poses of the bodies.

The geometry does not depend on a kinematics engine: :func:`path_length` receives a
:data:`BodyPose` callable (body name -> rotation and position in ground) and the coordinate
values that conditional and moving path points depend on. It reproduces OpenSim 4's
``GeometryPath`` (same rules, same order of operations):

* **Active points.** A ``PathPoint`` is always active; a ``ConditionalPathPoint`` iff its
  coordinate is within ``range`` widened by OpenSim's 1e-5 tolerance on both ends.
* **MovingPathPoint.** Each location component is its function of the coordinate value
  clamped to the coordinate's range (``x_range``...); a component without a coordinate is
  the function at 0, one without a function is 0 (OpenSim's ``Constant(0)`` default). The
  ``<location>`` element of the file is kept in ``location`` but not used, as in OpenSim 4.
* **Wrapping** (``GeometryPath::applyWrapObjects``): each PathWrap, in order, considers the
  segments between the first and last *active* points of its 1-based ``range`` (-1 = first
  or last point), skipping segments between two wrap points of the same object. A
  "mandatory" wrap (the straight line penetrates the surface) wins at once; otherwise the
  wrapped segment that lengthens the path least is taken. Its two tangent points are
  inserted into the path. With several PathWraps the whole pass is repeated (at most 8
  times) until the length changes by less than 0.5 mm, and the first two are swapped once
  if the first did not wrap and the second had a point inside its surface. The surface
  algorithms are in :mod:`gaitflow.muscles.wrapping`.
* **Length**: sum of straight distances between consecutive path points plus the surface
  length between the two tangent points of each wrap. OpenSim measures those distances with
  cached ground positions: a tangent point moved by a later pass keeps the position it had
  when first measured. ``path_length(..., opensim_cache=True)`` (the default) reproduces this
  for paths with several PathWraps, ``False`` gives the self-consistent length instead.

Checked against OpenSim 4.6 (tests/unit/muscles/test_paths.py): every muscle of the shipped
models at random poses agree to <= 1e-14 m, thousands of random cylinder/sphere wraps to
round-off.

Model reading handles the OpenSim 4 layout (``socket_parent_frame``, ``socket_coordinate``)
and the 3.0 one (``<body>``, ``<coordinate>``, ``<x_coordinate>``), and applies the
``<defaults>`` template of a muscle type to properties a muscle omits, as OpenSim does.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gaitflow.errors import ModelError
from gaitflow.io.files import parse_xml, xml_numbers, xml_text
from gaitflow.muscles import wrapping as _w
from gaitflow.muscles.muscle_set import osim_muscles
from gaitflow.muscles.wrapping import WrapObject, read_wrap_objects

__all__ = [
    "PathPoint",
    "ConditionalPathPoint",
    "MovingPathPoint",
    "PathWrap",
    "MusclePath",
    "BodyPose",
    "read_muscle_paths",
    "read_wrap_objects",
    "path_length",
    "path_points_in_ground",
    "CONDITIONAL_TOLERANCE",
]

BodyPose = Callable[[str], tuple[np.ndarray, np.ndarray]]
"""body name -> (R_ground_body (3, 3), p_ground_body (3,) m); 'ground' -> identity."""

GROUND = "ground"
CONDITIONAL_TOLERANCE = 1e-5  # ConditionalPathPoint::isActive widens the range by this
_CONVERGED = 0.0005  # m, GeometryPath::applyWrapObjects stops iterating below this change
_MAX_PASSES = 8


# --------------------------------------------------------------------------- data classes
@dataclass
class PathPoint:
    """A fixed point of a path: ``location`` (m) in the frame of ``body`` ('ground' for ground)."""

    name: str
    body: str
    location: np.ndarray  # (3,) m in the body frame


@dataclass
class ConditionalPathPoint(PathPoint):
    """A via point, in the path only while ``coordinate`` is within ``range`` (rad or m), the
    range widened by OpenSim's tolerance :data:`CONDITIONAL_TOLERANCE` at both ends."""

    coordinate: str
    range: tuple[float, float]  # active iff range[0] - 1e-5 <= q <= range[1] + 1e-5


@dataclass
class MovingPathPoint(PathPoint):
    """A point whose location components are functions of coordinates (OpenSim 4 rule):
    ``x(clamp(q_x, x_range))`` if ``x_coordinate`` is given, ``x(0)`` if only the function is,
    0 without a function; likewise y and z. ``location`` keeps the file's ``<location>``,
    which OpenSim 4 ignores."""

    x: Any = None  # gaitflow.model.functions.Function of the coordinate, or None (= 0)
    y: Any = None
    z: Any = None
    x_coordinate: str | None = None
    y_coordinate: str | None = None
    z_coordinate: str | None = None
    # the coordinates' ranges: OpenSim clamps the value to them before evaluating
    x_range: tuple[float, float] | None = None
    y_range: tuple[float, float] | None = None
    z_range: tuple[float, float] | None = None


@dataclass
class PathWrap:
    """A wrap object the path may wrap over, its method (only used by ellipsoids) and the
    1-based range of path points whose segments it considers."""

    wrap_object: str
    method: str = "hybrid"
    range: tuple[int, int] = (-1, -1)  # 1-based point indices, -1 = first / last point


@dataclass
class MusclePath:
    """The GeometryPath of one muscle: points in order, PathWraps in order, and the
    coordinates its conditional / moving points depend on."""

    muscle: str
    points: list[PathPoint]
    wraps: list[PathWrap] = field(default_factory=list)
    coordinates: list[str] = field(default_factory=list)  # via conditional / moving points


# --------------------------------------------------------------------------- reading


def _last_name(socket_path: str) -> str:
    """'/jointset/knee_r/knee_angle_r' -> 'knee_angle_r'."""
    return socket_path.rstrip("/").rsplit("/", 1)[-1]


def _outside_defaults(model: ET.Element, xpath: str) -> list[ET.Element]:
    found: list[ET.Element] = []
    for child in model:
        if child.tag != "defaults":
            found.extend(child.findall(xpath))
    return found


def _body_names(model: ET.Element) -> set[str]:
    names = {b.get("name", "") for b in model.findall("BodySet/objects/Body")}
    names.add(GROUND)
    return names


def _coordinate_ranges(model: ET.Element, path: Path) -> dict[str, tuple[float, float]]:
    ranges: dict[str, tuple[float, float]] = {}
    for coordinate in _outside_defaults(model, ".//Coordinate"):
        name = coordinate.get("name")
        if not name:
            continue
        values = xml_numbers(coordinate.find("range"), 2, f"range of coordinate {name!r}", path)
        ranges.setdefault(name, (values[0], values[1]) if values else (-10.0, 10.0))
    return ranges


def _frame_body(point: ET.Element, muscle: str, bodies: set[str], ground_name: str, path: Path) -> str:
    """Body a path point is attached to: 4.x ``socket_parent_frame`` or 3.x ``<body>``."""
    owner = f"{point.tag} {point.get('name', '')!r} of muscle {muscle!r}"
    socket = xml_text(point.find("socket_parent_frame"))
    if socket:
        parts = [part for part in socket.split("/") if part not in ("", "..", ".")]
        if len(parts) == 1 and parts[0] in (GROUND, ground_name):
            return GROUND
        if len(parts) == 2 and parts[0] == "bodyset" or len(parts) == 1:
            name = parts[-1]
        else:
            raise ModelError(
                f"{path}: {owner} is attached to frame {socket!r}, which is not a body of the "
                "model (gaitflow supports path points on bodies and ground)"
            )
    else:
        name = xml_text(point.find("body"))
        if not name:
            raise ModelError(f"{path}: {owner} names no body (socket_parent_frame or body)")
        if name == ground_name:
            return GROUND
    if name not in bodies:
        raise ModelError(f"{path}: {owner} is attached to body {name!r}, which the model does not have")
    return name


def _coordinate_of(element: ET.Element, socket: str, plain: str) -> str | None:
    value = xml_text(element.find(socket))
    if value:
        return _last_name(value)
    value = xml_text(element.find(plain))
    return value or None


def _read_function(point: ET.Element, prop: str, owner: str, path: Path) -> Any:
    """Function of property ``prop`` (``x_location``...): 3.x ``<x_location><F/>`` or 4.x ``<F name=..>``."""
    try:
        from gaitflow.model.functions import find_function
    except ImportError as exc:  # pragma: no cover - the module ships with gaitflow
        raise ModelError(f"{path}: {owner} needs gaitflow.model.functions, which is missing") from exc
    return find_function(point, name=prop, source=str(path))


def _read_point(
    element: ET.Element,
    muscle: str,
    bodies: set[str],
    ground_name: str,
    ranges: Mapping[str, tuple[float, float]],
    path: Path,
) -> PathPoint:
    kind, name = element.tag, element.get("name", "")
    owner = f"{kind} {name!r} of muscle {muscle!r}"
    body = _frame_body(element, muscle, bodies, ground_name, path)
    location = xml_numbers(element.find("location"), 3, f"{owner}: <location>", path)
    loc = np.array(location if location is not None else [0.0, 0.0, 0.0])

    def coordinate(socket: str, plain: str) -> str | None:
        coord = _coordinate_of(element, socket, plain)
        if coord is not None and coord not in ranges:
            raise ModelError(f"{path}: {owner} depends on coordinate {coord!r}, which the model does not have")
        return coord

    if kind in ("PathPoint", "MusclePoint"):
        return PathPoint(name, body, loc)
    if kind in ("ConditionalPathPoint", "MuscleViaPoint"):
        coord = coordinate("socket_coordinate", "coordinate")
        if coord is None:
            raise ModelError(f"{path}: {owner} names no coordinate")
        rng = xml_numbers(element.find("range"), 2, f"{owner}: <range>", path) or [0.0, 0.0]
        return ConditionalPathPoint(name, body, loc, coord, (rng[0], rng[1]))
    if kind in ("MovingPathPoint", "MovingMusclePoint"):
        fields: dict[str, Any] = {}
        for axis in "xyz":
            fields[axis] = _read_function(element, f"{axis}_location", owner, path)
            coord = coordinate(f"socket_{axis}_coordinate", f"{axis}_coordinate")
            fields[f"{axis}_coordinate"] = coord
            fields[f"{axis}_range"] = ranges[coord] if coord is not None else None
        return MovingPathPoint(name, body, loc, **fields)
    raise ModelError(
        f"{path}: path point {name!r} of muscle {muscle!r} has type {kind}, which gaitflow does not "
        "know (PathPoint, ConditionalPathPoint, MovingPathPoint)"
    )


def read_muscle_paths(osim_path: str | os.PathLike[str]) -> dict[str, MusclePath]:
    """Path (points, wraps, coordinates) of every muscle with a GeometryPath, by name.

    Raises :class:`DataError` for an unreadable or malformed file and :class:`ModelError`
    for a path point on a body (or coordinate) the model does not have, an unknown path
    point type, a PathWrap naming a missing wrap object or a range beyond the path.
    """
    path = Path(osim_path)
    model = parse_xml(path, "Model", "an OpenSim model file")
    bodies = _body_names(model)
    ground = model.find("Ground")
    ground_name = ground.get("name", GROUND) if ground is not None else GROUND
    ranges = _coordinate_ranges(model, path)
    wrap_names = {element.get("name", "") for _, element in _w.wrap_object_elements(model)}

    paths: dict[str, MusclePath] = {}
    for muscle in osim_muscles(model):
        name = muscle.name
        geometry = muscle.find("GeometryPath")
        if geometry is None:
            continue  # e.g. a FunctionBasedPath: no geometry to compute
        points = [
            _read_point(p, name, bodies, ground_name, ranges, path)
            for p in geometry.findall("PathPointSet/objects/*")
        ]
        if len(points) < 2:
            raise ModelError(f"{path}: muscle {name!r} has {len(points)} path points; OpenSim needs at least 2")
        wraps = []
        for pw in geometry.findall("PathWrapSet/objects/PathWrap"):
            wrap_object = xml_text(pw.find("wrap_object"))
            if wrap_object not in wrap_names:
                raise ModelError(
                    f"{path}: PathWrap {pw.get('name', '')!r} of muscle {name!r} names wrap object "
                    f"{wrap_object!r}, which no body of the model has"
                )
            rng = xml_numbers(pw.find("range"), 2, f"range of PathWrap of muscle {name!r}", path) or [-1, -1]
            start, end = int(rng[0]), int(rng[1])
            if start > len(points) or end > len(points):
                raise ModelError(
                    f"{path}: PathWrap over {wrap_object!r} of muscle {name!r} has range {start} {end} "
                    f"beyond its {len(points)} path points"
                )
            wraps.append(PathWrap(wrap_object, xml_text(pw.find("method")) or "hybrid", (start, end)))
        coordinates: list[str] = []
        for point in points:
            if isinstance(point, ConditionalPathPoint):
                used = [point.coordinate]
            elif isinstance(point, MovingPathPoint):
                used = [c for c in (point.x_coordinate, point.y_coordinate, point.z_coordinate) if c]
            else:
                used = []
            coordinates.extend(c for c in used if c not in coordinates)
        paths[name] = MusclePath(name, points, wraps, coordinates)
    return paths


# --------------------------------------------------------------------------- evaluation
def _coordinate(coordinates: Mapping[str, float], name: str, muscle: str) -> float:
    try:
        return float(coordinates[name])
    except KeyError:
        raise KeyError(f"the path of muscle {muscle!r} depends on coordinate {name!r}, which was not given") from None


def _is_active(point: PathPoint, coordinates: Mapping[str, float], muscle: str) -> bool:
    if isinstance(point, ConditionalPathPoint):
        q = _coordinate(coordinates, point.coordinate, muscle)
        return point.range[0] - CONDITIONAL_TOLERANCE <= q <= point.range[1] + CONDITIONAL_TOLERANCE
    return True


def _component(function: Any, coordinate: str | None, rng: tuple[float, float] | None,
               coordinates: Mapping[str, float], muscle: str) -> float:
    if function is None:
        return 0.0
    if coordinate is None:
        return float(function(0.0))
    q = _coordinate(coordinates, coordinate, muscle)
    if rng is not None:
        q = min(max(q, rng[0]), rng[1])
    return float(function(q))


def _local_location(point: PathPoint, coordinates: Mapping[str, float], muscle: str) -> tuple[float, float, float]:
    if isinstance(point, MovingPathPoint):
        return (
            _component(point.x, point.x_coordinate, point.x_range, coordinates, muscle),
            _component(point.y, point.y_coordinate, point.y_range, coordinates, muscle),
            _component(point.z, point.z_coordinate, point.z_range, coordinates, muscle),
        )
    loc = point.location
    return (float(loc[0]), float(loc[1]), float(loc[2]))


class _Frames:
    """Body poses as plain lists (fast 3-vector math), each body asked for once."""

    def __init__(self, pose: BodyPose) -> None:
        self._pose = pose
        self._cache: dict[str, tuple[list[list[float]], list[float]]] = {}

    def get(self, body: str) -> tuple[list[list[float]], list[float]]:
        found = self._cache.get(body)
        if found is None:
            if body == GROUND:
                found = ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], [0.0, 0.0, 0.0])
            else:
                rotation, position = self._pose(body)
                found = (np.asarray(rotation, dtype=float).reshape(3, 3).tolist(),
                         [float(v) for v in np.asarray(position, dtype=float).reshape(3)])
            self._cache[body] = found
        return found

    def to_ground(self, body: str, local: tuple[float, float, float]) -> tuple[float, float, float]:
        r, p = self.get(body)
        return (
            r[0][0] * local[0] + r[0][1] * local[1] + r[0][2] * local[2] + p[0],
            r[1][0] * local[0] + r[1][1] * local[1] + r[1][2] * local[2] + p[1],
            r[2][0] * local[0] + r[2][1] * local[1] + r[2][2] * local[2] + p[2],
        )

    def to_body(self, body: str, ground: tuple[float, float, float]) -> tuple[float, float, float]:
        r, p = self.get(body)
        d = (ground[0] - p[0], ground[1] - p[1], ground[2] - p[2])
        return (
            r[0][0] * d[0] + r[1][0] * d[1] + r[2][0] * d[2],
            r[0][1] * d[0] + r[1][1] * d[1] + r[2][1] * d[2],
            r[0][2] * d[0] + r[1][2] * d[1] + r[2][2] * d[2],
        )


class _Node:
    """One point of the current path: a path point or one of a PathWrap's two tangent points."""

    __slots__ = ("point", "ground", "wrap", "pathwrap", "second", "wrap_length", "segment")
    # ``ground`` is the point's actual position; distances use _Positions.of(node), which
    # for tangent points may be a stale copy (OpenSim's cache, see _Positions).

    def __init__(self, ground: tuple[float, float, float], point: int | None = None,
                 wrap: str | None = None, pathwrap: int | None = None, second: bool = False,
                 wrap_length: float = 0.0, segment: Any = None) -> None:
        self.point = point  # index into MusclePath.points
        self.ground = ground
        self.wrap = wrap  # wrap object name (tangent points only)
        self.pathwrap = pathwrap  # index into MusclePath.wraps
        self.second = second
        self.wrap_length = wrap_length
        self.segment = segment  # (q1, q2) in the wrap body frame, to rebuild the surface points


def _dist(a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


class _Positions:
    """Ground positions used for distances, as OpenSim's ``Point::getLocationInGround``.

    OpenSim caches a point's ground location the first time it is asked for in a realized
    state, and a PathWrap's tangent points are moved afterwards without the cache being
    invalidated. With several PathWraps, later passes of applyWrapObjects therefore measure
    distances to where a tangent point was when first measured, while the wrapping itself
    uses its new location. ``opensim_cache=True`` reproduces this (lengths equal OpenSim's);
    False uses the actual positions (a self-consistent path).
    """

    def __init__(self, opensim_cache: bool) -> None:
        self._cache: dict[tuple[int, bool], tuple[float, float, float]] | None = {} if opensim_cache else None

    def of(self, node: _Node) -> tuple[float, float, float]:
        if node.pathwrap is None or self._cache is None:
            return node.ground
        return self._cache.setdefault((node.pathwrap, node.second), node.ground)


def _length(nodes: list[_Node], positions: _Positions) -> float:
    total = 0.0
    for a, b in zip(nodes[:-1], nodes[1:]):
        if a.wrap is not None and b.wrap is not None and a.wrap == b.wrap:
            total += b.wrap_length
        else:
            total += _dist(positions.of(a), positions.of(b))
    return total


def _remove_wrap_points(nodes: list[_Node], pathwrap: int) -> None:
    for j, node in enumerate(nodes):
        if node.pathwrap == pathwrap and not node.second:
            del nodes[j : j + 2]
            return


def _wrap_object(wraps: Mapping[str, object], name: str, muscle: str) -> WrapObject:
    try:
        return wraps[name]  # type: ignore[return-value]
    except KeyError:
        raise ModelError(f"muscle {muscle!r} wraps over {name!r}, which is not among the wrap objects given") from None


def _apply_wraps(path: MusclePath, wraps: Mapping[str, object], frames: _Frames,
                 nodes: list[_Node], active: list[bool], positions: _Positions) -> None:
    """GeometryPath::applyWrapObjects on ``nodes`` (modified in place)."""
    n_wraps = len(path.wraps)
    if n_wraps == 0:
        return
    n_points = len(path.points)
    single = n_wraps == 1
    result = [_w.NO_WRAP] * n_wraps
    order = list(range(n_wraps))
    last_length = math.inf
    for kk in range(1 if n_wraps < 2 else _MAX_PASSES):
        for i in range(n_wraps):
            result[i] = _w.NO_WRAP
            k = order[i]
            ws = path.wraps[k]
            wo = _wrap_object(wraps, ws.wrap_object, path.muscle)
            _remove_wrap_points(nodes, k)
            if not wo.active:
                continue
            wrap_start = 0 if ws.range[0] < 1 else ws.range[0] - 1
            wrap_end = n_points - 1 if ws.range[1] < 1 else ws.range[1] - 1
            jfwd = next((j for j in range(wrap_start, wrap_end + 1) if active[j]), None)
            jrev = next((j for j in range(wrap_end, wrap_start - 1, -1) if active[j]), None)
            if jfwd is None or jrev is None:
                return  # OpenSim leaves the wrapping here
            start = end = -1
            for j, node in enumerate(nodes):
                if node.point == jfwd:
                    start = j
                if node.point == jrev:
                    end = j
            if start == -1 or end == -1:
                return
            best = None
            min_change = math.inf
            for pt1 in range(start, end):
                a, b = nodes[pt1], nodes[pt1 + 1]
                if a.wrap is not None and b.wrap is not None and a.wrap == b.wrap:
                    continue
                q1 = frames.to_body(wo.body, a.ground)
                q2 = frames.to_body(wo.body, b.ground)
                wr = _w.wrap_line(wo, q1, q2, single_wrap=single)
                result[i] = wr.code
                if wr.code == _w.MANDATORY_WRAP:
                    best = (wr, pt1 + 1, (q1, q2))
                    break
                if wr.code == _w.WRAPPED:
                    g1 = frames.to_ground(wo.body, wr.r1)
                    g2 = frames.to_ground(wo.body, wr.r2)
                    pa, pb = positions.of(a), positions.of(b)
                    change = _dist(pa, pb)  # evaluated first, as in calcPathLengthChange
                    change = _dist(pa, g1) + wr.length + _dist(pb, g2) - change
                    if change < min_change:
                        best = (wr, pt1 + 1, (q1, q2))
                        min_change = change
            if best is not None:
                wr, at, segment = best
                first = _Node(frames.to_ground(wo.body, wr.r1), wrap=ws.wrap_object, pathwrap=k)
                second = _Node(frames.to_ground(wo.body, wr.r2), wrap=ws.wrap_object, pathwrap=k,
                               second=True, wrap_length=wr.length, segment=segment)
                nodes[at:at] = [first, second]
        length = _length(nodes, positions)
        if abs(length - last_length) < _CONVERGED:
            break
        last_length = length
        if kk == 0 and n_wraps > 1 and result[0] == _w.NO_WRAP and result[1] == _w.INSIDE_RADIUS:
            order[0], order[1] = 1, 0
            _remove_wrap_points(nodes, 0)


def _current_path(path: MusclePath, wraps: Mapping[str, object], pose: BodyPose,
                  coordinates: Mapping[str, float], opensim_cache: bool
                  ) -> tuple[list[_Node], _Frames, _Positions]:
    frames = _Frames(pose)
    positions = _Positions(opensim_cache)
    active = [_is_active(p, coordinates, path.muscle) for p in path.points]
    nodes = [
        _Node(frames.to_ground(p.body, _local_location(p, coordinates, path.muscle)), point=j)
        for j, p in enumerate(path.points)
        if active[j]
    ]
    _apply_wraps(path, wraps, frames, nodes, active, positions)
    return nodes, frames, positions


def path_length(path: MusclePath, wraps: Mapping[str, object], pose: BodyPose,
                coordinates: Mapping[str, float], *, opensim_cache: bool = True) -> float:
    """Musculotendon length (m) of ``path`` with the bodies at ``pose``.

    ``wraps`` maps wrap object names to the objects of :func:`read_wrap_objects` (only
    those the path uses are looked up); ``coordinates`` gives the values (rad / m) of the
    coordinates in ``path.coordinates``. ``opensim_cache`` (default True) reproduces
    OpenSim's stale tangent-point positions in paths with several PathWraps (see
    :class:`_Positions`); False gives the self-consistent length of the wrapped path.
    """
    nodes, _, positions = _current_path(path, wraps, pose, coordinates, opensim_cache)
    return _length(nodes, positions)


def path_points_in_ground(path: MusclePath, wraps: Mapping[str, object], pose: BodyPose,
                          coordinates: Mapping[str, float], *, opensim_cache: bool = False
                          ) -> np.ndarray:
    """(k, 3) points of the current path in ground (m): active points, and for each wrap the
    first tangent point, points on the surface about 2 mm apart, and the second tangent point.

    The tangent points are where the wrapping put them (``opensim_cache=False``), or, with
    True, the stale positions OpenSim reports (and measures) in multi-wrap paths.
    """
    nodes, frames, positions = _current_path(path, wraps, pose, coordinates, opensim_cache)
    out: list[tuple[float, float, float]] = []
    for node in nodes:
        if node.second and node.segment is not None:
            wo = _wrap_object(wraps, path.wraps[node.pathwrap].wrap_object, path.muscle)
            q1, q2 = node.segment
            wr = _w.wrap_line(wo, q1, q2, single_wrap=len(path.wraps) == 1, want_surface=True)
            out.extend(frames.to_ground(wo.body, s) for s in wr.surface[1:])
        out.append(positions.of(node))
    return np.array(out, dtype=float).reshape(-1, 3)
