"""OpenSim 4.6 reference computations, run in a separate process.

OpenSim's Python wheel bundles its own libcasadi (3.6) under the same soname as the casadi
wheel gaitflow uses (3.8), so the two cannot be loaded into one process. Tests therefore never
import opensim: they call :func:`tests.conftest.opensim_ref` which runs one function of this
module in a child interpreter (``python -m tests.opensim_ref NAME ARGS.json OUT.pkl``) and reads
the pickled result. This module imports only opensim and numpy, never gaitflow.

Every function takes JSON-able keyword arguments and returns a dict of numpy arrays / lists.
"""

from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path
from typing import Any

import numpy as np


def _osim():
    import opensim as osim

    osim.Logger.removeFileSink()  # it would write opensim.log next to the models in data/
    osim.Logger.setLevelString("error")
    return osim


def _load(path: str, disable_forces: bool):
    osim = _osim()
    model = osim.Model(path)
    if disable_forces:
        model.finalizeConnections()
        paths = [c.getAbsolutePathString() for c in model.getComponentsList() if osim.Force.safeDownCast(c)]
        for p in paths:
            osim.Force.safeDownCast(model.updComponent(p)).set_appliesForce(False)
    state = model.initSystem()
    return osim, model, state


def _vec3(v) -> list[float]:
    return [v.get(i) for i in range(3)]


def _set(model, state, values: dict, speeds: dict) -> None:
    cs = model.getCoordinateSet()
    for i in range(cs.getSize()):
        c = cs.get(i)
        c.setLocked(state, False)
        c.setValue(state, float(values[c.getName()]), False)
        c.setSpeedValue(state, float(speeds.get(c.getName(), 0.0)))


def model_summary(model: str) -> dict:
    """Counts and masses of a model."""
    osim, m, state = _load(model, disable_forces=False)
    bodies = m.getBodySet()
    return {
        "coordinates": [m.getCoordinateSet().get(i).getName() for i in range(m.getCoordinateSet().getSize())],
        "total_mass": m.getTotalMass(state),
        "body_masses": {bodies.get(i).getName(): bodies.get(i).getMass() for i in range(bodies.getSize())},
        "markers": [m.getMarkerSet().get(i).getName() for i in range(m.getMarkerSet().getSize())],
    }


def kinematics(model: str, states: list[dict]) -> dict:
    """Body poses, marker positions and COM at each state ({'values': {coordinate: value}})."""
    osim, m, state = _load(model, disable_forces=True)
    out = {"bodies": [], "markers": [], "com": []}
    bodies = m.getBodySet()
    markers = m.getMarkerSet()
    for s in states:
        _set(m, state, s["values"], {})
        m.realizePosition(state)
        poses = {}
        for i in range(bodies.getSize()):
            b = bodies.get(i)
            x = b.getTransformInGround(state)
            rot = np.array([[x.R().get(r, c) for c in range(3)] for r in range(3)])
            poses[b.getName()] = (rot, np.array(_vec3(x.p())))
        out["bodies"].append(poses)
        out["markers"].append({markers.get(i).getName(): np.array(_vec3(markers.get(i).getLocationInGround(state)))
                               for i in range(markers.getSize())})
        out["com"].append(np.array(_vec3(m.calcMassCenterPosition(state))))
    return out


def inverse_dynamics(model: str, states: list[dict]) -> dict:
    """InverseDynamicsSolver (every force off: gravity and inertia) at each state
    ({'values', 'speeds', 'accelerations'}: coordinate -> value); generalised force per coordinate."""
    osim, m, state = _load(model, disable_forces=True)
    cs = m.getCoordinateSet()
    index = {}
    for i in range(cs.getSize()):
        state.updU().setToZero()
        cs.get(i).setSpeedValue(state, 1.0)
        u = np.array([state.getU().get(k) for k in range(state.getNU())])
        index[cs.get(i).getName()] = int(np.argmax(u))
    solver = osim.InverseDynamicsSolver(m)
    out = []
    for s in states:
        _set(m, state, s["values"], s["speeds"])
        m.realizeVelocity(state)
        udot = osim.Vector(state.getNU(), 0.0)
        for name, k in index.items():
            udot.set(k, float(s["accelerations"][name]))
        tau = solver.solve(state, udot)
        out.append({name: tau.get(k) for name, k in index.items()})
    return {"forces": out}


def inverse_kinematics_tool(model: str, markers: str, start: float, end: float, results_dir: str) -> dict:
    """OpenSim's InverseKinematicsTool with default (unit) marker weights; returns output paths."""
    osim = _osim()
    m = osim.Model(model)  # keep a reference: the tool does not own it
    tool = osim.InverseKinematicsTool()
    tool.setModel(m)
    tool.setMarkerDataFileName(markers)
    tool.setStartTime(start)
    tool.setEndTime(end)
    tool.setResultsDir(results_dir)
    tool.setOutputMotionFileName(str(Path(results_dir) / "ik.mot"))
    tool.set_report_errors(True)
    ok = tool.run()
    return {"ok": bool(ok), "motion": str(Path(results_dir) / "ik.mot"),
            "errors": str(Path(results_dir) / "_ik_marker_errors.sto")}


