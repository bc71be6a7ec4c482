"""OpenSim 4.6's whole ScaleTool (GenericModelMaker + ModelScaler + MarkerPlacer), run in a child
process by ``tests/unit/model/test_scale_setup.py`` (``python -m tests.unit.model.opensim_scaletool
NAME ARGS.json OUT.pkl``; OpenSim cannot share a process with gaitflow's casadi, see
``tests/opensim_ref.py``). Imports only opensim and numpy, never gaitflow.

:func:`run` runs a ScaleTool setup as OpenSim does, with the files the test names (model, marker
set, static trial, outputs) instead of the setup's relative names, and returns what OpenSim
computed at full precision: the body scale factors (recomputed with ModelScaler's own functions
on the model after the marker set is merged, as ``scale_tool`` in ``tests/opensim_ref.py`` does),
the per-measurement factors, the pose MarkerPlacer solved for, the markers of the final model
(body and location in the body frame) and the marker errors at the solved pose.
"""

from __future__ import annotations

import json
import pickle
import sys
from pathlib import Path

import numpy as np

from tests.opensim_ref import scale_factors_in_order


def _osim():
    import opensim as osim

    osim.Logger.removeFileSink()  # it would write opensim.log next to the models in data/
    osim.Logger.setLevelString("error")
    return osim


def _vec3(v) -> list[float]:
    return [v.get(i) for i in range(3)]


def _markers(osim, model) -> dict:
    """name -> (body, location in the body frame (m), fixed)."""
    out = {}
    markers = model.getMarkerSet()
    for i in range(markers.getSize()):
        m = markers.get(i)
        out[m.getName()] = (m.getParentFrame().getName(), np.array(_vec3(m.get_location())), bool(m.get_fixed()))
    return out


def run(setup: str, model: str, marker_set: str, static: str, outdir: str,
        scaling_order: list[str] | None = None, measurements: bool = True, marker_placer: bool = True,
        mass: float | None = None) -> dict:
    """Run the ScaleTool setup ``setup`` with ``model``, ``marker_set`` (GenericModelMaker) and the
    static trial ``static`` (ModelScaler and MarkerPlacer); outputs go to ``outdir``.
    ``scaling_order`` overrides the setup's; ``measurements=False`` empties the measurement set;
    ``marker_placer=False`` turns the MarkerPlacer off; ``mass`` overrides the subject mass."""
    osim = _osim()
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    tool = osim.ScaleTool(setup)
    tool.setPathToSubject("")
    if mass is not None:
        tool.setSubjectMass(float(mass))
    maker = tool.getGenericModelMaker()
    maker.setModelFileName(model)
    maker.setMarkerSetFileName(marker_set)
    scaler = tool.getModelScaler()
    scaler.setMarkerFileName(static)
    if scaling_order is not None:
        order = osim.ArrayStr()
        for item in scaling_order:
            order.append(item)
        scaler.setScalingOrder(order)
    if not measurements:
        scaler.getMeasurementSet().clearAndDestroy()
    scaler.setOutputModelFileName(str(out / "scaled_only.osim"))
    scaler.setOutputScaleFileName(str(out / "scale_set.xml"))
    placer = tool.getMarkerPlacer()
    placer.setApply(bool(marker_placer))
    placer.setMarkerFileName(static)
    placer.setOutputModelFileName(str(out / "placed.osim"))
    placer.setOutputMotionFileName(str(out / "static_pose.mot"))
    placer.setOutputMarkerFileName("Unassigned")
    tool.printToXML(str(out / "setup.xml"))
    ok = tool.run()
    if marker_placer and not ok:
        raise RuntimeError("ScaleTool.run() failed")
    final = out / ("placed.osim" if marker_placer else "scaled_only.osim")
    if not final.exists():
        raise RuntimeError(f"ScaleTool did not write {final}")

    # the generic model as the GenericModelMaker builds it, printed for an exact comparison
    generic = osim.Model(model)
    generic.initSystem()
    generic.updateMarkerSet(osim.MarkerSet(marker_set))
    generic.printToXML(str(out / "generic.osim"))
    state = generic.initSystem()
    generic.realizePosition(state)
    factors, printed_factors, measurement_factors = scale_factors_in_order(
        osim, scaler, generic, state, static, str(out / "scale_set.xml"))

    result = {"factors": factors, "printed_factors": printed_factors, "measurement_factors": measurement_factors,
              "generic_markers": _markers(osim, generic), "final_model": str(final),
              "scaled_only_model": str(out / "scaled_only.osim"), "generic_model": str(out / "generic.osim")}
    scaled = osim.Model(str(out / "scaled_only.osim"))
    scaled.initSystem()
    result["scaled_markers"] = _markers(osim, scaled)
    if not marker_placer:
        return result

    # the solved static pose (MarkerPlacer's output storage: states in rad / m)
    storage = placer.getOutputStorage()
    labels = storage.getColumnLabels()
    vector = storage.getStateVector(0)
    data = vector.getData()
    row = {labels.get(i + 1): data.get(i) for i in range(data.getSize())}
    # the scaled model's markers (before they were moved) at the solved pose
    unmoved = {}
    s0 = scaled.initSystem()
    cs = scaled.getCoordinateSet()
    for i in range(cs.getSize()):
        c = cs.get(i)
        key = c.getAbsolutePathString() + "/value"
        if key in row:
            c.setValue(s0, row[key], False)
    scaled.realizePosition(s0)
    for i in range(scaled.getMarkerSet().getSize()):
        m = scaled.getMarkerSet().get(i)
        unmoved[m.getName()] = np.array(_vec3(m.getLocationInGround(s0)))
    result["scaled_markers_at_pose"] = unmoved
    placed = osim.Model(str(final))
    s = placed.initSystem()
    pose = {}
    cs = placed.getCoordinateSet()
    for i in range(cs.getSize()):
        c = cs.get(i)
        key = c.getAbsolutePathString() + "/value"
        if key in row:
            pose[c.getName()] = row[key]
            c.setValue(s, row[key], False)
    placed.realizePosition(s)
    ground = {}
    markers = placed.getMarkerSet()
    for i in range(markers.getSize()):
        m = markers.get(i)
        ground[m.getName()] = np.array(_vec3(m.getLocationInGround(s)))
    result.update(pose=pose, placed_markers=_markers(osim, placed), placed_markers_in_ground=ground,
                  pose_time=vector.getTime())
    return result


