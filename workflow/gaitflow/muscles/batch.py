"""Musculotendon lengths of one path at many poses at once (numpy over the poses).

The same algorithm as :func:`gaitflow.muscles.paths.path_length` and
:func:`gaitflow.muscles.wrapping.wrap_line` (OpenSim 4's ``GeometryPath``, ``WrapCylinder``),
written over arrays: a 3-vector is a tuple of three (n,) arrays and every step is the scalar
code's arithmetic in the same order, and acos, atan2, cos, sin and ``** 2`` are the C library's
(as in the scalar code), so each pose's length equals the scalar one to the last bit.

Control flow that depends on the pose (which points are active, which segment a wrap object
takes, whether the pass loop has converged, OpenSim's wrap-order swap) splits the poses into
groups that share one path structure (the list of path nodes); each group is then processed
with array operations. A path has few such structures over a motion, so the Python overhead is
per group and step, not per pose.

Only :class:`~gaitflow.muscles.wrapping.WrapCylinder` is vectorised; other wrap objects are
wrapped pose by pose with the scalar :func:`~gaitflow.muscles.wrapping.wrap_line` (same
results, same errors).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gaitflow.muscles import wrapping as _w
from gaitflow.muscles.paths import (
    _CONVERGED,
    _MAX_PASSES,
    CONDITIONAL_TOLERANCE,
    GROUND,
    ConditionalPathPoint,
    MovingPathPoint,
    MusclePath,
    _wrap_object,
)
from gaitflow.muscles.vec3 import add as _add
from gaitflow.muscles.vec3 import axpy as _axpy
from gaitflow.muscles.vec3 import cross as _cross
from gaitflow.muscles.vec3 import det3 as _det3
from gaitflow.muscles.vec3 import dist2 as _dist2
from gaitflow.muscles.vec3 import dot as _dot
from gaitflow.muscles.vec3 import mul as _mul
from gaitflow.muscles.vec3 import sub as _sub

__all__ = ["BatchPoses", "path_lengths"]

Vec = tuple  # (x, y, z), each an (n,) float array (or a float, broadcast)


# --------------------------------------------------------------------------- poses
@dataclass
class BatchPoses:
    """Body poses and coordinate values at n evaluations.

    ``rotations[body]``: (n, 3, 3) R_ground_body; ``translations[body]``: (n, 3) m;
    ``values[coordinate]``: (n,) rad or m (every coordinate, coupled ones included).
    """

    rotations: dict[str, np.ndarray]
    translations: dict[str, np.ndarray]
    values: dict[str, np.ndarray]

    @property
    def n(self) -> int:
        for table in (self.translations, self.values):
            if table:
                return len(next(iter(table.values())))
        return 0

    def take(self, index: np.ndarray) -> BatchPoses:
        return BatchPoses({b: r[index] for b, r in self.rotations.items()},
                          {b: p[index] for b, p in self.translations.items()},
                          {c: v[index] for c, v in self.values.items()})


class _Subset:
    """Rows of a BatchPoses, taken per body / coordinate when asked for."""

    def __init__(self, poses: BatchPoses, rows: np.ndarray) -> None:
        self._poses, self._rows = poses, rows
        self.rotations = _Rows(poses.rotations, rows)
        self.translations = _Rows(poses.translations, rows)
        self.values = _Rows(poses.values, rows)
        self.n = len(rows)


class _Rows:
    def __init__(self, table: Mapping[str, np.ndarray], rows: np.ndarray) -> None:
        self._table, self._rows = table, rows

    def __getitem__(self, key: str) -> np.ndarray:
        return self._table[key][self._rows]


class _Frame:
    """One body's pose over a group of evaluations, as nested tuples of (n,) arrays."""

    __slots__ = ("r", "p")

    def __init__(self, rotation: np.ndarray | None, translation: np.ndarray | None, n: int) -> None:
        if rotation is None:  # ground: the identity, with the scalar code's arithmetic
            one, zero = np.ones(n), np.zeros(n)
            self.r = ((one, zero, zero), (zero, one, zero), (zero, zero, one))
            self.p = (zero, zero, zero)
        else:
            self.r = tuple(tuple(np.ascontiguousarray(rotation[:, i, j]) for j in range(3)) for i in range(3))
            self.p = tuple(np.ascontiguousarray(translation[:, i]) for i in range(3))

    def take(self, index: np.ndarray) -> _Frame:
        out = _Frame.__new__(_Frame)
        out.r = tuple(tuple(c[index] for c in row) for row in self.r)
        out.p = tuple(c[index] for c in self.p)
        return out

    def to_ground(self, local: Vec) -> Vec:
        r, p = self.r, self.p
        return (
            r[0][0] * local[0] + r[0][1] * local[1] + r[0][2] * local[2] + p[0],
            r[1][0] * local[0] + r[1][1] * local[1] + r[1][2] * local[2] + p[1],
            r[2][0] * local[0] + r[2][1] * local[1] + r[2][2] * local[2] + p[2],
        )

    def to_body(self, ground: Vec) -> Vec:
        r, p = self.r, self.p
        d = (ground[0] - p[0], ground[1] - p[1], ground[2] - p[2])
        return (
            r[0][0] * d[0] + r[1][0] * d[1] + r[2][0] * d[2],
            r[0][1] * d[0] + r[1][1] * d[1] + r[2][1] * d[2],
            r[0][2] * d[0] + r[1][2] * d[1] + r[2][2] * d[2],
        )


