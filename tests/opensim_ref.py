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


def main(argv: list[str]) -> int:
    name, args_path, out_path = argv
    kwargs = json.loads(Path(args_path).read_text())
    result = globals()[name](**kwargs)
    Path(out_path).write_bytes(pickle.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