def inverse_kinematics_setup(setup: str, model: str, marker_set: str | None, markers: str, start: float, end: float,
                             accuracy: float, results_dir: str) -> dict:
    """OpenSim's InverseKinematicsTool as the IK setup file ``setup`` configures it (its IKTaskSet:
    marker weights and coordinate tasks), with the model ``model`` (its markers updated from the
    MarkerSet file ``marker_set``, as the GenericModelMaker does), the marker file ``markers``,
    the time range ``start``-``end`` (s) and the Assembler accuracy ``accuracy`` instead of the
    setup's. Returns the output paths and the coordinate values per frame in radians / metres
    (read back by OpenSim from its own .mot, which is in degrees)."""
    osim = _osim()
    m = osim.Model(model)  # keep a reference: the tool does not own it
    if marker_set:
        m.updateMarkerSet(osim.MarkerSet(marker_set))
    tool = osim.InverseKinematicsTool(setup, False)  # False: do not load the setup's model_file
    tool.setModel(m)
    tool.setMarkerDataFileName(markers)
    tool.setStartTime(start)
    tool.setEndTime(end)
    tool.set_accuracy(accuracy)
    tool.setResultsDir(results_dir)
    motion = str(Path(results_dir) / "ik.mot")
    tool.setOutputMotionFileName(motion)
    tool.set_report_errors(True)
    ok = tool.run()
    table = osim.TimeSeriesTable(motion)
    matrix = table.getMatrix().to_numpy()
    coordinates = m.getCoordinateSet()
    values = {}
    for k, label in enumerate(table.getColumnLabels()):
        rotational = coordinates.get(label).getMotionType() == osim.Coordinate.Rotational
        values[label] = np.deg2rad(matrix[:, k]) if rotational else matrix[:, k]
    errors = str(Path(results_dir) / f"{tool.getName()}_ik_marker_errors.sto")
    return {"ok": bool(ok), "motion": motion, "errors": errors, "time": np.array(table.getIndependentColumn()),
            "values": values}


def inverse_dynamics_tool(model: str, coordinates: str, external_loads: str, grf: str, lowpass_hz: float,
                          results_dir: str) -> dict:
    """OpenSim's InverseDynamicsTool as its setup files run it: coordinates from a .mot low-pass
    filtered at ``lowpass_hz`` (lowpass_cutoff_frequency_for_coordinates), the ExternalLoads
    ``external_loads`` with its datafile set to ``grf`` (applied as recorded), every model force
    excluded (forces_to_exclude All). Returns time and the generalised forces by column."""
    osim = _osim()
    out = Path(results_dir)
    out.mkdir(parents=True, exist_ok=True)
    loads = osim.ExternalLoads(external_loads, True)
    loads.setDataFileName(grf)
    loads_file = out / "external_loads.xml"
    loads.printToXML(str(loads_file))
    m = osim.Model(model)  # keep a reference: the tool does not own it
    tool = osim.InverseDynamicsTool()
    tool.setModel(m)
    tool.setCoordinatesFileName(coordinates)
    tool.setLowpassCutoffFrequency(float(lowpass_hz))
    tool.setExternalLoadsFileName(str(loads_file))
    excluded = osim.ArrayStr()
    excluded.append("All")
    tool.setExcludedForces(excluded)
    tool.setResultsDir(str(out))
    tool.setOutputGenForceFileName("inverse_dynamics.sto")
    if not tool.run():
        raise RuntimeError("InverseDynamicsTool failed")
    table = osim.TimeSeriesTable(str(out / "inverse_dynamics.sto"))
    labels = list(table.getColumnLabels())
    values = table.getMatrix().to_numpy()
    return {"time": np.array(table.getIndependentColumn()), **{c: values[:, i] for i, c in enumerate(labels)}}


def read_table(path: str) -> dict:
    """A .sto/.mot as OpenSim's TimeSeriesTable reads it."""
    osim = _osim()
    table = osim.TimeSeriesTable(path)
    labels = list(table.getColumnLabels())
    values = np.array([[table.getRowAtIndex(i)[j] for j in range(len(labels))] for i in range(table.getNumRows())])
    return {"labels": labels, "values": values, "time": np.array(list(table.getIndependentColumn()))}


def read_storage_in_radians(path: str, model: str, columns: list[str]) -> dict:
    """Columns of a .mot after OpenSim's own degrees-to-radians conversion with the model."""
    osim = _osim()
    m = osim.Model(model)
    m.initSystem()
    storage = osim.Storage(path)
    in_degrees = storage.isInDegrees()
    m.getSimbodyEngine().convertDegreesToRadians(storage)
    out = {}
    for name in columns:
        column = osim.ArrayDouble()
        storage.getDataColumn(name, column)
        out[name] = np.array([column.get(i) for i in range(column.getSize())])
    return {"in_degrees": in_degrees, "columns": out}


def read_trc(path: str) -> dict:
    osim = _osim()
    table = osim.TimeSeriesTableVec3(path)
    first = table.getRowAtIndex(0)[0]
    return {"rows": table.getNumRows(), "columns": table.getNumColumns(), "first": np.array(_vec3(first))}


def multivariate_polynomial(coefficients: list[float], dimension: int, order: int, points: list[list[float]]) -> dict:
    """OpenSim's MultivariatePolynomialFunction value at points."""
    osim = _osim()
    f = osim.MultivariatePolynomialFunction(osim.Vector(coefficients), dimension, order)
    return {"values": np.array([f.calcValue(osim.Vector(p)) for p in points])}