# --------------------------------------------------------------------------- vector helpers
# Transcendental functions (and ``** 2``) element by element through Python's math module, i.e.
# the C library the scalar code uses: numpy's own SIMD acos/atan2/pow differ from it in the last
# bit, which central-difference moment arms amplify by 1/(2 step) (~1e-11 m) -- enough to move an
# optimiser that uses the fitted surrogates to another local solution. sqrt and + - * / are IEEE
# exact in both.
_ACOS = np.frompyfunc(_w._acos, 1, 1)
_ATAN2 = np.frompyfunc(math.atan2, 2, 1)
_COS = np.frompyfunc(math.cos, 1, 1)
_SIN = np.frompyfunc(math.sin, 1, 1)
_POW2 = np.frompyfunc(lambda x: x**2, 1, 1)


def _libm(ufunc: np.ufunc, *args: Any) -> np.ndarray:
    return np.asarray(ufunc(*args), dtype=float)


def _pow2(x: Any) -> np.ndarray:
    return _libm(_POW2, x)


def _take(v: Vec, index: np.ndarray) -> Vec:
    return (v[0][index], v[1][index], v[2][index])


def _where(mask: np.ndarray, a: Vec, b: Vec) -> Vec:
    return (np.where(mask, a[0], b[0]), np.where(mask, a[1], b[1]), np.where(mask, a[2], b[2]))


def _put(target: Vec, mask: np.ndarray, value: Vec) -> None:
    """target[mask] = value (value already of the masked size)."""
    for t, v in zip(target, value):
        t[mask] = v


def _norm(a: Vec) -> Any:
    return np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _dist(a: Vec, b: Vec) -> Any:
    """paths._dist: its ``** 2`` is libm's pow (not always x * x to the last bit), so the same here."""
    return np.sqrt(_pow2(a[0] - b[0]) + _pow2(a[1] - b[1]) + _pow2(a[2] - b[2]))


def _unit_or_zero(a: Vec) -> tuple[Vec, Any]:
    mag = _norm(a)
    ok = mag >= _w._EPS
    inv = 1.0 / np.where(ok, mag, 1.0)
    return (np.where(ok, a[0] * inv, 0.0), np.where(ok, a[1] * inv, 0.0), np.where(ok, a[2] * inv, 0.0)), mag


def _unit(a: Vec) -> Vec:
    mag = _norm(a)
    zero = mag == 0.0
    safe = np.where(zero, 1.0, mag)
    return (np.where(zero, np.nan, a[0] / safe), np.where(zero, np.nan, a[1] / safe),
            np.where(zero, np.nan, a[2] / safe))


def _acos(x: Any) -> Any:
    return _libm(_ACOS, x)  # NaN outside [-1, 1], as the scalar helper


def _sign(x: Any) -> Any:
    return np.where(x >= 0.0, 1, -1)


def _closest_point_on_line(pt: Vec, line_pt: Vec, line: Vec) -> tuple[Vec, Any]:
    v1, mag = _unit_or_zero(_sub(pt, line_pt))
    v2, mag2 = _unit_or_zero(line)
    t = _dot(v1, v2) * mag
    closest = _axpy(line_pt, t, v2)
    nz = mag2 != 0.0
    return closest, np.where(nz, t / np.where(nz, mag2, 1.0), np.nan)


def _dist2_point_to_line(point: Vec, line_pt: Vec, line_dir: Vec) -> Any:
    d = _sub(line_pt, point)
    n = _unit(line_dir)
    return _dist2(d, _mul(_dot(d, n), n))


