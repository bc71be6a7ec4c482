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
            data = osim.MarkerData(scaler.getMarkerFileName())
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


def main(argv: list[str]) -> int:
    name, args_path, out_path = argv
    kwargs = json.loads(Path(args_path).read_text())
    result = globals()[name](**kwargs)
    Path(out_path).write_bytes(pickle.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