def _muscle_table(model) -> dict:
    """Optimal fiber length, tendon slack length, max isometric force of every muscle."""
    muscles = model.getMuscles()
    return {muscles.get(i).getName(): (muscles.get(i).getOptimalFiberLength(),
                                       muscles.get(i).getTendonSlackLength(),
                                       muscles.get(i).getMaxIsometricForce())
            for i in range(muscles.getSize())}


def scale_factors_in_order(osim, scaler, generic, state, marker_file: str, scale_file: str
                           ) -> tuple[dict, dict, dict]:
    """The body scale factors of a ModelScaler, recomputed with its own functions in its scaling
    order (measurements from ``marker_file``, then or before the manual ScaleSet), on the generic
    model at ``state``; the factors OpenSim printed to ``scale_file``; the per-measurement factors."""
    names = ["ground"] + [generic.getBodySet().get(i).getName() for i in range(generic.getBodySet().getSize())]
    scale_set = osim.ScaleSet()
    for name in names:
        sc = osim.Scale()
        sc.setSegmentName(name)
        sc.setScaleFactors(osim.Vec3(1.0, 1.0, 1.0))
        sc.setApply(True)
        scale_set.cloneAndAppend(sc)
    measurement_factors = {}
    order = scaler.getScalingOrder()
    for k in range(order.getSize()):
        if order.get(k) == "measurements":
            data = osim.MarkerData(marker_file)
            data.convertToUnits(generic.getLengthUnits())
            mset = scaler.getMeasurementSet()
            for j in range(mset.getSize()):
                meas = mset.get(j)
                if not meas.getApply():
                    continue
                f = scaler.computeMeasurementScaleFactor(state, generic, data, meas)
                measurement_factors[meas.getName()] = f
                if not np.isnan(f):
                    meas.applyScaleFactor(f, scale_set)
        elif order.get(k) == "manualScale":
            manual = scaler.getScaleSet()
            for j in range(manual.getSize()):
                if manual.get(j).getApply():
                    for i in range(scale_set.getSize()):
                        if scale_set.get(i).getSegmentName() == manual.get(j).getSegmentName():
                            scale_set.get(i).setScaleFactors(manual.get(j).getScaleFactors())
    factors = {scale_set.get(i).getSegmentName(): np.array(_vec3(scale_set.get(i).getScaleFactors()))
               for i in range(scale_set.getSize())}
    printed = osim.ScaleSet(scale_file)
    printed_factors = {printed.get(i).getSegmentName(): np.array(_vec3(printed.get(i).getScaleFactors()))
                       for i in range(printed.getSize())}
    return factors, printed_factors, measurement_factors


def scale_tool(setup: str, model: str, output_model: str, marker_file: str | None = None,
               scaling_order: list[str] | None = None, mass: float | None = None,
               preserve_mass_distribution: bool | None = None, time_range: list[float] | None = None,
               generic_out: str | None = None, scale_file: str | None = None,
               setup_out: str | None = None) -> dict:
    """OpenSim's ScaleTool (ModelScaler only, MarkerPlacer off) from the setup file ``setup``
    with the generic ``model``; settings given here override the setup's. Writes the scaled
    model to ``output_model`` (with ``generic_out`` also the generic model as OpenSim 4 prints
    it, with ``setup_out`` the setup as configured here, in OpenSim 4's format).

    Returns the scale factors OpenSim's own ModelScaler functions compute for the generic
    model at full precision (computeMeasurementScaleFactor + Measurement.applyScaleFactor +
    the manual ScaleSet, in the scaling order), the 6-digit output scale file's factors, the
    per-measurement factors, the muscle parameters before/after and the muscles' default-pose
    lengths in both models."""
    osim = _osim()
    tool = osim.ScaleTool(setup)
    tool.setPathToSubject("")
    if mass is not None:
        tool.setSubjectMass(float(mass))
    maker = tool.getGenericModelMaker()
    maker.setModelFileName(model)
    maker.setMarkerSetFileName("Unassigned")
    scaler = tool.getModelScaler()
    scaler.setApply(True)
    if marker_file is not None:
        scaler.setMarkerFileName(marker_file)
    if scaling_order is not None:
        order = osim.ArrayStr()
        for item in scaling_order:
            order.append(item)
        scaler.setScalingOrder(order)
    if preserve_mass_distribution is not None:
        scaler.setPreserveMassDist(bool(preserve_mass_distribution))
    if time_range is not None:
        tr = osim.ArrayDouble()
        tr.append(float(time_range[0]))
        tr.append(float(time_range[1]))
        scaler.setTimeRange(tr)
    scale_file = scale_file or str(Path(output_model).with_suffix(".scaleset.xml"))
    scaler.setOutputModelFileName(output_model)
    scaler.setOutputScaleFileName(scale_file)
    tool.getMarkerPlacer().setApply(False)
    if setup_out is not None:
        tool.printToXML(setup_out)
    tool.run()  # returns False because the MarkerPlacer is off
    if not Path(output_model).exists():
        raise RuntimeError("ScaleTool did not write the scaled model")

    generic = osim.Model(model)
    if generic_out is not None:
        generic.printToXML(generic_out)
    state = generic.initSystem()
    generic.realizePosition(state)
    factors, printed_factors, measurement_factors = scale_factors_in_order(
        osim, scaler, generic, state, scaler.getMarkerFileName(), scale_file)

    scaled = osim.Model(output_model)
    scaled_state = scaled.initSystem()
    generic_lengths, scaled_lengths = {}, {}
    for m, s, out in ((generic, state, generic_lengths), (scaled, scaled_state, scaled_lengths)):
        m.realizePosition(s)
        muscles = m.getMuscles()
        for i in range(muscles.getSize()):
            out[muscles.get(i).getName()] = muscles.get(i).getLength(s)
    return {
        "factors": factors,
        "printed_factors": printed_factors,
        "measurement_factors": measurement_factors,
        "generic_muscles": _muscle_table(generic),
        "scaled_muscles": _muscle_table(scaled),
        "generic_lengths": generic_lengths,
        "scaled_lengths": scaled_lengths,
        "generic_mass": generic.getTotalMass(state),
        "scaled_mass": scaled.getTotalMass(scaled_state),
        "output_model": output_model,
    }