def _intersect_lines(p1: Vec, p2: Vec, p3: Vec, p4: Vec) -> tuple[Vec, Any, Vec, Any]:
    vec1, mag1 = _unit_or_zero(_sub(p2, p1))
    vec2, mag2 = _unit_or_zero(_sub(p4, p3))
    cross = _cross(vec1, vec2)
    denom = _dot(cross, cross)
    parallel = np.abs(denom) <= 2e-13
    safe = np.where(parallel, 1.0, denom)
    row0 = _sub(p3, p1)
    t = _det3(row0, vec1, cross) / safe
    p_int2 = _axpy(p3, t, vec2)
    s = _det3(row0, vec2, cross) / safe
    p_int1 = _axpy(p1, s, vec1)
    s = np.where(mag1 != 0.0, s / np.where(mag1 != 0.0, mag1, 1.0), np.nan)
    t = np.where(mag2 != 0.0, t / np.where(mag2 != 0.0, mag2, 1.0), np.nan)
    nan3 = (np.nan, np.nan, np.nan)
    return (_where(parallel, nan3, p_int1), np.where(parallel, np.nan, s),
            _where(parallel, nan3, p_int2), np.where(parallel, np.nan, t))


def _intersect_segment_plane(pt1: Vec, pt2: Vec, normal: Vec, d: Any) -> tuple[Vec, Any]:
    """(intersection, valid mask)."""
    vec = _sub(pt2, pt1)
    dotprod = _dot(vec, normal)
    ok = np.abs(dotprod) >= _w._LINE_EPSILON
    t = (-d - normal[0] * pt1[0] - normal[1] * pt1[1] - normal[2] * pt1[2]) / np.where(ok, dotprod, 1.0)
    ok = ok & ~(t < -_w._LINE_EPSILON) & ~(t > 1.0 + _w._LINE_EPSILON)
    return _axpy(pt1, t, vec), ok


def _rotate_z(angle: Any, v: Vec) -> Vec:
    """_rotate(_DN, angle, v): the axis is the unit z axis (k = (0, 0, 1) exactly)."""
    k = (0.0, 0.0, 1.0)
    c, s = _libm(_COS, angle), _libm(_SIN, angle)
    kxv = _cross(k, v)
    kdv = _dot(k, v)
    return (
        v[0] * c + kxv[0] * s + k[0] * kdv * (1.0 - c),
        v[1] * c + kxv[1] * s + k[1] * kdv * (1.0 - c),
        v[2] * c + kxv[2] * s + k[2] * kdv * (1.0 - c),
    )


_P0 = _w._P0
_DN = _w._DN


# --------------------------------------------------------------------------- cylinder
def _tangent_candidates(point: Vec, axis_point: Vec, radius: float) -> tuple[Vec, Vec, Any]:
    vv, dist_axis = _unit_or_zero(_sub(point, axis_point))
    sin_theta = radius / dist_axis
    dist = radius * sin_theta
    pp = _axpy(axis_point, dist, vv)
    dist = np.sqrt(radius * radius - dist * dist)
    uu = _cross(_DN, vv)
    return _axpy(pp, dist, uu), _axpy(pp, -dist, uu), dist_axis


