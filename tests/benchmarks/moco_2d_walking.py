"""OpenSim Moco side of `make bench-moco` (run in its own process: OpenSim's wheel bundles a
libcasadi that cannot share a process with gaitflow's casadi).

    python -m tests.benchmarks.moco_2d_walking <track|predict> <n_intervals> <out_dir> [<guess.sto>]

The problems are Moco's example2DWalking (MocoTrack of the 2D reference with GRF tracking, then the
predictive symmetric half cycle warm-started from the tracking solution), made equal to
gaitflow's `predict_2d` where the two differ, so that objectives are comparable:

- fixed half-cycle time (the reference's 0.47008941 s) and the reference's average speed as an
  endpoint constraint (the example frees the time in [0.4, 0.6] s and asks for 1.2 m/s);
- cost (1/d) int [10 sum(e^3)/n_muscles + 1e-2 sum((tau/tau_opt)^2)] over the muscles, the lumbar
  actuator and reserve actuators (10 N m) on hip, knee and ankle, as two MocoControlGoals divided
  by displacement;
- coordinate bounds of gaitflow's BOUNDS_2D (the adaptive-IOC study's); states mirrored between
  start and end (no control periodicity, as in gaitflow).

Writes <out_dir>/moco_<problem>.sto (solution), moco_<problem>_grf.sto (ground reactions per foot,
OpenSim's createExternalLoadsTableForGait) and moco_<problem>.json (record).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import opensim as osim

DATA = Path(__file__).resolve().parents[2] / "data/opensim_moco_2d_walking"
FINAL_TIME = 0.47  # the reference ends at 0.47008934 s; Moco rejects its round-off in resample()
RESERVE_OPTIMAL_TORQUE = 10.0
LEG = ["hip_flexion_r", "hip_flexion_l", "knee_angle_r", "knee_angle_l", "ankle_angle_r", "ankle_angle_l"]
BOUNDS = {  # rad / m: gaitflow.ocp.problems.BOUNDS_2D
    "/jointset/hip_r/hip_flexion_r/value": (-15, 60), "/jointset/hip_l/hip_flexion_l/value": (-15, 60),
    "/jointset/knee_r/knee_angle_r/value": (-70, 5), "/jointset/knee_l/knee_angle_l/value": (-70, 5),
    "/jointset/ankle_r/ankle_angle_r/value": (-15, 25), "/jointset/ankle_l/ankle_angle_l/value": (-15, 25),
    "/jointset/groundPelvis/pelvis_tilt/value": (-20, 20),
}


def model_with_reserves() -> osim.Model:
    model = osim.Model(str(DATA / "2D_gait.osim"))
    for name in LEG:
        act = osim.CoordinateActuator(name)
        act.setName(f"reserve_{name}")
        act.setOptimalForce(RESERVE_OPTIMAL_TORQUE)
        act.setMinControl(-1.0)
        act.setMaxControl(1.0)
        model.addForce(act)
    model.finalizeConnections()
    return model


def add_symmetry(problem: osim.MocoProblem, model: osim.Model) -> None:
    goal = osim.MocoPeriodicityGoal("symmetry")
    state = model.initSystem()
    del state
    names = [model.getStateVariableNames().getitem(i) for i in range(model.getNumStateVariables())]
    for sn in names:
        if "jointset" in sn or "activation" in sn:
            if "_r" in sn:
                goal.addStatePair(osim.MocoPeriodicityGoalPair(sn, sn.replace("_r", "_l")))
            elif "_l" in sn:
                goal.addStatePair(osim.MocoPeriodicityGoalPair(sn, sn.replace("_l", "_r")))
            elif "pelvis_tx/value" not in sn:
                goal.addStatePair(osim.MocoPeriodicityGoalPair(sn))
    problem.addGoal(goal)


def set_bounds(problem: osim.MocoProblem) -> None:
    for path, (lo, hi) in BOUNDS.items():
        problem.setStateInfo(path, [math.radians(lo), math.radians(hi)])
    problem.setStateInfo("/jointset/groundPelvis/pelvis_tx/value", [0.0, 1.0])
    problem.setStateInfo("/jointset/groundPelvis/pelvis_ty/value", [0.75, 1.25])


def configure(solver: osim.MocoCasADiSolver, n_intervals: int) -> None:
    solver.set_num_mesh_intervals(n_intervals)
    solver.set_transcription_scheme("hermite-simpson")
    solver.set_optim_convergence_tolerance(1e-4)
    solver.set_optim_constraint_tolerance(1e-4)
    solver.set_optim_max_iterations(3000)
    solver.set_verbosity(2)


def reference_speed() -> float:
    table = osim.TimeSeriesTable(str(DATA / "referenceCoordinates.sto"))
    tx = table.getDependentColumn("/jointset/groundPelvis/pelvis_tx/value").to_numpy()
    return float((tx[-1] - tx[0]) / FINAL_TIME)


def track(n_intervals: int) -> tuple[osim.MocoSolution, float]:
    start = time.perf_counter()
    model = model_with_reserves()
    tool = osim.MocoTrack()
    tool.setName("moco_track")
    tool.setModel(osim.ModelProcessor(model))
    table = osim.TableProcessor(str(DATA / "referenceCoordinates.sto"))
    table.append(osim.TabOpLowPassFilter(6.0))
    tool.setStatesReference(table)
    tool.set_allow_unused_references(True)
    tool.set_track_reference_position_derivatives(True)
    tool.set_apply_tracked_states_to_guess(True)
    tool.set_states_global_tracking_weight(1.0)
    tool.set_initial_time(0.0)
    tool.set_final_time(FINAL_TIME)
    tool.set_mesh_interval(0.02)  # the guess mesh; the solver mesh is set to n_intervals below
    study = tool.initialize()
    problem = study.updProblem()
    add_symmetry(problem, model_with_reserves())
    osim.MocoControlGoal.safeDownCast(problem.updGoal("control_effort")).setWeight(10.0)
    contact = osim.MocoContactTrackingGoal("contact", 1.0)
    contact.setExternalLoadsFile(str(DATA / "referenceGRF.xml"))
    contact.addContactGroup(["contactHeel_r", "contactFront_r"], "Right_GRF")
    contact.addContactGroup(["contactHeel_l", "contactFront_l"], "Left_GRF")
    contact.setProjection("plane")
    contact.setProjectionVector(osim.Vec3(0, 0, 1))
    problem.addGoal(contact)
    set_bounds(problem)
    configure(osim.MocoCasADiSolver.safeDownCast(study.updSolver()), n_intervals)
    solution = study.solve()
    return solution, time.perf_counter() - start


def predict(n_intervals: int, guess: str) -> tuple[osim.MocoSolution, float]:
    start = time.perf_counter()
    model = model_with_reserves()
    study = osim.MocoStudy()
    study.setName("moco_predict")
    problem = study.updProblem()
    problem.setModelProcessor(osim.ModelProcessor(model))
    add_symmetry(problem, model_with_reserves())
    speed = osim.MocoAverageSpeedGoal("speed")
    speed.set_desired_average_speed(reference_speed())
    speed.setMode("endpoint_constraint")
    problem.addGoal(speed)
    model.initSystem()
    # the 2D model keeps its muscles in <components>, not the ForceSet: walk the component tree
    muscles = [c.getAbsolutePathString() for c in model.getComponentsList() if "Muscle" in c.getConcreteClassName()]
    torques = [c.getAbsolutePathString() for c in model.getComponentsList()
               if c.getConcreteClassName() == "CoordinateActuator"]
    effort = osim.MocoControlGoal("excitation_effort", 10.0 / len(muscles))
    effort.setExponent(3)
    effort.setDivideByDisplacement(True)
    torque = osim.MocoControlGoal("torque_effort", 1e-2)
    torque.setExponent(2)
    torque.setDivideByDisplacement(True)
    for path in torques:
        effort.setWeightForControl(path, 0.0)
    for path in muscles:
        torque.setWeightForControl(path, 0.0)
    # lumbarAct: optimal force 1, control in N m (+-150); gaitflow normalises it by 150 N m
    lumbar = next(t for t in torques if t.endswith("lumbarAct"))
    torque.setWeightForControl(lumbar, 1.0 / 150.0**2)
    problem.addGoal(effort)
    problem.addGoal(torque)
    problem.setTimeBounds(0.0, FINAL_TIME)
    set_bounds(problem)
    solver = study.initCasADiSolver()
    configure(solver, n_intervals)
    if guess:
        solver.setGuessFile(guess)
    solution = study.solve()
    return solution, time.perf_counter() - start


def main() -> None:
    problem, n_intervals, out = sys.argv[1], int(sys.argv[2]), Path(sys.argv[3])
    out.mkdir(parents=True, exist_ok=True)
    if problem == "track":
        solution, wall = track(n_intervals)
    else:
        solution, wall = predict(n_intervals, sys.argv[4])
    success = solution.success()
    solution.unseal()
    solution.write(str(out / f"moco_{problem}.sto"))
    model = model_with_reserves()
    model.initSystem()
    grf = osim.createExternalLoadsTableForGait(model, solution, ["contactHeel_r", "contactFront_r"],
                                               ["contactHeel_l", "contactFront_l"])
    osim.STOFileAdapter().write(grf, str(out / f"moco_{problem}_grf.sto"))
    record = {"problem": problem, "tool": "moco", "n_intervals": n_intervals, "wall_s": wall,
              "solver_s": solution.getSolverDuration(), "iterations": solution.getNumIterations(),
              "objective": solution.getObjective(), "status": solution.getStatus(), "success": bool(success)}
    (out / f"moco_{problem}.json").write_text(json.dumps(record, indent=1))
    print(json.dumps(record))


if __name__ == "__main__":
    main()