def muscle_lengths(model: str, states: list[dict], muscles: list[str]) -> dict:
    """GeometryPath lengths (m) of ``muscles`` at each state ({'values': {coordinate: value}})."""
    osim, m, state = _load(model, disable_forces=False)
    out = []
    for s in states:
        _set(m, state, s["values"], {})
        m.realizePosition(state)
        out.append({name: osim.Muscle.safeDownCast(m.getForceSet().get(name)).getLength(state) for name in muscles})
    return {"lengths": out}


def moment_arms(model: str, states: list[dict], pairs: list[list[str]]) -> dict:
    """OpenSim's Muscle::computeMomentArm for (muscle, coordinate) pairs at each state."""
    osim, m, state = _load(model, disable_forces=False)
    out = []
    for s in states:
        _set(m, state, s["values"], {})
        m.realizePosition(state)
        row = {}
        for muscle, coordinate in pairs:
            mus = osim.Muscle.safeDownCast(m.getForceSet().get(muscle))
            row[f"{muscle}.{coordinate}"] = mus.computeMomentArm(state, m.getCoordinateSet().get(coordinate))
        out.append(row)
    return {"moment_arms": out}


def _smooth_contact_record(osim, model, state, force) -> dict:
    """One SmoothSphereHalfSpaceForce at a realized (Velocity) state: its record values and the
    sphere / half-space kinematics in ground, straight from OpenSim."""
    sphere = osim.ContactSphere.safeDownCast(force.getConnectee("sphere"))
    half = osim.ContactHalfSpace.safeDownCast(force.getConnectee("half_space"))
    sframe, hframe = sphere.getFrame(), half.getFrame()
    sbody = osim.PhysicalFrame.safeDownCast(sframe.findBaseFrame())
    hbody = osim.PhysicalFrame.safeDownCast(hframe.findBaseFrame())
    hx = hframe.getTransformInGround(state).compose(half.getTransform())
    labels = force.getRecordLabels()
    values = force.getRecordValues(state)
    return {
        "labels": [labels.get(i) for i in range(labels.getSize())],
        "values": np.array([values.get(i) for i in range(values.getSize())]),
        "sphere": sphere.getName(),
        "half_space": half.getName(),
        "radius": sphere.getRadius(),
        "centre": np.array(_vec3(sframe.findStationLocationInGround(state, sphere.get_location()))),
        "centre_velocity": np.array(_vec3(sframe.findStationVelocityInGround(state, sphere.get_location()))),
        "sphere_angular_velocity": np.array(_vec3(sframe.getVelocityInGround(state).get(0))),
        "sphere_body_origin": np.array(_vec3(sbody.getPositionInGround(state))),
        "half_space_rotation": np.array([[hx.R().get(r, c) for c in range(3)] for r in range(3)]),
        "half_space_point": np.array(_vec3(hx.p())),
        "half_space_point_velocity": np.array(_vec3(hframe.findStationVelocityInGround(
            state, half.getTransform().p()))),
        "half_space_angular_velocity": np.array(_vec3(hframe.getVelocityInGround(state).get(0))),
        "half_space_body_origin": np.array(_vec3(hbody.getPositionInGround(state))),
        "parameters": {"stiffness": force.get_stiffness(), "dissipation": force.get_dissipation(),
                       "static_friction": force.get_static_friction(),
                       "dynamic_friction": force.get_dynamic_friction(),
                       "viscous_friction": force.get_viscous_friction(),
                       "transition_velocity": force.get_transition_velocity(),
                       "derivative_smoothing": force.get_constant_contact_force(),
                       "hertz_smoothing": force.get_hertz_smoothing(),
                       "hunt_crossley_smoothing": force.get_hunt_crossley_smoothing()},
    }


def _smooth_forces(osim, model) -> list:
    model.finalizeConnections()
    return [osim.SmoothSphereHalfSpaceForce.safeDownCast(c) for c in model.getComponentsList()
            if osim.SmoothSphereHalfSpaceForce.safeDownCast(c)]


def _lift(osim, model, state, forces, depth: float, translations: list[str]) -> None:
    """Shift the ground-frame translation coordinates ``translations`` (x, y, z; '' = none) so
    that the deepest sphere of ``forces`` penetrates its half space by ``depth`` (two passes)."""
    cs = model.getCoordinateSet()
    for _ in range(2):
        model.realizeVelocity(state)
        best = None
        for force in forces:
            r = _smooth_contact_record(osim, model, state, force)
            normal = -r["half_space_rotation"][:, 0]
            gap = float(np.dot(r["centre"] - r["half_space_point"], normal)) - r["radius"]
            if best is None or gap < best[0]:
                best = (gap, normal)
        shift = (-depth - best[0]) * best[1]
        for k, name in enumerate(translations):
            if name and abs(shift[k]) > 0.0:
                c = cs.get(name)
                c.setValue(state, c.getValue(state) + shift[k], False)