def _cylinder_wrap(cyl: _w.WrapCylinder, p1: Vec, p2: Vec, single_wrap: bool
                   ) -> tuple[np.ndarray, Vec, Vec, np.ndarray]:
    """WrapCylinder::wrapLine in the wrap frame over n segments: code, r1, r2, length."""
    n = len(p1[0])
    radius = cyl.radius
    r_squared = radius * radius
    wrap_axis, wrap_sign = cyl.wrap_axis, cyl.wrap_sign
    constrained = wrap_sign != 0
    code = np.full(n, _w.WRAPPED)
    out_r1 = (np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan))
    out_r2 = (np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan))
    out_len = np.zeros(n)

    inside = (_dist2_point_to_line(p1, _P0, _DN) < r_squared) | (_dist2_point_to_line(p2, _P0, _DN) < r_squared)
    half = 0.5 * cyl.length
    near12, t12, near00, _ = _intersect_lines(p1, p2, (0.0, 0.0, -half), (0.0, 0.0, half))
    penetrates = (_dist2(near12, near00) < r_squared) & (t12 > 0.0) & (t12 < 1.0)
    alive = ~inside
    if not constrained:
        code = np.where(penetrates, _w.MANDATORY_WRAP, code)
        alive = alive & penetrates
    else:
        s1, s2 = _sign(p1[wrap_axis]), _sign(p2[wrap_axis])
        either = (s1 == wrap_sign) | (s2 == wrap_sign)
        opposite = (s1 != s2) & (_sign(near12[wrap_axis]) != wrap_sign)
        code = np.where(either & penetrates, _w.MANDATORY_WRAP, code)
        alive = alive & ~(either & ~penetrates & ~opposite)
    dead_code = np.where(inside, _w.INSIDE_RADIUS, _w.NO_WRAP)
    code = np.where(alive, code, dead_code)
    idx = np.flatnonzero(alive)
    if idx.size == 0:
        return code, out_r1, out_r2, out_len
    p1, p2 = _take(p1, idx), _take(p2, idx)
    near12 = _take(near12, idx)
    m = idx.size
    far_side_wrap = np.zeros(m, dtype=bool)
    long_wrap = np.zeros(m, dtype=bool)

    p11, _ = _closest_point_on_line(p1, _P0, _DN)
    p22, _ = _closest_point_on_line(p2, _P0, _DN)
    r1a, r1b, p11_dist = _tangent_candidates(p1, p11, radius)
    r2a, r2b, p22_dist = _tangent_candidates(p2, p22, radius)

    if constrained:
        r1am, r1bm = _sub(r1a, p11), _sub(r1b, p11)
        r2am, r2bm = _sub(r2a, p22), _sub(r2b, p22)
        alpha = _acos(_dot(r1am, r2bm) / (_norm(r1am) * _norm(r2bm)))
        beta = _acos(_dot(r1bm, r2am) / (_norm(r1bm) * _norm(r2am)))
        agb = alpha > beta
        on1a = _sign(r1a[wrap_axis]) == wrap_sign
        on1b = _sign(r1b[wrap_axis]) == wrap_sign
        on2a = _sign(r2a[wrap_axis]) == wrap_sign
        on2b = _sign(r2b[wrap_axis]) == wrap_sign
        both = on1a & on1b
        neither = ~on1a & ~on1b
        c2 = both & ~on2a
        c3 = on1a & ~on1b
        c6 = neither & ~on2a & on2b
        last = neither & ~on2a & ~on2b
        c7 = last & agb
        use_a = c2 | c3 | c6 | c7
        far_side_wrap = np.where(last, True, np.where(use_a, agb, ~agb))
        r1 = _where(use_a, r1a, r1b)
        r2 = _where(use_a, r2b, r2a)
        sum_musc = _add(_sub(r1, p1), _sub(r2, p2))
        sum_r = _add(_sub(r1, p11), _sub(r2, p22))
        long_wrap = _dot(sum_r, sum_musc) < 0.0
    else:
        r1am, _ = _unit_or_zero(_sub(r1a, p11))
        r1bm, _ = _unit_or_zero(_sub(r1b, p11))
        r2am, _ = _unit_or_zero(_sub(r2a, p22))
        r2bm, _ = _unit_or_zero(_sub(r2b, p22))
        dot1, dot2 = _dot(r1am, r2am), _dot(r1am, r2bm)
        dot3, dot4 = _dot(r1bm, r2am), _dot(r1bm, r2bm)
        k1 = (dot1 > dot2) & (dot1 > dot3) & (dot1 > dot4)
        k2 = ~k1 & (dot2 > dot3) & (dot2 > dot4)
        k3 = ~k1 & ~k2 & (dot3 > dot4)
        first_a = k1 | k2
        second_a = k1 | k3
        r1 = _where(first_a, r1a, r1b)
        r2 = _where(second_a, r2a, r2b)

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
    apex = _where(far_side_wrap != first_closer, apex1, apex2)

    uu, _ = _unit_or_zero(_sub(p1, apex))
    vv, _ = _unit_or_zero(_sub(p2, apex))
    plane_normal = _unit(_cross(uu, vv))
    d = -p1[0] * plane_normal[0] - p1[1] * plane_normal[1] - p1[2] * plane_normal[2]
    r1p, ok1 = _intersect_segment_plane(_axpy(r1, -10.0, _DN), _axpy(r1, 10.0, _DN), plane_normal, d)
    r2p, ok2 = _intersect_segment_plane(_axpy(r2, -10.0, _DN), _axpy(r2, 10.0, _DN), plane_normal, d)
    foot, _ = _closest_point_on_line(r1p, p11, p22)
    use1 = ok1 & (_dist2(foot, p22) < _dist2(p11, p22))
    foot, _ = _closest_point_on_line(r2p, p11, p22)
    use2 = ok2 & (_dist2(foot, p11) < _dist2(p22, p11))
    r1 = _where(use1, r1p, r1)
    r2 = _where(use2, r2p, r2)

    beyond = ((r1[2] < -half) | (r1[2] > half)) & ((r2[2] < -half) | (r2[2] > half))
    r1, r2, length = _cylinder_spiral(radius, p1, p2, r1, r2, long_wrap, single_wrap)
    code[idx[beyond]] = _w.NO_WRAP
    keep = ~beyond
    _put(out_r1, idx[keep], _take(r1, keep))
    _put(out_r2, idx[keep], _take(r2, keep))
    out_len[idx[keep]] = length[keep]
    return code, out_r1, out_r2, out_len