def marker_placer_ik(setup: str, model: str, static: str, accuracy: float) -> dict:
    """The IK frame of OpenSim's ``MarkerPlacer::processModel``, rebuilt step by step with
    OpenSim's own classes so that the Assembler's ``accuracy`` can be chosen (the MarkerPlacer
    leaves it at AssemblySolver's default, 1e-4): the static trial averaged over the setup's
    MarkerPlacer time range (``TimeSeriesTable::averageRow``), the model's markers the trial
    lacks deleted, the setup's IKTaskSet as marker weights and coordinate references
    (default_value and manual_value), an InverseKinematicsSolver with infinite constraint
    weight assembled from the default pose. ``model`` is the scaled model (with its markers).
    Then the markers are moved to the trial as ``MarkerPlacer::moveModelMarkersToPose`` moves
    them (``MarkerData::averageFrames`` over the same range). Returns the pose (coordinate ->
    value, rad/m) and the placed markers (name -> (body, location in the body frame, m))."""
    osim = _osim()
    tool = osim.ScaleTool(setup)  # kept alive: getMarkerPlacer() is a reference into it
    placer = tool.getMarkerPlacer()
    tr = placer.getTimeRange()
    table = osim.TimeSeriesTableVec3(static)
    times = table.getIndependentColumn()
    t0, t1 = max(tr.get(0), times[0]), min(tr.get(1), times[len(times) - 1])
    row = table.averageRow(t0, t1)
    for r in reversed(range(table.getNumRows())):
        table.removeRowAtIndex(r)
    table.appendRow(t0, row)
    m = osim.Model(model)
    names = osim.ArrayStr()
    for label in table.getColumnLabels():
        names.append(label)
    m.deleteUnusedMarkers(names)
    s = m.initSystem()
    s.setTime(t0)
    tasks = placer.getIKTaskSet()
    weights = osim.SetMarkerWeights()
    tasks.createMarkerWeightSet(weights)
    reference = osim.MarkersReference(table, weights, osim.Units(osim.Units.Meters))
    coordinates = osim.SimTKArrayCoordinateReference()
    for i in range(tasks.getSize()):
        task = osim.IKCoordinateTask.safeDownCast(tasks.get(i))
        if task is None or not task.getApply():
            continue
        if task.getValueType() == osim.IKCoordinateTask.ManualValue:
            value = task.getValue()
        elif task.getValueType() == osim.IKCoordinateTask.DefaultValue:
            value = m.getCoordinateSet().get(task.getName()).getValue(s)
        else:
            raise RuntimeError(f"value_type of {task.getName()} not rebuilt here")
        ref = osim.CoordinateReference(task.getName(), osim.Constant(value))
        ref.setWeight(task.getWeight())
        coordinates.push_back(ref)
    solver = osim.InverseKinematicsSolver(m, reference, coordinates, float("inf"))
    solver.setAccuracy(float(accuracy))
    solver.assemble(s)
    cs = m.getCoordinateSet()
    pose = {cs.get(i).getName(): cs.get(i).getValue(s) for i in range(cs.getSize())}
    # then the markers moved as MarkerPlacer::moveModelMarkersToPose moves them
    m.realizePosition(s)
    data = osim.MarkerData(static)
    data.averageFrames(-1.0, t0, t1)
    data.convertToUnits(m.getLengthUnits())
    frame = data.getFrame(0)
    placed = {}
    for i in range(m.getMarkerSet().getSize()):
        marker = m.getMarkerSet().get(i)
        k = data.getMarkerIndex(marker.getName())
        if marker.get_fixed() or k < 0:
            continue
        location = m.getGround().findStationLocationInAnotherFrame(s, frame.getMarker(k), marker.getParentFrame())
        placed[marker.getName()] = (marker.getParentFrame().getName(), np.array(_vec3(location)))
    return {"pose": pose, "placed_markers": placed, "time_range": (t0, t1)}


FUNCTIONS = {"run": run, "marker_placer_ik": marker_placer_ik}


def main(argv: list[str]) -> int:
    name, args_path, out_path = argv
    kwargs = json.loads(Path(args_path).read_text())
    Path(out_path).write_bytes(pickle.dumps(FUNCTIONS[name](**kwargs)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