def smooth_contact_forces(model: str, seed: int, n: int, vertical: str = "pelvis_ty",
                          extra_files: list[str] | None = None, max_depth: float = 0.005,
                          speed_scale: float = 0.5) -> dict:
    """Every SmoothSphereHalfSpaceForce of ``model`` (plus the ContactGeometrySet / ForceSet XML
    files ``extra_files``) at ``n`` random states: coordinates uniform in their range clipped to
    +-0.5 (rad or m), speeds uniform in +-speed_scale, then ``vertical`` (a ground-y translation)
    shifted so that the deepest sphere penetrates the floor by U(0, max_depth)."""
    osim = _osim()
    m = osim.Model(model)
    for path in extra_files or []:
        if "ContactGeometrySet" in Path(path).read_text(errors="replace")[:400]:
            gs = osim.ContactGeometrySet(path)
            for i in range(gs.getSize()):
                m.addContactGeometry(gs.get(i).clone())
        else:
            fs = osim.ForceSet(path)
            for i in range(fs.getSize()):
                m.addForce(fs.get(i).clone())
    state = m.initSystem()
    forces = _smooth_forces(osim, m)
    rng = np.random.default_rng(seed)
    cs = m.getCoordinateSet()
    out = []
    for _ in range(n):
        for i in range(cs.getSize()):
            c = cs.get(i)
            lo, hi = max(c.getRangeMin(), -0.5), min(c.getRangeMax(), 0.5)
            c.setLocked(state, False)
            c.setValue(state, float(rng.uniform(lo, hi)) if lo < hi else c.getDefaultValue(), False)
            c.setSpeedValue(state, float(rng.uniform(-speed_scale, speed_scale)))
        _lift(osim, m, state, forces, float(rng.uniform(0.0, max_depth)), ["", vertical, ""])
        m.realizeVelocity(state)
        out.append({f.getName(): _smooth_contact_record(osim, m, state, f) for f in forces})
    return {"states": out, "forces": [f.getName() for f in forces]}


def smooth_contact_constructed(seed: int, n: int, parameters: dict, radius: float,
                               sphere_location: list[float], half_space_location: list[float],
                               half_space_orientation: list[float], max_depth: float = 0.005,
                               speed_scale: float = 1.0) -> dict:
    """A model built here through the API: a sphere (on an offset frame of free body A) against a
    half space on free body B (both bodies moving and rotating), one SmoothSphereHalfSpaceForce
    with the given (non-default) parameters; ``n`` random states (coordinates U(-1, 1), speeds
    U(-speed_scale, speed_scale)) with the sphere pressed U(0, max_depth) into the half space."""
    osim = _osim()
    m = osim.Model()
    a = osim.Body("A", 2.0, osim.Vec3(0), osim.Inertia(0.1, 0.1, 0.1))
    b = osim.Body("B", 3.0, osim.Vec3(0), osim.Inertia(0.2, 0.2, 0.2))
    m.addBody(a)
    m.addBody(b)
    m.addJoint(osim.FreeJoint("ja", m.getGround(), a))
    m.addJoint(osim.FreeJoint("jb", m.getGround(), b))
    off = osim.PhysicalOffsetFrame()
    off.setName("a_offset")
    off.setParentFrame(a)
    off.set_translation(osim.Vec3(0.05, -0.02, 0.01))
    off.set_orientation(osim.Vec3(0.3, -0.2, 0.5))
    a.addComponent(off)
    sphere = osim.ContactSphere(radius, osim.Vec3(*sphere_location), off, "ball")
    half = osim.ContactHalfSpace(osim.Vec3(*half_space_location), osim.Vec3(*half_space_orientation), b, "plane")
    m.addContactGeometry(sphere)
    m.addContactGeometry(half)
    f = osim.SmoothSphereHalfSpaceForce("contact", sphere, half)
    f.set_stiffness(parameters["stiffness"])
    f.set_dissipation(parameters["dissipation"])
    f.set_static_friction(parameters["static_friction"])
    f.set_dynamic_friction(parameters["dynamic_friction"])
    f.set_viscous_friction(parameters["viscous_friction"])
    f.set_transition_velocity(parameters["transition_velocity"])
    f.set_constant_contact_force(parameters["derivative_smoothing"])
    f.set_hertz_smoothing(parameters["hertz_smoothing"])
    f.set_hunt_crossley_smoothing(parameters["hunt_crossley_smoothing"])
    m.addForce(f)
    state = m.initSystem()
    f = _smooth_forces(osim, m)[0]
    rng = np.random.default_rng(seed)
    cs = m.getCoordinateSet()
    names = [cs.get(i).getName() for i in range(cs.getSize())]
    out = []
    for _ in range(n):
        for i in range(len(names)):
            c = cs.get(i)
            c.setValue(state, float(rng.uniform(-1.0, 1.0)), False)
            c.setSpeedValue(state, float(rng.uniform(-speed_scale, speed_scale)))
        _lift(osim, m, state, [f], float(rng.uniform(0.0, max_depth)), ["ja_coord_3", "ja_coord_4", "ja_coord_5"])
        m.realizeVelocity(state)
        out.append({"contact": _smooth_contact_record(osim, m, state, f)})
    return {"states": out, "forces": ["contact"], "coordinates": names}