def _spiral_point(r1a: Vec, axial_vec: Vec, uu: Vec, sense: Any, t: Any, theta: Any, radius: float) -> Vec:
    radial = _rotate_z(sense * t * theta, uu)
    return (
        r1a[0] + radius * radial[0] + t * axial_vec[0],
        r1a[1] + radius * radial[1] + t * axial_vec[1],
        r1a[2] + radius * radial[2] + t * axial_vec[2],
    )


def _adjust_tangent_point(pt1: Vec, r1: Vec, w1: Vec) -> tuple[Vec, np.ndarray]:
    """(moved tangent point, moved mask) of WrapCylinder::_adjust_tangent_point."""
    pr_vec, _ = _unit_or_zero(_sub(r1, pt1))
    rw_vec, _ = _unit_or_zero(_sub(w1, r1))
    alpha = _acos(pr_vec[2])
    omega = _acos(rw_vec[2])
    moved = np.abs(alpha - omega) > _w._TANGENCY_THRESHOLD
    p1a, _ = _closest_point_on_line(pt1, r1, _DN)
    w1a, _ = _closest_point_on_line(w1, r1, _DN)
    _, _, p1aw1a_int, _ = _intersect_lines(pt1, w1, p1a, w1a)
    return _axpy(r1, 1.5, _sub(p1aw1a_int, r1)), moved


def _cylinder_spiral(radius: float, p1: Vec, p2: Vec, r1: Vec, r2: Vec, far_side_wrap: np.ndarray,
                     single_wrap: bool) -> tuple[Vec, Vec, np.ndarray]:
    """WrapCylinder::_make_spiral_path over n segments: final r1, r2 and helix length."""
    n = len(r1[0])
    r1 = tuple(np.array(c, dtype=float) for c in r1)
    r2 = tuple(np.array(c, dtype=float) for c in r2)
    out_len = np.zeros(n)
    sense_all = np.where(far_side_wrap, -1.0, 1.0)
    active = np.arange(n)
    iterations = 0  # every active segment has made the same number of iterations
    while active.size:
        c1, c2 = _take(r1, active), _take(r2, active)
        a_p1, a_p2 = _take(p1, active), _take(p2, active)
        far = far_side_wrap[active]
        sense = sense_all[active]
        r1a, _ = _closest_point_on_line(c1, _P0, _DN)
        r2a, _ = _closest_point_on_line(c2, _P0, _DN)
        axial_vec = _sub(r2a, r1a)
        axial_dist = _norm(axial_vec)
        uu = _mul(1.0 / radius, _sub(c1, r1a))
        vv = _mul(1.0 / radius, _sub(c2, r2a))
        theta = _libm(_ATAN2, _cross(uu, vv)[2], _dot(uu, vv))
        theta = np.where(far, 2.0 * math.pi - theta, theta)
        x = radius * theta
        length = np.sqrt(x * x + axial_dist * axial_dist)
        out_len[active] = length
        if single_wrap or iterations >= _w._MAX_ITERATIONS:
            break
        with np.errstate(invalid="ignore"):
            segments = np.where(length == length, np.trunc(length / _w._SEGMENT), 1.0)
        segments = np.maximum(segments, 1.0)
        go = segments >= 2
        if not go.all():
            keep = np.flatnonzero(go)
            active = active[keep]
            if not active.size:
                break
            c1, c2, a_p1, a_p2 = _take(c1, keep), _take(c2, keep), _take(a_p1, keep), _take(a_p2, keep)
            sense, theta, segments = sense[keep], theta[keep], segments[keep]
            r1a, axial_vec, uu = _take(r1a, keep), _take(axial_vec, keep), _take(uu, keep)
        t = 1.0 / segments
        w1 = _spiral_point(r1a, axial_vec, uu, sense, t, theta, radius)
        new_r1, moved1 = _adjust_tangent_point(a_p1, c1, w1)
        r1a = _where(moved1, _add(r1a, _sub(new_r1, c1)), r1a)
        c1 = _where(moved1, new_r1, c1)
        w2 = _spiral_point(r1a, axial_vec, uu, sense, 1.0 - t, theta, radius)
        new_r2, moved2 = _adjust_tangent_point(a_p2, c2, w2)
        c2 = _where(moved2, new_r2, c2)
        _put(r1, active, c1)
        _put(r2, active, c2)
        active = active[moved1 | moved2]
        iterations += 1
    return r1, r2, out_len


