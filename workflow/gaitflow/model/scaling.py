"""Model scaling as OpenSim 4's Scale tool does it (bodies, joints, markers), and anthropometric factors.

**Scale factors** (OpenSim ``ModelScaler``):

* *measurements* (:func:`measurement_scale_factors`): for each applied measurement, the mean
  over marker pairs of (experimental distance / model distance). The experimental distance of
  a pair is its mean over the frames ``MarkerData::findFrameRange`` selects in the time range
  (from the last frame at or before the start time to the first frame at or after the end
  time); the model distance is taken in the default pose. The factor *replaces* the listed
  axes of the listed bodies; later measurements override earlier ones; bodies a measurement
  names but the model lacks are ignored (as OpenSim does). Bodies no measurement names keep 1.
* *manualScale* (:func:`scale_factors_from_setup`): a ScaleSet entry replaces the body's
  three factors. The setup's ``scaling_order`` says which comes first.

**Applying them** (:func:`scale_model`; ``Model::scale`` and each component's
``extendScale``; every rule below was checked against OpenSim 4.6's output models in
``tests/unit/model/test_scaling.py``, except the sphere, ellipsoid and torus wrap-object rules,
which are read from OpenSim's source only, none of the shipped models having such objects):

* body: mass centre ``com * s`` (elementwise);
* body mass and inertia (``Body::scaleInertialProperties``): with ``preserve_mass_distribution``
  the mass is left alone, otherwise it is multiplied by ``|sx sy sz|``. If the (new) mass is
  <= eps the inertia becomes zero. With equal factors (``SimTK::isNumericallyEqual``, relative
  tolerance eps^(7/8)) the inertia is multiplied by ``s^2`` (and by the mass factor when the
  mass is scaled). Otherwise OpenSim models the body as a cylinder along the axis of the
  smallest principal moment among the diagonal entries, ``a``: radius^2 = 2 I_aa / m,
  length^2 = 12 (I_bb - m r^2 / 4) / m (b = the first other axis), length scaled by s_a and
  r^2 by the product of the two other factors; the diagonal becomes
  ``I_aa = m' r'^2 / 2`` and ``I_bb = I_cc = m' (L'^2/12 + r'^2/4)`` with the new mass m', and
  each product of inertia I_ij is multiplied by s_i s_j (and the mass factor);
* total mass (``Model::scale``): if a subject mass is given, every body's mass and inertia are
  then multiplied by ``mass / total mass``;
* joints: the parent frame's translation is multiplied by the parent body's factors, the child
  frame's by the child body's (``PhysicalOffsetFrame``); orientations are unchanged. In a
  ``CustomJoint`` each translation axis whose function is not exactly ``LinearFunction(1, 0)``
  (a constant, a spline of the knee angle, ...) is multiplied by ``|axis| . s_parent``
  (``SpatialTransform::scale``: an existing ``MultiplierFunction`` has its scale multiplied,
  any other function is wrapped in one). Other joint types are not scaled;
* markers (``Station``): ``location * s`` of their body;
* contact geometry (spheres, half spaces) is *not* scaled: OpenSim 4.6's ScaleTool leaves its
  location and radius as they are (``scale_model(..., scale_contact_geometry=True)`` scales
  the locations by the body's factors for those who want it);
* wrap objects (:func:`gaitflow.muscles.scaling.scale_wrap_objects`): translation ``* s``;
  cylinder radius times the mean of ``|R e_x * s|`` and ``|R e_y * s|``, length times
  ``|R e_z * s|`` (R the wrap frame in the body); sphere radius times ``mean(s)``; ellipsoid
  dimension i times ``|R e_i * s|``; torus radii times the cylinder's radius factor;
* path points (:func:`gaitflow.muscles.scaling.scale_paths`): ``location * s``; a MovingPathPoint's x/y/z functions that
  have a coordinate are multiplied by s_x/s_y/s_z (``MultiplierFunction``);
* muscles (``Muscle::extendPostScale``, :func:`gaitflow.muscles.scaling.scale_muscles`): optimal fiber length and tendon
  slack length times (musculotendon length of the scaled model in its default pose) /
  (length of the generic model in its default pose); max isometric force unchanged;
* ground is never scaled; coordinate ranges and defaults are unchanged.

**Anthropometric factors** (:func:`anthropometric_scale_factors`) are documented there. The
muscle rules (paths, wrap objects, fibre and tendon lengths, strength from Handsfield et al.
2014) live in :mod:`gaitflow.muscles.scaling`, above this module (muscles import model, never
the other way).
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from copy import deepcopy
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from gaitflow.errors import DataError, ModelError
from gaitflow.io.files import parse_xml, xml_numbers
from gaitflow.io.trc import MarkerTrajectories
from gaitflow.model.functions import Function, LinearFunction, MultiplierFunction
from gaitflow.model.osim import GROUND, Axis, Body, OsimModel

__all__ = [
    "Measurement",
    "MeasurementSet",
    "anthropometric_scale_factors",
    "default_pose",
    "measurement_factors",
    "measurement_scale_factors",
    "multiply_function",
    "read_scale_setup",
    "scale_factors_from_setup",
    "scale_model",
    "scale_inertia",
]

_EPS = float(np.finfo(float).eps)  # SimTK::Eps
_SIGNIFICANT = _EPS**0.875  # SimTK default tolerance of isNumericallyEqual


# --------------------------------------------------------------------------------------------
# measurement set and setup file
# --------------------------------------------------------------------------------------------


@dataclass
class Measurement:
    """One OpenSim Measurement: marker pairs whose distance ratio scales ``bodies``
    (body -> axes, e.g. ``"X Y Z"`` or ``"Y"``)."""

    name: str
    marker_pairs: list[tuple[str, str]]
    bodies: dict[str, str]
    apply: bool = True

    def axes(self, body: str) -> list[int]:
        """Indices (0, 1, 2) of the axes this measurement scales on ``body`` (x/y/z, any case)."""
        return [{"x": 0, "y": 1, "z": 2}[a.lower()] for a in self.bodies.get(body, "").split()
                if a.lower() in ("x", "y", "z")]


@dataclass
class MeasurementSet:
    measurements: dict[str, Measurement] = field(default_factory=dict)


def _text(element: ET.Element | None, default: str | None = None) -> str | None:
    if element is None or element.text is None:
        return default
    return element.text.strip()


def _bool(element: ET.Element | None, default: bool) -> bool:
    text = _text(element)
    if not text:
        return default
    return text.lower() in ("true", "1", "yes")


def _numbers(element: ET.Element | None, n: int | None, what: str, path: Path) -> list[float] | None:
    return xml_numbers(element, n, what, path, key=what)


def _inline_or_file(element: ET.Element | None, tag: str, directory: Path,
                    path: Path) -> tuple[ET.Element | None, Path]:
    """OpenSim lets a set be given inline or as ``<Tag file="other.xml"/>``."""
    if element is None:
        return None, path
    ref = element.get("file")
    if ref and ref != "Unassigned":
        other = (directory / ref) if not Path(ref).is_absolute() else Path(ref)
        return parse_xml(other, tag, f"an OpenSim {tag} file"), other
    return element, path


def _file(text: str | None, directory: Path) -> Path | None:
    if text is None or text == "" or text == "Unassigned":
        return None
    p = Path(text)
    return p if p.is_absolute() else directory / p


def _read_measurements(element: ET.Element | None, path: Path) -> MeasurementSet:
    out = MeasurementSet()
    if element is None:
        return out
    for m in element.findall("./objects/Measurement"):
        name = m.get("name", "")
        pairs = []
        for pair in m.findall("./MarkerPairSet/objects/MarkerPair"):
            names = (_text(pair.find("markers"), "") or "").split()
            if len(names) != 2:
                raise DataError(f"measurement {name!r}: a MarkerPair names {len(names)} markers "
                                f"({names}), expected 2", path=path, key=name)
            pairs.append((names[0], names[1]))
        bodies = {}
        for bs in m.findall("./BodyScaleSet/objects/BodyScale"):
            bodies[bs.get("name", "")] = " ".join((_text(bs.find("axes"), "") or "").split())
        if name in out.measurements:
            raise DataError(f"two measurements are named {name!r}", path=path, key=name)
        out.measurements[name] = Measurement(name, pairs, bodies, _bool(m.find("apply"), True))
    return out


def read_scale_setup(path: str | Path) -> tuple[MeasurementSet, dict[str, Any]]:
    """Read an OpenSim ScaleTool setup file (the 20302-era format with whitespace-padded values,
    or OpenSim 4.x). Returns the measurement set and a settings dict:

    ``name``; ``mass`` (kg, None when unset/-1); ``height`` (m, None when unset; the file states
    mm, values above 10 are read as mm and divided by 1000, smaller ones taken as m) and
    ``height_in_file``; ``age``; ``model_file``, ``marker_set_file`` (GenericModelMaker);
    ``model_scaler_apply``; ``scaling_order`` (list of 'measurements'/'manualScale');
    ``scale_set`` (body -> (3,) manual factors of the applied entries); ``marker_file``;
    ``time_range`` ((start, end) s; OpenSim's default (-1, -1) when absent);
    ``preserve_mass_distribution``; ``output_model_file``, ``output_scale_file``;
    ``marker_placer``: dict of ``apply``, ``marker_file``, ``time_range``, ``coordinate_file``,
    ``max_marker_movement``, ``output_model_file``, ``output_motion_file``,
    ``output_marker_file``, ``marker_weights`` (applied IKMarkerTasks: name -> weight) and
    ``coordinate_tasks`` (name -> dict of weight, value_type, value).
    File names are resolved relative to the setup file's folder (as OpenSim does); 'Unassigned'
    becomes None. Sets given as ``<MeasurementSet file="...">`` are read from that file.
    """
    path = Path(path)
    root = parse_xml(path, "ScaleTool", "an OpenSim ScaleTool setup file")
    directory = path.parent
    settings: dict[str, Any] = {"name": root.get("name", "")}

    mass = _numbers(root.find("mass"), 1, "mass", path)
    settings["mass"] = mass[0] if mass and mass[0] > 0 else None
    height = _numbers(root.find("height"), 1, "height", path)
    settings["height_in_file"] = height[0] if height else None
    if height and height[0] > 0:
        settings["height"] = height[0] / 1000.0 if height[0] > 10 else height[0]
    else:
        settings["height"] = None
    age = _numbers(root.find("age"), 1, "age", path)
    settings["age"] = age[0] if age and age[0] > 0 else None
    settings["notes"] = _text(root.find("notes"))

    maker = root.find("GenericModelMaker")
    settings["model_file"] = _file(_text(maker.find("model_file")) if maker is not None else None, directory)
    settings["marker_set_file"] = _file(_text(maker.find("marker_set_file")) if maker is not None else None, directory)

    scaler = root.find("ModelScaler")
    measurements = MeasurementSet()
    settings.update(model_scaler_apply=False, scaling_order=[], scale_set={}, marker_file=None,
                    time_range=(-1.0, -1.0), preserve_mass_distribution=False,
                    output_model_file=None, output_scale_file=None)
    if scaler is not None:
        settings["model_scaler_apply"] = _bool(scaler.find("apply"), True)
        order = (_text(scaler.find("scaling_order"), "") or "").split()
        bad = [o for o in order if o not in ("measurements", "manualScale")]
        if bad:
            raise DataError(f"scaling_order has {bad}; expected 'measurements' and/or 'manualScale'",
                            path=path, key="scaling_order")
        settings["scaling_order"] = order
        mset, mpath = _inline_or_file(scaler.find("MeasurementSet"), "MeasurementSet", directory, path)
        measurements = _read_measurements(mset, mpath)
        sset, spath = _inline_or_file(scaler.find("ScaleSet"), "ScaleSet", directory, path)
        if sset is not None:
            for sc in sset.findall("./objects/Scale"):
                segment = _text(sc.find("segment"), "") or ""
                values = _numbers(sc.find("scales"), 3, f"scales of segment {segment!r}", spath)
                if values is None:
                    raise DataError(f"Scale of segment {segment!r} has no <scales>", path=spath, key=segment)
                if _bool(sc.find("apply"), True):
                    settings["scale_set"][segment] = np.array(values)
        settings["marker_file"] = _file(_text(scaler.find("marker_file")), directory)
        tr = _numbers(scaler.find("time_range"), 2, "ModelScaler time_range", path)
        if tr is not None:
            settings["time_range"] = (tr[0], tr[1])
        settings["preserve_mass_distribution"] = _bool(scaler.find("preserve_mass_distribution"), False)
        settings["output_model_file"] = _file(_text(scaler.find("output_model_file")), directory)
        settings["output_scale_file"] = _file(_text(scaler.find("output_scale_file")), directory)

    placer = root.find("MarkerPlacer")
    mp: dict[str, Any] = {"apply": False, "marker_file": None, "time_range": (-1.0, -1.0),
                          "coordinate_file": None, "max_marker_movement": None,
                          "output_model_file": None, "output_motion_file": None,
                          "output_marker_file": None, "marker_weights": {}, "coordinate_tasks": {}}
    if placer is not None:
        mp["apply"] = _bool(placer.find("apply"), True)
        for key in ("marker_file", "coordinate_file", "output_model_file", "output_motion_file",
                    "output_marker_file"):
            mp[key] = _file(_text(placer.find(key)), directory)
        tr = _numbers(placer.find("time_range"), 2, "MarkerPlacer time_range", path)
        if tr is not None:
            mp["time_range"] = (tr[0], tr[1])
        mm = _numbers(placer.find("max_marker_movement"), 1, "max_marker_movement", path)
        mp["max_marker_movement"] = mm[0] if mm and mm[0] >= 0 else None
        tasks, tpath = _inline_or_file(placer.find("IKTaskSet"), "IKTaskSet", directory, path)
        if tasks is not None:
            for t in tasks.iter("IKMarkerTask"):
                if _bool(t.find("apply"), True):
                    w = _numbers(t.find("weight"), 1, f"weight of IKMarkerTask {t.get('name')!r}", tpath)
                    mp["marker_weights"][t.get("name", "")] = w[0] if w else 1.0
            for t in tasks.iter("IKCoordinateTask"):
                if _bool(t.find("apply"), True):
                    name = t.get("name", "")
                    w = _numbers(t.find("weight"), 1, f"weight of IKCoordinateTask {name!r}", tpath)
                    v = _numbers(t.find("value"), 1, f"value of IKCoordinateTask {name!r}", tpath)
                    mp["coordinate_tasks"][name] = {
                        "weight": w[0] if w else 1.0,
                        "value_type": _text(t.find("value_type"), "default_value"),
                        "value": v[0] if v else 0.0,
                    }
    settings["marker_placer"] = mp
    return measurements, settings


# --------------------------------------------------------------------------------------------
# poses
# --------------------------------------------------------------------------------------------


def default_pose(model: OsimModel) -> tuple[Any, dict[str, float]]:
    """(pose, coordinate values) of the model's default configuration: ``pose(body)`` gives
    (R, p) of the body frame in ground (the :data:`gaitflow.muscles.paths.BodyPose` form)."""
    pm = model.pin_model
    data = pm.createData()
    q = model.default_q()
    pin.framesForwardKinematics(pm, data, model.q_pin(q))
    poses = {GROUND: (np.eye(3), np.zeros(3))}
    for b in model.bodies:
        f = data.oMf[pm.getFrameId(b, pin.BODY)]
        poses[b] = (f.rotation.copy(), f.translation.copy())
    return poses.__getitem__, model.coordinate_values(q)


def _marker_positions(model: OsimModel, names: Sequence[str]) -> dict[str, np.ndarray]:
    """Ground positions (m) of markers in the default pose."""
    pose, _ = default_pose(model)
    out = {}
    for n in names:
        m = model.markers[n]
        r, p = pose(m.body)
        out[n] = r @ np.asarray(m.location, dtype=float) + p
    return out


# --------------------------------------------------------------------------------------------
# scale factors from measurements
# --------------------------------------------------------------------------------------------


def _frame_range(time: np.ndarray, t0: float, t1: float) -> tuple[int, int]:
    """OpenSim's MarkerData::findFrameRange (inclusive indices)."""
    n = len(time)
    if t0 > t1:
        raise DataError(f"time range start {t0} s is after its end {t1} s", key="time_range")
    start, end = 0, n - 1
    for i in range(n - 1, -1, -1):
        if time[i] <= t0:
            start = i
            break
    for i in range(start, n):
        if time[i] >= t1:
            end = i
            break
    return start, end


def measurement_factors(model: OsimModel, static: MarkerTrajectories, measurements: MeasurementSet,
                        time_range: Sequence[float] | None = None, *, on_missing: str = "error") -> dict[str, float]:
    """Scale factor of every applied measurement (see the module docstring).

    ``time_range`` (s): frames as OpenSim selects them; None uses every frame (OpenSim's own
    default (-1, -1) would take the first frame only; pass the setup's ``time_range`` to
    reproduce a setup exactly). A marker of a pair that the static trial lacks (or that is
    missing in a selected frame) is a :class:`DataError`, one the model lacks a
    :class:`ModelError`, both naming the marker and the measurement; with
    ``on_missing="skip"`` such a measurement is left out with a warning instead, as OpenSim
    does. Measurements without marker pairs are left out (OpenSim returns NaN for them).
    """
    if on_missing not in ("error", "skip"):
        raise ValueError(f"on_missing must be 'error' or 'skip', got {on_missing!r}")
    if static.n_frames == 0:
        raise DataError("the static trial has no frames", path=static.source)
    if time_range is None:
        start, end = 0, static.n_frames - 1
    else:
        start, end = _frame_range(static.time, float(time_range[0]), float(time_range[1]))
    index = {n: k for k, n in enumerate(static.names)}
    needed = sorted({n for m in measurements.measurements.values() if m.apply for pair in m.marker_pairs
                     for n in pair if n in model.markers})
    model_points = _marker_positions(model, needed)
    out: dict[str, float] = {}
    for m in measurements.measurements.values():
        if not m.apply or not m.marker_pairs:
            continue
        ratios = []
        problem: Exception | None = None
        for a, b in m.marker_pairs:
            for name in (a, b):
                if name not in model.markers:
                    problem = ModelError(f"marker {name!r} of measurement {m.name!r} is not on the model")
                    break
                if name not in index:
                    problem = DataError(f"marker {name!r} of measurement {m.name!r} is not in the static trial",
                                        path=static.source, key=m.name)
                    break
            if problem is not None:
                break
            pa = static.positions[start:end + 1, index[a]]
            pb = static.positions[start:end + 1, index[b]]
            d = np.linalg.norm(pb - pa, axis=1)
            if not np.all(np.isfinite(d)):
                gap = a if not np.all(np.isfinite(pa)) else b
                problem = DataError(
                    f"marker {gap!r} of measurement {m.name!r} is missing in frames of the time range "
                    f"{static.time[start]:g}-{static.time[end]:g} s", path=static.source, key=m.name)
                break
            model_length = float(np.linalg.norm(model_points[a] - model_points[b]))
            if model_length == 0.0:
                raise ModelError(f"markers {a!r} and {b!r} of measurement {m.name!r} coincide on the model")
            ratios.append(float(np.mean(d)) / model_length)
        if problem is not None:
            if on_missing == "error":
                raise problem
            warnings.warn(f"{problem}; measurement {m.name!r} not used", stacklevel=2)
            continue
        out[m.name] = float(np.sum(ratios) / len(ratios))
    return out


def _unit_factors(model: OsimModel) -> dict[str, np.ndarray]:
    return {b: np.ones(3) for b in model.bodies}


def _apply_measurements(model: OsimModel, factors: dict[str, np.ndarray], measurements: MeasurementSet,
                        values: Mapping[str, float]) -> None:
    for m in measurements.measurements.values():
        if m.name not in values:
            continue
        for body in m.bodies:
            if body not in factors:
                if body != GROUND:
                    warnings.warn(f"measurement {m.name!r} scales body {body!r}, which the model does not "
                                  "have (ignored, as OpenSim does)", stacklevel=3)
                continue
            for axis in m.axes(body):
                factors[body][axis] = values[m.name]


def measurement_scale_factors(model: OsimModel, static: MarkerTrajectories, measurements: MeasurementSet,
                              time_range: Sequence[float] | None = None, *,
                              on_missing: str = "error") -> dict[str, np.ndarray]:
    """Body -> (sx, sy, sz) from the measurements (OpenSim's 'measurements' step; see
    :func:`measurement_factors` for the factor of a measurement and the error rules).
    Every body of the model is in the result; unmeasured ones are (1, 1, 1)."""
    values = measurement_factors(model, static, measurements, time_range, on_missing=on_missing)
    factors = _unit_factors(model)
    _apply_measurements(model, factors, measurements, values)
    return factors


def scale_factors_from_setup(model: OsimModel, settings: Mapping[str, Any], measurements: MeasurementSet,
                             static: MarkerTrajectories | None = None, *,
                             on_missing: str = "error") -> dict[str, np.ndarray]:
    """The factors OpenSim's ModelScaler builds from a setup (:func:`read_scale_setup`): the
    steps of ``scaling_order`` in turn, 'measurements' (with the setup's time range) and
    'manualScale' (the ScaleSet's applied entries replace a body's three factors)."""
    factors = _unit_factors(model)
    for step in settings.get("scaling_order", []):
        if step == "measurements":
            if static is None:
                raise DataError("the scaling order has 'measurements' but no static trial was given",
                                key="marker_file")
            values = measurement_factors(model, static, measurements, settings.get("time_range"),
                                         on_missing=on_missing)
            _apply_measurements(model, factors, measurements, values)
        elif step == "manualScale":
            for body, s in settings.get("scale_set", {}).items():
                if body in factors:
                    factors[body] = np.array(s, dtype=float).copy()
                elif body != GROUND:
                    raise ModelError(f"the manual ScaleSet scales body {body!r}, which the model does not have")
        else:
            raise DataError(f"unknown scaling step {step!r}", key="scaling_order")
    return factors


# --------------------------------------------------------------------------------------------
# applying the factors
# --------------------------------------------------------------------------------------------


def _check_factors(model: OsimModel, factors: Mapping[str, Sequence[float]]) -> dict[str, np.ndarray]:
    out = {}
    for body, s in factors.items():
        arr = np.asarray(s, dtype=float).reshape(-1)
        if arr.shape != (3,):
            raise DataError(f"scale factors of body {body!r} must be 3 numbers, got {list(arr)}", key=body)
        if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise DataError(f"scale factors of body {body!r} must be finite and positive, got {list(arr)}", key=body)
        if body == GROUND:
            if not np.all(arr == 1.0):
                raise ModelError("ground cannot be scaled")
            continue
        if body not in model.bodies:
            raise ModelError(f"scale factors given for body {body!r}, which the model does not have "
                             f"(bodies: {sorted(model.bodies)})")
        out[body] = arr
    return out


def _numerically_equal(a: float, b: float) -> bool:
    """SimTK::isNumericallyEqual with the default tolerance."""
    scale = max(abs(a), abs(b), 1.0)
    return abs(a - b) <= scale * _SIGNIFICANT


def scale_inertia(inertia: Sequence[float], unscaled_mass: float, new_mass: float, s: Sequence[float],
                  scale_mass: bool) -> list[float]:
    """OpenSim's Body::scaleInertialProperties for the inertia ``[Ixx, Iyy, Izz, Ixy, Ixz, Iyz]``
    (about the COM, body frame). ``new_mass`` is the mass after this scaling (= unscaled_mass
    times |sx sy sz| if ``scale_mass``)."""
    ixx, iyy, izz, ixy, ixz, iyz = (float(v) for v in inertia)
    sx, sy, sz = (float(v) for v in s)
    mass_factor = abs(sx * sy * sz)
    m = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if new_mass <= _EPS:
        m = m * 0.0
    elif _numerically_equal(sx, sy) and _numerically_equal(sy, sz):
        if scale_mass:
            m = m * mass_factor
        m = m * (sx * sx)
    else:
        f = (sx, sy, sz)
        if m[0, 0] <= m[1, 1]:
            axis = 0 if m[0, 0] <= m[2, 2] else 2
        elif m[1, 1] <= m[2, 2]:
            axis = 1
        else:
            axis = 2
        term = 2.0 * m[axis, axis] / unscaled_mass
        radius = math.sqrt(term) if term >= 0.0 else 0.0
        oa = 1 if axis == 0 else 0
        term = 12.0 * (m[oa, oa] - 0.25 * unscaled_mass * radius * radius) / unscaled_mass
        length = math.sqrt(term) if term >= 0.0 else 0.0
        length *= f[axis]
        others = [i for i in range(3) if i != axis]
        rad_sqr = radius * f[others[0]] * radius * f[others[1]]
        side = new_mass * ((length * length / 12.0) + 0.25 * rad_sqr)
        for i in range(3):
            m[i, i] = 0.5 * new_mass * rad_sqr if i == axis else side
        for i in range(3):
            for j in range(3):
                if i != j:
                    m[i, j] *= f[i] * f[j]
                    if scale_mass:
                        m[i, j] *= mass_factor
    return [m[0, 0], m[1, 1], m[2, 2], m[0, 1], m[0, 2], m[1, 2]]


def _scaled_translation(h: Sequence[Sequence[float]], s: np.ndarray) -> list[list[float]]:
    out = np.array(h, dtype=float)
    out[:3, 3] = out[:3, 3] * s
    return out.tolist()


def _is_plain_coordinate(function: Function) -> bool:
    """OpenSim leaves a translation unscaled iff its function is exactly LinearFunction(1, 0)."""
    return isinstance(function, LinearFunction) and function.slope == 1.0 and function.intercept == 0.0


def multiply_function(function: Function, factor: float) -> Function:
    """``function`` times ``factor`` as OpenSim scales it: a MultiplierFunction's scale is
    multiplied, any other function is wrapped in one."""
    if isinstance(function, MultiplierFunction):
        return MultiplierFunction(function.function, function.scale * factor)
    return MultiplierFunction(function, factor)


def scale_model(model: OsimModel, factors: Mapping[str, Sequence[float]], *, mass: float | None = None,
                preserve_mass_distribution: bool = True, scale_contact_geometry: bool = False) -> OsimModel:
    """A new, scaled model (the input is not changed): OpenSim's ``Model::scale`` with body
    factors ``factors`` (body -> (sx, sy, sz); bodies not given keep 1), total mass ``mass``
    (kg; None keeps the scaled masses) and ``preserve_mass_distribution`` (see the module
    docstring for every rule). OpenSim 4.6 leaves contact geometry where it is;
    ``scale_contact_geometry=True`` multiplies contact-sphere and half-space locations by their
    body's factors instead (radii unchanged). Muscle properties live outside
    :class:`OsimModel`: see :func:`gaitflow.muscles.scaling.scale_muscles`. Unknown bodies are a :class:`ModelError`."""
    s = _unit_factors(model)
    s.update(_check_factors(model, factors))
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise DataError(f"target mass must be positive, got {mass}", key="mass")
    one = np.ones(3)

    def of(body: str) -> np.ndarray:
        return one if body == GROUND else s[body]

    bodies = {}
    for name, b in model.bodies.items():
        f = s[name]
        new_mass = b.mass * abs(f[0] * f[1] * f[2]) if not preserve_mass_distribution else b.mass
        inertia = scale_inertia(b.inertia, b.mass, new_mass, f, not preserve_mass_distribution)
        bodies[name] = Body(name, float(new_mass), (np.asarray(b.com, dtype=float) * f).tolist(),
                            [float(v) for v in inertia])
    if mass is not None:
        total = sum(b.mass for b in bodies.values())
        if total > 0.0:
            k = float(mass) / total
            for b in bodies.values():
                b.mass *= k
                b.inertia = [v * k for v in b.inertia]

    joints = []
    for j in model.joints:
        chain: list[Any] = []
        parent = of(j.parent)
        for item in j.chain:
            if isinstance(item, Axis):
                item = replace(item, axis=list(item.axis), function=deepcopy(item.function))
                if j.type == "CustomJoint" and item.kind == "prismatic" and not _is_plain_coordinate(item.function):
                    item.function = multiply_function(item.function, float(np.abs(item.axis) @ parent))
                chain.append(item)
            else:
                h = np.array(item[1], dtype=float)
                t = h[:3, 3]
                if j.type == "CustomJoint" and np.allclose(h[:3, :3], np.eye(3), rtol=0, atol=0) and np.any(t):
                    direction = t / np.linalg.norm(t)
                    h[:3, 3] = t * float(np.abs(direction) @ parent)
                chain.append(("fixed", h.tolist()))
        joints.append(replace(j, parent_offset=_scaled_translation(j.parent_offset, parent),
                              child_offset=_scaled_translation(j.child_offset, of(j.child)),
                              chain=chain, coordinates=list(j.coordinates)))

    markers = {n: replace(m, location=(np.asarray(m.location, dtype=float) * of(m.body)).tolist())
               for n, m in model.markers.items()}
    def contact(body: str) -> np.ndarray:
        return of(body) if scale_contact_geometry else one

    spheres = {n: replace(c, location=(np.asarray(c.location, dtype=float) * contact(c.body)).tolist())
               for n, c in model.contact_spheres.items()}
    planes = {n: replace(c, location=(np.asarray(c.location, dtype=float) * contact(c.body)).tolist(),
                         orientation=list(c.orientation))
              for n, c in model.contact_half_spaces.items()}
    return OsimModel(
        name=model.name,
        source=model.source,
        gravity=list(model.gravity),
        bodies=bodies,
        joints=joints,
        coordinates=deepcopy(model.coordinates),
        markers=markers,
        contact_spheres=spheres,
        contact_half_spaces=planes,
    )


# --------------------------------------------------------------------------------------------
# anthropometric factors
# --------------------------------------------------------------------------------------------

#: Winter (2009, Biomechanics and Motor Control of Human Movement, Fig. 4.1): greater
#: trochanter (~ hip joint centre) height as a fraction of body height.
HIP_HEIGHT_FRACTION = 0.530


def _vertical(model: OsimModel) -> np.ndarray:
    g = np.asarray(model.gravity, dtype=float)
    if not np.any(g):
        return np.array([0.0, 1.0, 0.0])
    return -g / np.linalg.norm(g)


def _leg_roots(model: OsimModel) -> list[str]:
    return [j.child for j in model.joints if j.child.lower().startswith("femur")]


def _subtree(model: OsimModel, root: str) -> list[str]:
    children: dict[str, list[str]] = {}
    for j in model.joints:
        children.setdefault(j.parent, []).append(j.child)
    out, stack = [], [root]
    while stack:
        b = stack.pop()
        out.append(b)
        stack.extend(children.get(b, []))
    return out


def _height_points(model: OsimModel) -> tuple[np.ndarray, float, float | None, float | None]:
    """(vertical, lowest point, top-of-head height or None, hip joint centre height or None)."""
    up = _vertical(model)
    pose, _ = default_pose(model)
    heights = []
    for b in model.bodies:
        heights.append(float(up @ pose(b)[1]))
    for m in model.markers.values():
        r, p = pose(m.body)
        heights.append(float(up @ (r @ np.asarray(m.location) + p)))
    for c in model.contact_spheres.values():
        r, p = pose(c.body)
        heights.append(float(up @ (r @ np.asarray(c.location) + p)) - c.radius)
    lowest = min(heights)
    head = None
    for m in model.markers.values():
        key = m.name.lower().replace(".", "").replace("_", "")
        if "head" in key or "vertex" in key:
            r, p = pose(m.body)
            h = float(up @ (r @ np.asarray(m.location) + p))
            head = h if head is None else max(head, h)
    hips = [float(up @ pose(b)[1]) for b in _leg_roots(model)]
    hip = float(np.mean(hips)) if hips else None
    return up, lowest, head, hip


def anthropometric_scale_factors(model: OsimModel, height_m: float, generic_height_m: float | None = None,
                                 leg_length_m: float | None = None) -> dict[str, np.ndarray]:
    """Uniform factors from stature: every body by ``height_m / generic_height_m``.

    ``generic_height_m`` (the model's stature) defaults to an estimate from the default pose,
    with "up" = -gravity: the highest marker whose name contains 'head' or 'vertex' minus the
    lowest point of the model (body origins, markers, contact-sphere bottoms); without such a
    marker, the mean hip-joint-centre height (origin of the ``femur*`` bodies) above that
    lowest point divided by 0.530 (Winter 2009: greater-trochanter height = 0.530 x stature).
    ``leg_length_m`` (hip joint centre to floor, standing), if given, scales the leg bodies
    (each ``femur*`` body and everything distal to it) by ``leg_length_m`` / the model's hip
    height instead. Bad values are a :class:`DataError`; a model where neither estimate is
    possible a :class:`ModelError` (pass ``generic_height_m``)."""
    for key, value in (("height_m", height_m), ("generic_height_m", generic_height_m),
                       ("leg_length_m", leg_length_m)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise DataError(f"{key} must be a positive length in m, got {value}", key=key)
    _, lowest, head, hip = _height_points(model)
    if generic_height_m is None:
        if head is not None and head - lowest > 0:
            generic_height_m = head - lowest
        elif hip is not None and hip - lowest > 0:
            generic_height_m = (hip - lowest) / HIP_HEIGHT_FRACTION
        else:
            raise ModelError(f"model {model.name!r} has no head marker and no femur body to estimate its "
                             "stature from: pass generic_height_m")
    k = float(height_m) / float(generic_height_m)
    factors = {b: np.full(3, k) for b in model.bodies}
    if leg_length_m is not None:
        if hip is None or hip - lowest <= 0:
            raise ModelError(f"model {model.name!r} has no femur body above the floor: cannot scale legs by leg length")
        kl = float(leg_length_m) / (hip - lowest)
        for root in _leg_roots(model):
            for b in _subtree(model, root):
                factors[b] = np.full(3, kl)
    return factors