def _degroote_model(osim, path: str, compliant: bool | None, properties: dict):
    """The model at ``path`` with every DeGrooteFregly2016Muscle (ForceSet or <components>)
    given ``properties`` (set_<name>(value); value a scalar or {muscle: value}) and, unless
    ``compliant`` is None, ignore_tendon_compliance = not compliant. Returns model, state, muscles."""
    m = osim.Model(path)
    m.finalizeConnections()
    paths = [c.getAbsolutePathString() for c in m.getComponentsList()
             if osim.DeGrooteFregly2016Muscle.safeDownCast(c) is not None]
    for p in paths:
        mus = osim.DeGrooteFregly2016Muscle.safeDownCast(m.updComponent(p))
        if compliant is not None:
            mus.set_ignore_tendon_compliance(not compliant)
        for key, value in properties.items():
            value = value.get(mus.getName()) if isinstance(value, dict) else value
            if value is not None:
                getattr(mus, "set_" + key)(value)
    state = m.initSystem()
    return m, state, [osim.DeGrooteFregly2016Muscle.safeDownCast(m.getComponent(p)) for p in paths]


def degroote_curves(lm_norm: list[float], vm_norm: list[float], fv: list[float], lt_norm: list[float],
                    ft: list[float], width_scale: float = 1.0, passive_strain: float = 0.6,
                    tendon_strain: float = 0.049) -> dict:
    """DeGrooteFregly2016Muscle curve functions (calc*) of a muscle with the given properties."""
    osim = _osim()
    mus = osim.DeGrooteFregly2016Muscle()
    mus.set_active_force_width_scale(width_scale)
    mus.set_passive_fiber_strain_at_one_norm_force(passive_strain)
    mus.set_tendon_strain_at_one_norm_force(tendon_strain)
    mus.finalizeFromProperties()
    cls = osim.DeGrooteFregly2016Muscle
    return {
        "active_force_length": np.array([mus.calcActiveForceLengthMultiplier(x) for x in lm_norm]),
        "passive_force_length": np.array([mus.calcPassiveForceMultiplier(x) for x in lm_norm]),
        "force_velocity": np.array([cls.calcForceVelocityMultiplier(x) for x in vm_norm]),
        "force_velocity_inverse": np.array([mus.calcForceVelocityInverseCurve(x) for x in fv]),
        "tendon_force_length": np.array([mus.calcTendonForceMultiplier(x) for x in lt_norm]),
        "tendon_force_length_derivative": np.array([mus.calcTendonForceMultiplierDerivative(x) for x in lt_norm]),
        "tendon_force_length_inverse": np.array([mus.calcTendonForceLengthInverseCurve(x) for x in ft]),
        "min_normalized_fiber_length": cls.getMinNormalizedFiberLength(),
        "max_normalized_tendon_force": cls.getMaxNormalizedTendonForce(),
    }


def _set_activations(model, state, muscles, activations: dict) -> None:
    for mus in muscles:
        mus.setActivation(state, float(activations[mus.getName()]))


def degroote_rigid(model: str, states: list[dict], activations: list[dict], properties: dict | None = None) -> dict:
    """Rigid-tendon DeGrooteFregly2016Muscle outputs at each state ({'values', 'speeds'}:
    coordinate -> value) with the given activations ({muscle: a} per state). Each output is
    {muscle: array over states}."""
    osim = _osim()
    m, state, muscles = _degroote_model(osim, model, False, properties or {})
    keys = ["length", "lengthening_speed", "actuation", "tendon_force", "fiber_length", "pennation",
            "fiber_velocity", "active", "passive", "normalized_fiber_length", "normalized_fiber_velocity"]
    out = {k: {mus.getName(): [] for mus in muscles} for k in keys}
    for s, acts in zip(states, activations):
        _set(m, state, s["values"], s["speeds"])
        _set_activations(m, state, muscles, acts)
        m.realizeDynamics(state)
        for mus in muscles:
            n = mus.getName()
            for k, v in (("length", mus.getLength(state)), ("lengthening_speed", mus.getLengtheningSpeed(state)),
                         ("actuation", mus.getActuation(state)), ("tendon_force", mus.getTendonForce(state)),
                         ("fiber_length", mus.getFiberLength(state)), ("pennation", mus.getPennationAngle(state)),
                         ("fiber_velocity", mus.getFiberVelocity(state)),
                         ("active", mus.getActiveFiberForce(state)), ("passive", mus.getPassiveFiberForce(state)),
                         ("normalized_fiber_length", mus.getNormalizedFiberLength(state)),
                         ("normalized_fiber_velocity", mus.getNormalizedFiberVelocity(state))):
                out[k][n].append(v)
    return {k: {n: np.array(v) for n, v in d.items()} for k, d in out.items()}