def wrap_lines(obj: _w.WrapObject, p1_body: Vec, p2_body: Vec, *, single_wrap: bool
               ) -> tuple[np.ndarray, Vec, Vec, np.ndarray]:
    """:func:`gaitflow.muscles.wrapping.wrap_line` over n segments (body frame in and out):
    codes (n,), tangent points r1, r2 (NaN where not wrapped) and surface lengths (n,)."""
    n = len(p1_body[0])
    rot, tr = obj.rotation, obj.translation
    if not isinstance(obj, _w.WrapCylinder):
        codes = np.zeros(n, dtype=int)
        r1 = (np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan))
        r2 = (np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan))
        lengths = np.zeros(n)
        for k in range(n):
            wr = _w.wrap_line(obj, tuple(float(c[k]) for c in p1_body), tuple(float(c[k]) for c in p2_body),
                              single_wrap=single_wrap)
            codes[k] = wr.code
            if wr.code > _w.NO_WRAP and wr.r1 is not None:
                for j in range(3):
                    r1[j][k], r2[j][k] = wr.r1[j], wr.r2[j]
                lengths[k] = wr.length
        return codes, r1, r2, lengths
    d1 = (p1_body[0] - tr[0], p1_body[1] - tr[1], p1_body[2] - tr[2])
    d2 = (p2_body[0] - tr[0], p2_body[1] - tr[1], p2_body[2] - tr[2])
    rt = rot.T.tolist()
    q1 = (_dot(rt[0], d1), _dot(rt[1], d1), _dot(rt[2], d1))
    q2 = (_dot(rt[0], d2), _dot(rt[1], d2), _dot(rt[2], d2))
    with np.errstate(all="ignore"):
        codes, r1, r2, lengths = _cylinder_wrap(obj, q1, q2, single_wrap)
    r = rot.tolist()

    def to_body(p: Vec) -> Vec:
        return (_dot(r[0], p) + tr[0], _dot(r[1], p) + tr[1], _dot(r[2], p) + tr[2])

    return codes, to_body(r1), to_body(r2), lengths


# --------------------------------------------------------------------------- path structure
class _Node:
    """A path node over a group: a path point or a tangent point (``ground`` arrays)."""

    __slots__ = ("point", "ground", "wrap", "pathwrap", "second", "wrap_length")

    def __init__(self, ground: Vec, point: int | None = None, wrap: str | None = None,
                 pathwrap: int | None = None, second: bool = False, wrap_length: Any = 0.0) -> None:
        self.point = point
        self.ground = ground
        self.wrap = wrap
        self.pathwrap = pathwrap
        self.second = second
        self.wrap_length = wrap_length

    def take(self, index: np.ndarray) -> _Node:
        wl = self.wrap_length[index] if isinstance(self.wrap_length, np.ndarray) else self.wrap_length
        return _Node(_take(self.ground, index), self.point, self.wrap, self.pathwrap, self.second, wl)


class _Group:
    """Evaluations sharing one path structure, and their state in applyWrapObjects."""

    def __init__(self, index: np.ndarray, active: tuple[bool, ...], nodes: list[_Node], frames: dict[str, _Frame],
                 cache: dict[tuple[int, bool], Vec] | None, n_wraps: int) -> None:
        self.index = index
        self.active = active
        self.nodes = nodes
        self.frames = frames
        self.cache = cache
        self.order = list(range(n_wraps))
        self.result = [np.zeros(len(index), dtype=int) for _ in range(n_wraps)]
        self.last_length = np.full(len(index), math.inf)
        self.stopped = False

    def take(self, sel: np.ndarray) -> _Group:
        """The sub-group of rows ``sel`` (boolean mask or indices)."""
        g = _Group.__new__(_Group)
        g.index = self.index[sel]
        g.active = self.active
        g.nodes = [node.take(sel) for node in self.nodes]
        g.frames = {b: f.take(sel) for b, f in self.frames.items()}
        g.cache = None if self.cache is None else {k: _take(v, sel) for k, v in self.cache.items()}
        g.order = list(self.order)
        g.result = [r[sel] for r in self.result]
        g.last_length = self.last_length[sel]
        g.stopped = self.stopped
        return g

    def position(self, node: _Node) -> Vec:
        """_Positions.of: OpenSim's stale cached positions of tangent points."""
        if node.pathwrap is None or self.cache is None:
            return node.ground
        return self.cache.setdefault((node.pathwrap, node.second), node.ground)

    def length(self) -> np.ndarray:
        total = np.zeros(len(self.index))
        for a, b in zip(self.nodes[:-1], self.nodes[1:]):
            if a.wrap is not None and b.wrap is not None and a.wrap == b.wrap:
                total = total + b.wrap_length
            else:
                total = total + _dist(self.position(a), self.position(b))
        return total

    def remove_wrap_points(self, pathwrap: int) -> None:
        for j, node in enumerate(self.nodes):
            if node.pathwrap == pathwrap and not node.second:
                del self.nodes[j : j + 2]
                return


def _split(group: _Group, labels: np.ndarray) -> list[tuple[Any, _Group]]:
    values = np.unique(labels)
    if len(values) == 1:
        return [(values[0], group)]
    return [(v, group.take(labels == v)) for v in values]


def _wrap_step(path: MusclePath, wraps: Mapping[str, object], g: _Group, i: int) -> list[_Group]:
    """Step i of one pass of GeometryPath::applyWrapObjects on group g (may split it)."""
    n_points = len(path.points)
    single = len(path.wraps) == 1
    g.result[i][:] = _w.NO_WRAP
    k = g.order[i]
    ws = path.wraps[k]
    wo = _wrap_object(wraps, ws.wrap_object, path.muscle)
    g.remove_wrap_points(k)
    if not wo.active:
        return [g]
    wrap_start = 0 if ws.range[0] < 1 else ws.range[0] - 1
    wrap_end = n_points - 1 if ws.range[1] < 1 else ws.range[1] - 1
    jfwd = next((j for j in range(wrap_start, wrap_end + 1) if g.active[j]), None)
    jrev = next((j for j in range(wrap_end, wrap_start - 1, -1) if g.active[j]), None)
    if jfwd is None or jrev is None:
        g.stopped = True
        return [g]
    start = end = -1
    for j, node in enumerate(g.nodes):
        if node.point == jfwd:
            start = j
        if node.point == jrev:
            end = j
    if start == -1 or end == -1:
        g.stopped = True
        return [g]
    frame = g.frames[wo.body]
    n = len(g.index)
    best_at = np.full(n, -1)
    best_r1 = (np.zeros(n), np.zeros(n), np.zeros(n))
    best_r2 = (np.zeros(n), np.zeros(n), np.zeros(n))
    best_len = np.zeros(n)
    min_change = np.full(n, math.inf)
    live = np.arange(n)
    for pt1 in range(start, end):
        a, b = g.nodes[pt1], g.nodes[pt1 + 1]
        if a.wrap is not None and b.wrap is not None and a.wrap == b.wrap:
            continue
        if not live.size:
            break
        pa, pb = g.position(a), g.position(b)  # (only read where wrapped; caching is order-free, see module)
        sub = frame.take(live) if live.size < n else frame
        ga = _take(a.ground, live) if live.size < n else a.ground
        gb = _take(b.ground, live) if live.size < n else b.ground
        q1 = sub.to_body(ga)
        q2 = sub.to_body(gb)
        codes, r1, r2, wlen = wrap_lines(wo, q1, q2, single_wrap=single)
        g.result[i][live] = codes
        mandatory = codes == _w.MANDATORY_WRAP
        wrapped = codes == _w.WRAPPED
        g1 = sub.to_ground(r1)
        g2 = sub.to_ground(r2)
        if live.size < n:
            pa, pb = _take(pa, live), _take(pb, live)
        with np.errstate(invalid="ignore"):
            change = _dist(pa, pb)
            change = _dist(pa, g1) + wlen + _dist(pb, g2) - change
            better = wrapped & (change < min_change[live])
        take = mandatory | better
        rows = live[take]
        best_at[rows] = pt1 + 1
        _put(best_r1, rows, _take(r1, take))
        _put(best_r2, rows, _take(r2, take))
        best_len[rows] = wlen[take]
        min_change[live[better]] = change[better]
        live = live[~mandatory]
    out = []
    for at, sub_group in _split(g, best_at):
        if at >= 0:
            sel = best_at == at
            frame_s = sub_group.frames[wo.body]
            r1, r2, wl = _take(best_r1, sel), _take(best_r2, sel), best_len[sel]
            first = _Node(frame_s.to_ground(r1), wrap=ws.wrap_object, pathwrap=k)
            second = _Node(frame_s.to_ground(r2), wrap=ws.wrap_object, pathwrap=k, second=True, wrap_length=wl)
            sub_group.nodes[at:at] = [first, second]
        out.append(sub_group)
    return out