def degroote_compliant(model: str, states: list[dict], activations: list[dict], probes: list[dict],
                       properties: dict | None = None) -> dict:
    """Compliant-tendon (explicit mode) DeGrooteFregly2016Muscles at each state: the
    musculotendon length/speed, computeInitialFiberEquilibrium's normalised tendon force and,
    for each probe ({'ft': {muscle: f~_T}, 'dft': {muscle: df~_T/dt}}, one per state),
    calcEquilibriumResidual(l_MT, v_MT, a, f~_T, df~_T/dt) and, with the f~_T state set to the
    probe's, the explicit state derivative and the fibre outputs. Each output is
    {muscle: array over states}."""
    osim = _osim()
    m, state, muscles = _degroote_model(osim, model, True, properties or {})
    keys = ["length", "lengthening_speed", "equilibrium_ft", "equilibrium_tendon_force", "residual",
            "explicit_dft", "fiber_length", "fiber_velocity", "pennation", "tendon_force", "active", "passive",
            "tendon_length"]
    out = {k: {mus.getName(): [] for mus in muscles} for k in keys}
    for s, acts, probe in zip(states, activations, probes):
        _set(m, state, s["values"], s["speeds"])
        _set_activations(m, state, muscles, acts)
        m.realizeVelocity(state)
        for mus in muscles:
            n = mus.getName()
            lmt, vmt = mus.getLength(state), mus.getLengtheningSpeed(state)
            out["length"][n].append(lmt)
            out["lengthening_speed"][n].append(vmt)
            mus.computeInitialFiberEquilibrium(state)
            out["equilibrium_ft"][n].append(mus.getNormalizedTendonForce(state))
            m.realizeDynamics(state)
            out["equilibrium_tendon_force"][n].append(mus.getTendonForce(state))
            out["residual"][n].append(mus.calcEquilibriumResidual(lmt, vmt, float(acts[n]), float(probe["ft"][n]),
                                                                  float(probe["dft"][n])))
        for mus in muscles:
            mus.setNormalizedTendonForce(state, float(probe["ft"][mus.getName()]))
        m.realizeAcceleration(state)
        for mus in muscles:
            n = mus.getName()
            for k, v in (("explicit_dft", mus.getStateVariableDerivativeValue(state, "normalized_tendon_force")),
                         ("fiber_length", mus.getFiberLength(state)), ("fiber_velocity", mus.getFiberVelocity(state)),
                         ("pennation", mus.getPennationAngle(state)), ("tendon_force", mus.getTendonForce(state)),
                         ("active", mus.getActiveFiberForce(state)), ("passive", mus.getPassiveFiberForce(state)),
                         ("tendon_length", mus.getTendonLength(state))):
                out[k][n].append(v)
    return {k: {n: np.array(v) for n, v in d.items()} for k, d in out.items()}


def degroote_activation(model: str, smoothing: float, cases: list[dict]) -> dict:
    """d(activation)/dt of every DeGrooteFregly2016Muscle (activation_dynamics_smoothing set on
    all of them: OpenSim 4.6 keeps the first evaluated muscle's time constants and smoothing in
    static variables) for each case ({'activation': {muscle: a}, 'excitation': {muscle: e}})."""
    osim = _osim()
    m, state, muscles = _degroote_model(osim, model, None, {"activation_dynamics_smoothing": float(smoothing)})
    out = {mus.getName(): [] for mus in muscles}
    for case in cases:
        _set_activations(m, state, muscles, case["activation"])
        controls = m.updControls(state)
        for mus in muscles:
            mus.setControls(osim.Vector(1, float(case["excitation"][mus.getName()])), controls)
        m.setControls(state, controls)
        m.realizeAcceleration(state)
        for mus in muscles:
            out[mus.getName()].append(mus.getStateVariableDerivativeValue(state, "activation"))
    return {"derivative": {n: np.array(v) for n, v in out.items()},
            "time_constants": {mus.getName(): (mus.get_activation_time_constant(), mus.get_deactivation_time_constant())
                               for mus in muscles}}


# ---- functions (model.functions), muscle paths and Hill parameters ----------------------------


def function_values(sets: list[dict], models: list[dict], workdir: str) -> dict:
    """OpenSim's values and derivatives of function elements: ``sets`` of XML snippets (one
    FunctionSet file each, written to ``workdir``) at their abscissae, and the TransformAxis /
    MovingPathPoint / CoordinateCouplerConstraint functions of loaded ``models``
    (tests/unit/model/test_functions.py)."""
    osim = _osim()
    workdir = Path(workdir)

    def evaluate(f, xs: list[float], orders: list[int]) -> dict:
        out: dict[str, Any] = {"class": f.getConcreteClassName()}
        for order in orders:
            if order == 0:
                out["0"] = [f.calcValue(osim.Vector(1, x)) for x in xs]
                continue
            components = osim.StdVectorInt([0] * order)
            try:
                out[str(order)] = [f.calcDerivative(components, osim.Vector(1, x)) for x in xs]
            except RuntimeError as exc:  # e.g. SimmSpline beyond order 2
                out[str(order)] = str(exc)
        return out

    out_sets = []
    for k, group in enumerate(sets):
        path = workdir / f"functions_{k}.xml"
        path.write_text(
            f'<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="{group["version"]}">'
            f'<FunctionSet name="functions"><objects>{"".join(group["xml"])}</objects></FunctionSet>'
            "</OpenSimDocument>\n"
        )
        fs = osim.FunctionSet(str(path))
        assert fs.getSize() == len(group["xml"]), (fs.getSize(), len(group["xml"]))
        out_sets.append([evaluate(fs.get(i), xs, group["orders"]) for i, xs in enumerate(group["xs"])])

    out_models = {}
    for entry in models:
        model = osim.Model(entry["path"])
        model.finalizeFromProperties()
        found: dict[str, Any] = {}
        for c in model.getComponentsList():
            kind = c.getConcreteClassName()
            if kind == "CustomJoint":
                transform = osim.CustomJoint.safeDownCast(c).getSpatialTransform()
                for i in range(6):
                    axis = transform.getTransformAxis(i)
                    found[f"{c.getName()}/{axis.getName()}"] = axis.getFunction()
            elif kind == "MovingPathPoint":
                point = osim.MovingPathPoint.safeDownCast(c)
                found[f"{c.getName()}/x_location"] = point.get_x_location()
                found[f"{c.getName()}/y_location"] = point.get_y_location()
                found[f"{c.getName()}/z_location"] = point.get_z_location()
            elif kind == "CoordinateCouplerConstraint":
                found[c.getName()] = osim.CoordinateCouplerConstraint.safeDownCast(c).getFunction()
        out_models[entry["key"]] = {
            "keys": sorted(found),
            "values": {key: evaluate(found[key], xs, [0, 1, 2]) for key, xs in entry["xs"].items()
                       if key in found},
        }
    return {"sets": out_sets, "models": out_models}