def _local_locations(path: MusclePath, poses: BatchPoses) -> list[Vec]:
    n = poses.n
    out: list[Vec] = []
    for p in path.points:
        if isinstance(p, MovingPathPoint):
            comps = []
            for fn, coord, rng in ((p.x, p.x_coordinate, p.x_range), (p.y, p.y_coordinate, p.y_range),
                                   (p.z, p.z_coordinate, p.z_range)):
                if fn is None:
                    comps.append(np.zeros(n))
                elif coord is None:
                    comps.append(np.full(n, float(fn(0.0))))
                else:
                    q = _values(poses, coord, path.muscle)
                    if rng is not None:
                        q = np.minimum(np.maximum(q, rng[0]), rng[1])
                    comps.append(np.asarray(fn(np.asarray(q, dtype=float)), dtype=float).reshape(n))
            out.append(tuple(comps))
        else:
            loc = p.location
            out.append((float(loc[0]), float(loc[1]), float(loc[2])))
    return out


def _values(poses: BatchPoses, name: str, muscle: str) -> np.ndarray:
    try:
        return np.asarray(poses.values[name], dtype=float)
    except KeyError:
        raise KeyError(f"the path of muscle {muscle!r} depends on coordinate {name!r}, which was not given") from None


def path_lengths(path: MusclePath, wraps: Mapping[str, object], poses: BatchPoses, *,
                 rows: np.ndarray | None = None, opensim_cache: bool = True) -> np.ndarray:
    """Musculotendon length (m) of ``path`` at each of the n evaluations of ``poses`` (or at
    its ``rows``): :func:`gaitflow.muscles.paths.path_length` over arrays (same rules, same
    results)."""
    if rows is not None:
        poses = _Subset(poses, np.asarray(rows))
    n = poses.n
    lengths = np.zeros(n)
    if n == 0:
        return lengths
    bodies = {p.body for p in path.points}
    for ws in path.wraps:
        bodies.add(_wrap_object(wraps, ws.wrap_object, path.muscle).body)
    frames = {b: _Frame(None if b == GROUND else poses.rotations[b], None if b == GROUND else poses.translations[b], n)
              for b in bodies}
    active = np.ones((n, len(path.points)), dtype=bool)
    for j, p in enumerate(path.points):
        if isinstance(p, ConditionalPathPoint):
            q = _values(poses, p.coordinate, path.muscle)
            active[:, j] = (p.range[0] - CONDITIONAL_TOLERANCE <= q) & (q <= p.range[1] + CONDITIONAL_TOLERANCE)
    local = _local_locations(path, poses)
    ground = [frames[p.body].to_ground(local[j]) for j, p in enumerate(path.points)]
    ground = [tuple(np.broadcast_to(c, (n,)).astype(float) for c in g) for g in ground]
    patterns, inverse = np.unique(active, axis=0, return_inverse=True)
    inverse = np.asarray(inverse).reshape(-1)
    n_wraps = len(path.wraps)
    groups = []
    for u, pattern in enumerate(patterns):
        rows = np.flatnonzero(inverse == u)
        nodes = [_Node(_take(ground[j], rows), point=j) for j in range(len(path.points)) if pattern[j]]
        groups.append(_Group(rows, tuple(bool(a) for a in pattern), nodes,
                             {b: f.take(rows) for b, f in frames.items()}, {} if opensim_cache else None, n_wraps))
    done: list[_Group] = []
    if n_wraps:
        for kk in range(1 if n_wraps < 2 else _MAX_PASSES):
            for i in range(n_wraps):
                stepped: list[_Group] = []
                for g in groups:
                    stepped.extend(_wrap_step(path, wraps, g, i))
                groups = []
                for g in stepped:
                    (done if g.stopped else groups).append(g)
            following: list[_Group] = []
            for g in groups:
                length = g.length()
                converged = np.abs(length - g.last_length) < _CONVERGED
                g.last_length = length
                for flag, sub in _split(g, converged):
                    if flag:
                        done.append(sub)
                        continue
                    if kk == 0 and n_wraps > 1:
                        swap = (sub.result[0] == _w.NO_WRAP) & (sub.result[1] == _w.INSIDE_RADIUS)
                        for s, part in _split(sub, swap):
                            if s:
                                part.order[0], part.order[1] = 1, 0
                                part.remove_wrap_points(0)
                            following.append(part)
                    else:
                        following.append(sub)
            groups = following
            if not groups:
                break
    done.extend(groups)
    for g in done:
        lengths[g.index] = g.length()
    return lengths