def _all_muscles(model) -> list:
    opensim = _osim()
    found = (opensim.Muscle.safeDownCast(c) for c in model.getComponentsList())
    return [m for m in found if m is not None]


def _pose_in_ground(body, state):
    t = body.getTransformInGround(state)
    r = t.R()
    return [[r.get(i, j) for j in range(3)] for i in range(3)], [t.p().get(i) for i in range(3)]


def path_states(model: str, n: int, seed: int) -> list:
    """Body poses, coordinate values and muscle lengths at the default pose and n random ones
    (tests/unit/muscles/test_paths.py)."""
    opensim = _osim()
    m = opensim.Model(model)
    state = m.initSystem()
    coords = m.getCoordinateSet()
    couplers = [c for c in (opensim.CoordinateCouplerConstraint.safeDownCast(k) for k in m.getConstraintSet())
                if c is not None]
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n + 1):
        if k:
            for i in range(coords.getSize()):
                c = coords.get(i)
                if not c.getLocked(state):
                    c.setValue(state, rng.uniform(c.getRangeMin(), c.getRangeMax()), False)
            for cc in couplers:  # e.g. knee_angle_r_beta follows knee_angle_r
                names = cc.getIndependentCoordinateNames()
                x = opensim.Vector(names.getSize(), 0.0)
                for j in range(names.getSize()):
                    x.set(j, coords.get(names.get(j)).getValue(state))
                coords.get(cc.getDependentCoordinateName()).setValue(state, cc.getFunction().calcValue(x), False)
        m.realizePosition(state)
        out.append({
            "poses": {b.getName(): _pose_in_ground(b, state) for b in m.getBodySet()},
            "q": {coords.get(i).getName(): coords.get(i).getValue(state) for i in range(coords.getSize())},
            "lengths": {mu.getName(): mu.getLength(state) for mu in _all_muscles(m)},
        })
    return out


def path_synthetic_wraps(configs: list[dict]) -> list:
    """Lengths of a two-point path on ground over one wrap object (+ an unused far one)."""
    opensim = _osim()
    out = []
    for c in configs:
        m = opensim.Model()
        g = m.getGround()
        wrap = opensim.WrapSphere() if c["type"] == "sphere" else opensim.WrapCylinder()
        wrap.setName("w")
        wrap.set_radius(c["radius"])
        if c["type"] != "sphere":
            wrap.set_length(c["length"])
        wrap.set_quadrant(c["quadrant"])
        wrap.set_xyz_body_rotation(opensim.Vec3(*c["rotation"]))
        wrap.set_translation(opensim.Vec3(*c["translation"]))
        g.addWrapObject(wrap)
        far = opensim.WrapCylinder()
        far.setName("far")
        far.set_radius(0.01)
        far.set_translation(opensim.Vec3(10, 10, 10))
        g.addWrapObject(far)
        path = opensim.PathActuator()
        path.setName("path")
        path.addNewPathPoint("p1", g, opensim.Vec3(*c["p1"]))
        path.addNewPathPoint("p2", g, opensim.Vec3(*c["p2"]))
        path.updGeometryPath().addPathWrap(wrap)
        if c["second_wrap"]:
            path.updGeometryPath().addPathWrap(far)
        m.addForce(path)
        state = m.initSystem()
        m.realizePosition(state)
        out.append(path.getGeometryPath().getLength(state))
    return out


def muscle_parameters(model: str) -> dict:
    """The Hill-type parameters OpenSim's getters give for every muscle (tests/unit/muscles/test_parameters.py)."""
    opensim = _osim()
    m = opensim.Model(model)
    m.finalizeFromProperties()
    rows = {}
    for mu in _all_muscles(m):
        typed = getattr(opensim, mu.getConcreteClassName()).safeDownCast(mu)
        rows[mu.getName()] = {
            "type": mu.getConcreteClassName(),
            "max_isometric_force": mu.getMaxIsometricForce(),
            "optimal_fiber_length": mu.getOptimalFiberLength(),
            "tendon_slack_length": mu.getTendonSlackLength(),
            "pennation_angle_at_optimal": mu.getPennationAngleAtOptimalFiberLength(),
            "max_contraction_velocity": mu.getMaxContractionVelocity(),
            "activation_time_constant": typed.get_activation_time_constant()
            if hasattr(typed, "get_activation_time_constant") else float("nan"),
            "deactivation_time_constant": typed.get_deactivation_time_constant()
            if hasattr(typed, "get_deactivation_time_constant") else float("nan"),
        }
    return rows


def main(argv: list[str]) -> int:
    name, args_path, out_path = argv
    kwargs = json.loads(Path(args_path).read_text())
    result = globals()[name](**kwargs)
    Path(out_path).write_bytes(pickle.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
