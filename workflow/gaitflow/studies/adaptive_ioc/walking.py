"""The inner problems of the adaptive-IOC study (Weng, Hashemi and Arami 2022) on the 2D
muscle-driven half gait cycle (:func:`gaitflow.ocp.problems.build_gait_2d`, mode ``"ioc"``).

One NLP is built per participant and serves three problems through its parameters:

- prediction  J_inner(w) = (1/d) int [10 sum_i e_i^3 / n + 1e-2 sum_j tau_j^2 + sum_k w_k phi_k] dt;
- tracking preprocessing J_t = (1/d) int (c_t + |u|^2) dt (makes a reference consistent with the model);
- adaptive reference  J^_t = J_inner(w) + (1/d) int c_t dt,

with c_t = w_k |q - q_ref|^2 (rad, m) + w_f |GRF - GRF_ref|^2 (N; Moco's unnormalised contact
tracking), u the excitations and the (normalised) torque-actuator controls. tau_j are the torque
actuators' normalised controls (lumbar and leg reserves; the 2D model has no passive joint torques).

The four identified terms phi_k (before their weight and the 1/d), with m the body mass, g gravity,
l the leg length:

1. torso: 10 theta^2, theta the torso's angle from upright in the sagittal plane;
2. CoM acceleration: |a_CoM / g|^2, a_CoM = (GRF_l + GRF_r) / m + g (Newton for the whole body; equal
   to the kinematic J_CoM qdd + dJ_CoM/dt qd wherever the skeletal dynamics hold);
3. foot sliding: 1e2 sum_feet (Fy / (m g) * vx / sqrt(l g))^2, Fy the foot's vertical ground
   reaction and vx the mean forward speed of its contact spheres;
4. CoM over the base of support: 10 ((x_CoM - x_midBoS) / l)^2, x_midBoS the midpoint between the
   leading foot's front sphere and the trailing foot's heel sphere (smooth max/min, eps 1e-6 m^2).

The cost vector of a solution is C_k = w_k (1/d) int phi_k dt (trapezoid on the mesh points).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pandas as pd

from gaitflow.ocp.problems import BOUNDS_2D, GaitProblem2D, build_gait_2d
from gaitflow.ocp.transcription import Solution

__all__ = [
    "TERMS", "WalkingIOC", "WalkingTask", "build_walking_ioc", "gait_signals", "reference_from_solution",
    "Participant", "ReferenceGait", "StageOutput", "WalkingInner", "iteration_units", "load_participant",
    "PreparedIOC", "prepare_ioc", "passive_joint_torques", "read_reference_table", "reference_gait", "reference_signals",
    "reference_table", "run_eta_grid", "run_ga", "run_ioc",
    "run_reference", "signal_errors", "stage_participant", "stage_units", "walking_terms",
]

#: The identified cost terms, in weight order w1..w4.
TERMS = ("torso", "com_acceleration", "foot_sliding", "com_bos")
#: Signals compared between a predicted gait and its reference (RMSE, Pearson r).
SIGNALS = ("hip", "knee", "ankle", "grf_x", "grf_y")
GRAVITY = 9.80665


@dataclass(frozen=True)
class WalkingTask:
    """A participant's task: body mass (kg), leg length (m), average speed (m/s), half-cycle time (s)."""

    mass: float
    leg_length: float
    speed: float
    final_time: float

    @property
    def distance(self) -> float:
        return self.speed * self.final_time


def _smooth_max(a: Any, b: Any, eps: float) -> Any:
    return (a + b + ca.sqrt((a - b) ** 2 + eps)) / 2


def _smooth_min(a: Any, b: Any, eps: float) -> Any:
    return (a + b - ca.sqrt((a - b) ** 2 + eps)) / 2


def walking_terms(leg_length: float, *, torso: str = "torso", heel: str = "heel", front: str = "front",
                  smoothing: float = 1e-6):  # noqa: ANN201 - a callable for build_gait_2d(terms=...)
    """The four identified integrands phi_1..phi_4 (see the module docstring) as a callable
    ``(gait, x, u) -> [phi_1, ..., phi_4]`` for :func:`build_gait_2d` (mode ``"ioc"``)."""

    def terms(gait, x: Mapping[str, Any], u: Mapping[str, Any]) -> list[Any]:  # noqa: ANN001
        q, qd, qdd = x["q"], x["qd"], u["qdd"]
        sym = gait.sym
        spheres = {side: [f"{heel}_{side}", f"{front}_{side}"] for side in ("l", "r")}
        frames = sym.frames(q, [torso, *spheres["l"], *spheres["r"]])
        rot = frames[torso].rotation
        theta = ca.atan2(rot[1, 0], rot[0, 0])
        com = sym.center_of_mass(q)
        mass = gait.model.total_mass
        weight = mass * GRAVITY
        _, grf = gait.contact_wrenches(q, qd)
        # Newton for the whole body (the pelvis is unactuated, every other torque is internal):
        # m a_CoM = GRF_l + GRF_r + m g, equal to the kinematic J qdd + dJ qd where the dynamics hold
        acc = (grf["grf_l"] + grf["grf_r"]) / mass + ca.DM(np.asarray(gait.model.gravity, dtype=float))
        sliding = 0
        for side in ("l", "r"):
            vx = sum(ca.jacobian(frames[s].translation[0], q) @ qd for s in spheres[side]) / len(spheres[side])
            sliding = sliding + (grf[f"grf_{side}"][1] / weight * vx / np.sqrt(leg_length * GRAVITY)) ** 2
        x_of = {name: frames[name].translation[0] for name in (*spheres["l"], *spheres["r"])}
        leading = _smooth_max(x_of[f"{front}_l"], x_of[f"{front}_r"], smoothing)
        trailing = _smooth_min(x_of[f"{heel}_l"], x_of[f"{heel}_r"], smoothing)
        mid = (leading + trailing) / 2
        return [10 * theta ** 2, ca.sumsqr(acc[:2]) / GRAVITY ** 2, 1e2 * sliding,
                10 * ((com[0] - mid) / leg_length) ** 2]

    return terms


@dataclass
class WalkingIOC:
    """A participant's built IOC problem (prediction, tracking and adaptive reference in one NLP)."""

    problem: GaitProblem2D
    task: WalkingTask
    terms_fn: ca.Function  # (q, qd, qdd) -> phi (4,)
    w_k: float = 0.01
    w_f: float = 0.005

    @property
    def ocp(self):  # noqa: ANN201
        return self.problem.ocp

    def parameters(self, mode: str, weights: Sequence[float] | None = None,
                   reference: Mapping[str, np.ndarray] | None = None) -> dict[str, Any]:
        """NLP parameter values of one of the three problems: ``predict`` (J_inner(w)), ``track``
        (J_t, the preprocessing) or ``adaptive`` (J^_t(w))."""
        n = self.ocp.n + 1
        nq = len(self.problem.coordinates)
        ref = reference or {"q": np.zeros((nq, n)), "grf": np.zeros((6, n))}
        w = np.zeros(len(TERMS)) if weights is None else np.asarray(weights, dtype=float)
        values: dict[str, Any] = {"speed": self.task.speed, "q_ref": ref["q"], "grf_ref": ref["grf"]}
        values.update({f"w{i + 1}": float(v) for i, v in enumerate(w)})
        if mode == "predict":
            values.update(s_inner=1.0, w_k=0.0, w_f=0.0, w_u=0.0)
        elif mode == "track":
            values.update({f"w{i + 1}": 0.0 for i in range(len(TERMS))})
            values.update(s_inner=0.0, w_k=self.w_k, w_f=self.w_f, w_u=1.0)
        elif mode == "adaptive":
            values.update(s_inner=1.0, w_k=self.w_k, w_f=self.w_f, w_u=0.0)
        else:
            raise ValueError(f"mode must be 'predict', 'track' or 'adaptive', got {mode!r}")
        if mode != "predict" and reference is None:
            raise ValueError(f"mode {mode!r} needs a reference")
        return values

    def solve(self, mode: str, weights: Sequence[float] | None = None, *, reference=None,  # noqa: ANN001
              warm_start: Solution | None = None, guess: Mapping[str, np.ndarray] | None = None) -> Solution:
        """One solve: warm (primal-dual, small barrier) from ``warm_start``, else cold from ``guess``."""
        return self.ocp.solve(self.parameters(mode, weights, reference), guess, warm_start=warm_start)

    def term_values(self, sol: Solution) -> np.ndarray:
        """phi_k at every mesh point, (4, N + 1)."""
        q, qd, qdd = sol.states["q"], sol.states["qd"], sol.controls["qdd"]
        return np.array(self.terms_fn.map(q.shape[1])(q, qd, qdd))

    def cost_vector(self, sol: Solution, weights: Sequence[float]) -> np.ndarray:
        """C_k = w_k (1/d) int phi_k dt (trapezoid on the mesh points)."""
        phi = self.term_values(sol)
        integral = np.trapezoid(phi, sol.time, axis=1)
        return np.asarray(weights, dtype=float) * integral / self.task.distance

    def reference(self, sol: Solution) -> dict[str, np.ndarray]:
        return reference_from_solution(self.problem, sol)

    def signals(self, sol: Solution) -> pd.DataFrame:
        return gait_signals(self.problem.solution_table(sol), self.task.mass)


def reference_from_solution(problem: GaitProblem2D, sol: Solution) -> dict[str, np.ndarray]:
    """Tracking reference (q; per-foot GRF left xyz then right xyz, N) of a solution, on its mesh."""
    q, qd = sol.states["q"], sol.states["qd"]
    grf = np.stack([np.array(problem.grf(q[:, k], qd[:, k])) for k in range(q.shape[1])])  # (N+1, 3, feet)
    order = [problem.feet.index("grf_l"), problem.feet.index("grf_r")]
    return {"q": q, "grf": np.vstack([grf[:, :, j].T for j in order])}


def gait_signals(table: pd.DataFrame, mass: float) -> pd.DataFrame:
    """The compared signals of a solution table: hip/knee/ankle angles (rad, both sides stacked:
    right then left) and GRF x/y per foot over body weight (right then left)."""
    bw = mass * GRAVITY
    out = {}
    for joint, column in (("hip", "hip_flexion"), ("knee", "knee_angle"), ("ankle", "ankle_angle")):
        out[joint] = np.concatenate([table[f"{column}_r"].to_numpy(), table[f"{column}_l"].to_numpy()])
    for axis in ("x", "y"):
        out[f"grf_{axis}"] = np.concatenate([table[f"grf_r.f{axis}"].to_numpy(), table[f"grf_l.f{axis}"].to_numpy()]) / bw
    return pd.DataFrame(out)


def signal_errors(predicted: pd.DataFrame, reference: pd.DataFrame) -> dict[str, float]:
    """RMSE and Pearson r of every signal, and the GA fitness ``rmse_sum`` (sum of the RMSEs)."""
    out: dict[str, float] = {}
    for s in SIGNALS:
        a, b = predicted[s].to_numpy(), reference[s].to_numpy()
        out[f"rmse_{s}"] = float(np.sqrt(np.mean((a - b) ** 2)))
        out[f"r_{s}"] = float(np.corrcoef(a, b)[0, 1]) if np.std(a) > 0 and np.std(b) > 0 else float("nan")
    out["rmse_sum"] = float(sum(out[f"rmse_{s}"] for s in SIGNALS))
    return out


def build_walking_ioc(model, contacts, muscles, surrogates, task: WalkingTask, *, n_intervals: int = 14,  # noqa: ANN001
                      bounds: Mapping[str, tuple[float, float]] = BOUNDS_2D, w_k: float = 0.01, w_f: float = 0.005,
                      ipopt: Mapping[str, Any] | None = None,
                      passive: Mapping[str, Any] | None = None) -> WalkingIOC:
    """Build the participant's IOC NLP once (mode ``"ioc"`` of :func:`build_gait_2d`); ``passive``:
    coordinate -> passive joint torque (q, qd) -> N m, normalised by m g l_leg in the cost."""
    terms = walking_terms(task.leg_length)
    problem = build_gait_2d(model, contacts, muscles, surrogates, mode="ioc", n_intervals=n_intervals,
                            final_time=task.final_time, bounds=bounds, ipopt=ipopt, terms=terms, passive=passive,
                            passive_norm=task.mass * GRAVITY * task.leg_length if passive else None)
    nq = len(problem.coordinates)
    q, qd, qdd = ca.SX.sym("q", nq), ca.SX.sym("qd", nq), ca.SX.sym("qdd", nq)
    phi = terms(problem.gait, {"q": q, "qd": qd}, {"qdd": qdd})
    fn = ca.Function("phi", [q, qd, qdd], [ca.vertcat(*phi)])
    return WalkingIOC(problem, task, fn, w_k=w_k, w_f=w_f)


# ---- participants: model set-up, reference gaits ---------------------------------------------

@dataclass
class Participant:
    """A participant's model pieces and task."""

    model: Any
    contacts: Mapping[str, Any]
    muscles: Any
    surrogates: Mapping[str, Any]
    surrogate_fit: pd.DataFrame
    task: WalkingTask


def _surrogates(model, paths, wraps, bounds, samples: int, order: int):  # noqa: ANN001, ANN202
    from gaitflow.ocp.problems import fit_muscle_surrogates

    lo = np.array([bounds.get(c, model.coordinates[c].range)[0] for c in model.independent])
    hi = np.array([bounds.get(c, model.coordinates[c].range)[1] for c in model.independent])
    return fit_muscle_surrogates(model, paths, wraps, lo, hi, samples=samples, order=order)


def load_participant(generic_osim, task: WalkingTask, *, model_json=None, muscles_json=None,  # noqa: ANN001
                     muscles_parquet=None, bounds: Mapping[str, tuple[float, float]] = BOUNDS_2D,
                     surrogate_samples: int = 300, surrogate_order: int = 4) -> Participant:
    """The participant's scaled model (``model_json`` + muscle sidecars of the model stage) or the
    generic ``generic_osim`` itself; contact parameters and the DeGroote properties (fibre damping)
    come from the generic file, sphere sizes and places from the (scaled) model."""
    from gaitflow.io import read_parquet
    from gaitflow.model.osim import load_model, read_osim
    from gaitflow.muscles.degroote import MuscleSet, read_degroote_properties
    from gaitflow.muscles.paths import read_muscle_paths
    from gaitflow.muscles.store import load_muscles
    from gaitflow.muscles.wrapping import read_wrap_objects
    from gaitflow.ocp.contact import read_smooth_contacts

    contacts = read_smooth_contacts(generic_osim)
    if model_json is None:
        model = read_osim(generic_osim)
        paths, wraps = read_muscle_paths(generic_osim), read_wrap_objects(generic_osim)
        muscles = MuscleSet.from_osim(generic_osim, activation_dynamics_smoothing=10.0)
    else:
        model = load_model(model_json)
        paths, wraps = load_muscles(muscles_json)
        table, _ = read_parquet(muscles_parquet)
        merged = table.merge(read_degroote_properties(generic_osim), on="muscle", how="left", validate="one_to_one")
        muscles = MuscleSet.from_parameters(merged, activation_dynamics_smoothing=10.0)
    polys, fit = _surrogates(model, paths, wraps, bounds, surrogate_samples, surrogate_order)
    return Participant(model, contacts, muscles, polys, fit, task)


def _standing_height(model) -> float:  # noqa: ANN001
    """Pelvis origin above the lowest contact sphere's bottom at the neutral pose (m)."""
    import pinocchio as pin

    q = np.zeros(len(model.independent))
    qp, _, _ = model.q_pin_motion(q, q, q)
    data = model.pin_model.createData()
    pin.framesForwardKinematics(model.pin_model, data, qp)
    pelvis = data.oMf[model.pin_model.getFrameId("pelvis")].translation[1]
    low = min(data.oMf[model.pin_model.getFrameId(n)].translation[1] - s.radius for n, s in model.contact_spheres.items())
    return float(pelvis - low)


def retimed_reference(coordinates: pd.DataFrame, grf: pd.DataFrame, task: WalkingTask, *, height_ratio: float = 1.0,
                      mass_ratio: float = 1.0) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A measured half cycle stretched to the task: time to ``task.final_time``, pelvis_tx to
    ``task.speed``, pelvis_ty by ``height_ratio``, forces by ``mass_ratio`` (an initial guess)."""
    c, f = coordinates.copy(), grf.copy()
    t0 = float(c["time"].iloc[0])
    duration = float(c["time"].iloc[-1]) - t0
    c["time"] = (c["time"] - t0) * task.final_time / duration
    f["time"] = (f["time"] - t0) * task.final_time / duration
    tx = c["pelvis_tx"] - c["pelvis_tx"].iloc[0]
    c["pelvis_tx"] = tx * task.distance / float(tx.iloc[-1])
    c["pelvis_ty"] = c["pelvis_ty"] * height_ratio
    for col in f.columns:
        if col.startswith("grf_") and col[-3:] in (".fx", ".fy", ".fz"):
            f[col] = f[col] * mass_ratio
    return c, f


@dataclass
class ReferenceGait:
    """A participant's reference (q and per-foot GRF on the mesh) and the solutions behind it."""

    reference: dict[str, np.ndarray]
    guess: Solution  # muscle-driven solution the IOC starts from
    source: str  # "synthetic: predicted with weights ..." or "measured"
    reports: dict[str, dict[str, Any]]
    timings: dict[str, float]


def reference_gait(participant: Participant, ioc: WalkingIOC, coordinates: pd.DataFrame, grf: pd.DataFrame, *,
                   true_weights: Sequence[float] | None = None, generic_mass: float | None = None,
                   generic_height: float | None = None) -> ReferenceGait:
    """Cold chain from a measured half cycle (retimed to the task): torque-driven tracking ->
    muscle-driven tracking (J_t) -> with ``true_weights``, the prediction J_inner(w_true), which is
    the synthetic reference; without, the measured data (on the mesh) are the reference."""
    import time

    from gaitflow.ocp.problems import build_track_2d, reference_on_mesh

    clock = time.perf_counter
    task, model = participant.task, participant.model
    height_ratio = 1.0 if generic_height is None else _standing_height(model) / generic_height
    mass_ratio = 1.0 if generic_mass is None else model.total_mass / generic_mass
    coords, forces = retimed_reference(coordinates, grf, task, height_ratio=height_ratio, mass_ratio=mass_ratio)
    n = ioc.ocp.n
    timings, reports = {}, {}
    start = clock()
    torque = build_track_2d(model, participant.contacts, n_intervals=n, final_time=task.final_time)
    data_ref = reference_on_mesh(coords, forces, torque.coordinates, n, task.final_time)
    tsol = torque.ocp.solve(torque.parameters(data_ref, {"w_q": 10.0, "w_grf": 1.0, "w_effort": 0.1}),
                            torque.guess(data_ref))
    timings["torque_track_s"] = clock() - start
    reports["torque_track"] = tsol.report.as_dict()
    nm = len(ioc.problem.muscles)
    guess = {"q": tsol.states["q"], "qd": tsol.states["qd"], "qdd": tsol.controls["qdd"],
             "a": np.full(nm, 0.2), "e": np.full(nm, 0.2)}
    reference = {"q": data_ref["q"], "grf": data_ref["grf"]}
    start = clock()
    msol = ioc.solve("track", reference=reference, guess=guess)
    timings["muscle_track_s"] = clock() - start
    reports["muscle_track"] = msol.report.as_dict()
    if true_weights is None:
        return ReferenceGait(reference, msol, "measured", reports, timings)
    start = clock()
    psol = ioc.solve("predict", true_weights, warm_start=msol)
    if not psol.report.success:  # warm start failed: cold from the tracking's trajectories
        psol = ioc.solve("predict", true_weights, guess={**msol.states, **msol.controls})
    timings["true_prediction_s"] = clock() - start
    reports["true_prediction"] = psol.report.as_dict()
    w = ", ".join(f"{v:g}" for v in true_weights)
    return ReferenceGait(ioc.reference(psol), psol, f"synthetic: predicted with w = [{w}]", reports, timings)


# ---- the inner problems for the IOC loop and the GA ----------------------------------------------

class WalkingInner:
    """:class:`gaitflow.ioc.adaptive.InnerProblem` of a built :class:`WalkingIOC` and its reference."""

    def __init__(self, ioc: WalkingIOC, reference: Mapping[str, np.ndarray]) -> None:
        self.ioc = ioc
        self.reference = reference

    def _run(self, mode: str, weights: np.ndarray, start: Solution, warm: bool):  # noqa: ANN202
        from gaitflow.ioc.adaptive import InnerResult

        ref = None if mode == "predict" else self.reference
        if warm:
            sol = self.ioc.solve(mode, weights, reference=ref, warm_start=start)
        else:
            sol = self.ioc.solve(mode, weights, reference=ref, guess={**start.states, **start.controls})
        r = sol.report
        return InnerResult(sol, self.ioc.cost_vector(sol, weights), r.success, r.status, r.iterations, r.wall_time_s,
                           r.objective)

    def predict(self, weights: np.ndarray, start: Solution, warm: bool):  # noqa: ANN201
        return self._run("predict", weights, start, warm)

    def adaptive_reference(self, weights: np.ndarray, start: Solution, warm: bool):  # noqa: ANN201
        return self._run("adaptive", weights, start, warm)


def reference_table(problem: GaitProblem2D, gait: ReferenceGait) -> pd.DataFrame:
    """The reference on the mesh (``ref.<coordinate>``, ``ref.grf_<side>.f<axis>`` in N) beside the
    solution it came with (its full solution table: the IOC's initial guess)."""
    table = problem.solution_table(gait.guess)
    for i, c in enumerate(problem.coordinates):
        table[f"ref.{c}"] = gait.reference["q"][i]
    for j, name in enumerate(f"grf_{s}.f{a}" for s in ("l", "r") for a in "xyz"):
        table[f"ref.{name}"] = gait.reference["grf"][j]
    return table


def read_reference_table(problem: GaitProblem2D, table: pd.DataFrame) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """(reference {q, grf}, guess trajectories) back from :func:`reference_table`."""
    from gaitflow.errors import DataError

    coords = problem.coordinates
    missing = [c for c in (*(f"ref.{c}" for c in coords), *coords) if c not in table.columns]
    if missing:
        raise DataError(f"reference table has no columns {missing[:5]}", column=missing[0])
    ref = {"q": table[[f"ref.{c}" for c in coords]].to_numpy().T,
           "grf": table[[f"ref.grf_{s}.f{a}" for s in ("l", "r") for a in "xyz"]].to_numpy().T}
    ocp = problem.ocp
    guess: dict[str, np.ndarray] = {}
    for block in (*ocp._states, *ocp._controls):  # the OCP's declared blocks and their labels
        guess[block.name] = table[block.labels].to_numpy().T
    return ref, guess


def reference_signals(reference: Mapping[str, np.ndarray], problem: GaitProblem2D, mass: float) -> pd.DataFrame:
    """:func:`gait_signals` of a reference dict."""
    table = pd.DataFrame({c: reference["q"][i] for i, c in enumerate(problem.coordinates)})
    for j, name in enumerate(f"grf_{s}.f{a}" for s in ("l", "r") for a in "xyz"):
        table[name] = reference["grf"][j]
    return gait_signals(table, mass)


# ---- stage functions behind the rules (scripts stay thin) ---------------------------------------

@dataclass
class StageOutput:
    table: pd.DataFrame
    metadata: dict[str, Any]
    log: pd.DataFrame | None = None


def stage_units(table: pd.DataFrame) -> dict[str, str]:
    """Units of a solution or reference table (s; N; rad or m and their rates; 1 for controls)."""
    units = {}
    for c in table.columns:
        base = c.removeprefix("ref.").split(".")[0]
        linear = base in ("pelvis_tx", "pelvis_ty")
        if c == "time" or c.endswith("_s"):
            units[c] = "s"
        elif c.split(".")[-1] in ("fx", "fy", "fz"):
            units[c] = "N"
        elif c.endswith(".speed"):
            units[c] = "m/s" if linear else "rad/s"
        elif c.endswith(".acceleration"):
            units[c] = "m/s^2" if linear else "rad/s^2"
        elif "." in c.removeprefix("ref."):
            units[c] = "1"
        else:
            units[c] = "m" if linear else "rad"
    return units


def stage_participant(kind: str, inputs: Mapping[str, str], subject: Mapping[str, Any],
                      settings: Mapping[str, Any]) -> tuple[Participant, WalkingIOC]:
    """Participant and built IOC problem of a job. ``kind``: ``synthetic`` (known weights, the
    study's 1.2 m/s, 1 Hz task), ``cohort`` (sheet speed and stride time) or ``measured`` (the
    generic model and the measured half cycle's own speed and duration)."""
    from gaitflow.io import read_storage

    if kind == "measured":
        coords = read_storage(inputs["coordinates"]).data
        duration = float(coords["time"].iloc[-1] - coords["time"].iloc[0])
        speed = float((coords["pelvis_tx"].iloc[-1] - coords["pelvis_tx"].iloc[0]) / duration)
        from gaitflow.model.osim import read_osim

        generic = read_osim(inputs["generic"])
        leg = float(subject.get("leg_length_m") or _standing_height(generic))
        task = WalkingTask(generic.total_mass, leg, speed, duration)
        participant = load_participant(inputs["generic"], task, surrogate_samples=settings["surrogates"]["samples"],
                                       surrogate_order=settings["surrogates"]["order"])
    else:
        if kind == "synthetic":
            speed = float(settings["synthetic"]["speed_m_s"])
            half = 0.5 / float(settings["synthetic"]["stride_frequency_hz"])
        else:
            speed, half = float(subject["walking_speed_m_s"]), float(subject["stride_time_s"]) / 2
        task = WalkingTask(float(subject["body_mass_kg"]), float(subject["leg_length_m"]), speed, half)
        participant = load_participant(inputs["generic"], task, model_json=inputs["model"],
                                       muscles_json=inputs["muscles"], muscles_parquet=inputs["parameters"],
                                       surrogate_samples=settings["surrogates"]["samples"],
                                       surrogate_order=settings["surrogates"]["order"])
    ioc = build_walking_ioc(participant.model, participant.contacts, participant.muscles, participant.surrogates,
                            task, n_intervals=int(settings["n_intervals"]), w_k=float(settings["tracking"]["w_k"]),
                            w_f=float(settings["tracking"]["w_f"]),
                            ipopt={"ipopt.max_iter": int(settings.get("max_iter", 1000))},
                            passive=passive_joint_torques(inputs.get("passive"), settings.get("passive_torques")))
    return participant, ioc


def passive_joint_torques(path: str | None, cfg: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """The optional passive joint torques of the study's customisation: the ExpressionBasedCoordinate-
    Forces of ``path`` on ``<joint>_r``/``<joint>_l`` for every joint of ``cfg["signs"]`` (sign -1
    where the source model's coordinate turns the other way, e.g. the Rajagopal knee)."""
    if not cfg or not cfg.get("enabled"):
        return None
    from gaitflow.errors import ModelError
    from gaitflow.model.passive import mapped_torque, read_expression_forces

    if path is None:
        raise ModelError("passive_torques.enabled needs the ExpressionBasedCoordinateForceSet file (passive_torques.file)")
    forces = read_expression_forces(path)
    out = {}
    for joint, sign in cfg["signs"].items():
        for side in ("r", "l"):
            name = f"{joint}_{side}"
            if name not in forces:
                raise ModelError(f"{path}: no ExpressionBasedCoordinateForce on {name!r} (config key "
                                 f"studies.adaptive_ioc.passive_torques.signs.{joint}); it has {sorted(forces)}")
            out[name] = mapped_torque(forces[name].function(), float(sign))
    return out


def run_reference(kind: str, inputs: Mapping[str, str], subject: Mapping[str, Any], settings: Mapping[str, Any],
                  true_weights: Sequence[float] | None) -> StageOutput:
    """The participant's reference gait (synthetic: predicted with ``true_weights``; measured: the data)."""
    import time

    from gaitflow.io import ground_reactions, read_external_loads, read_storage
    from gaitflow.model.osim import read_osim

    begin = time.perf_counter()
    participant, ioc = stage_participant(kind, inputs, subject, settings)
    build_s = time.perf_counter() - begin
    coords = read_storage(inputs["coordinates"]).data
    grf = ground_reactions(read_external_loads(inputs["loads"]), read_storage(inputs["grf"]))
    generic = read_osim(inputs["generic"])
    gait = reference_gait(participant, ioc, coords, grf, true_weights=None if kind == "measured" else true_weights,
                          generic_mass=generic.total_mass, generic_height=_standing_height(generic))
    table = reference_table(ioc.problem, gait)
    last = list(gait.reports)[-1]
    meta = {"stage": "adaptive_ioc_reference", "kind": kind, "source": gait.source,
            "synthetic": kind != "measured", "true_weights": None if true_weights is None else list(map(float, true_weights)),
            "task": {"mass_kg": participant.task.mass, "leg_length_m": participant.task.leg_length,
                     "speed_m_s": participant.task.speed, "half_cycle_s": participant.task.final_time},
            "solver": gait.reports[last], "reports": gait.reports,
            "timings": {**gait.timings, "setup_s": build_s, "total_s": time.perf_counter() - begin},
            "surrogate_fit_max_length_rms_m": float(participant.surrogate_fit["length_rms_m"].max())}
    return StageOutput(table, meta)


def _preprocess(ioc: WalkingIOC, table: pd.DataFrame) -> tuple[dict[str, np.ndarray], Solution, dict[str, Any]]:
    """The reference of a reference table made consistent by the tracking solve J_t (cold from the
    table's solution, retried from its own result if needed): the tracking solution's q and GRF,
    which the adaptive-reference problem then tracks, and the solution itself."""
    raw, guess = read_reference_table(ioc.problem, table)
    sol, solves = ioc.solve("track", reference=raw, guess=guess), 1
    if not sol.report.success:
        sol, solves = ioc.solve("track", reference=raw, guess={**sol.states, **sol.controls}), 2
    report = {**sol.report.as_dict(), "solves": solves}
    consistent = ioc.reference(sol)
    err = {k: np.sqrt(np.mean((v - raw[k]) ** 2, axis=1)) for k, v in consistent.items()}
    report["rms_to_raw"] = {"q_max": float(err["q"].max()), "grf_max_n": float(err["grf"].max())}
    return consistent, sol, report


@dataclass
class PreparedIOC:
    """What the IOC and the GA of one participant start from: the built problem, the (consistent)
    reference, the prediction at the initial weights and the adaptive reference there."""

    ioc: WalkingIOC
    reference: dict[str, np.ndarray]
    synthetic: bool
    prediction: Solution  # J_inner(w0)
    adaptive: Solution | None  # J^_t(w0) (IOC only)
    preprocessing: dict[str, Any]
    solves: int  # inner solves of the preparation
    setup_s: float
    task: dict[str, Any] | None


def _first_solve(ioc: WalkingIOC, mode: str, weights: np.ndarray, reference, warm: Solution | None,  # noqa: ANN001
                 guess: Mapping[str, np.ndarray]) -> tuple[Solution, int]:
    """Warm from ``warm`` if given (else cold from ``guess``); a failure is retried cold from the
    failed solve's own trajectories. Returns the solution and the number of solves."""
    ref = None if mode == "predict" else reference
    sol = ioc.solve(mode, weights, reference=ref, warm_start=warm) if warm is not None else \
        ioc.solve(mode, weights, reference=ref, guess=guess)
    if sol.report.success:
        return sol, 1
    return ioc.solve(mode, weights, reference=ref, guess={**sol.states, **sol.controls}), 2


def prepare_ioc(kind: str, inputs: Mapping[str, str], subject: Mapping[str, Any], settings: Mapping[str, Any],
                initial_weights: Sequence[float], *, adaptive: bool = True) -> PreparedIOC:
    """Build the participant's problem and its starting solutions.

    A measured reference is made dynamically consistent by the tracking solve J_t first. A
    synthetic reference (``kind`` synthetic or cohort) is a solution of this very NLP (the
    prediction J_inner(w_true) on the same model and mesh), consistent by construction: it is used
    as it is, because J_t's effort term would move it off the optimum of J_inner(w_true) and bias
    the identified weights (see the README's adaptive_ioc section)."""
    import time

    from gaitflow.io import read_parquet

    begin = time.perf_counter()
    _, ioc = stage_participant(kind, inputs, subject, settings)
    ref_table, ref_meta = read_parquet(inputs["reference"])
    setup_s = time.perf_counter() - begin
    w0 = np.asarray(initial_weights, dtype=float)
    solves = 0
    if kind == "measured":
        reference, start, report = _preprocess(ioc, ref_table)
        solves += report["solves"]
        guess, warm = {**start.states, **start.controls}, start
    else:
        reference, guess = read_reference_table(ioc.problem, ref_table)
        report = {"status": "skipped", "reason": "synthetic reference: a solution of this NLP (consistent by construction)"}
        warm = None
    prediction, n = _first_solve(ioc, "predict", w0, reference, warm, guess)
    solves += n
    first_adaptive = None
    if adaptive:
        first_adaptive, n = _first_solve(ioc, "adaptive", w0, reference, warm, guess)
        solves += n
    return PreparedIOC(ioc, reference, bool(ref_meta.get("synthetic", True)), prediction, first_adaptive, report,
                       solves, setup_s, ref_meta.get("task"))


def _solution_output(ioc: WalkingIOC, sol: Solution, reference: Mapping[str, np.ndarray], weights: np.ndarray,
                     meta: dict[str, Any]) -> pd.DataFrame:
    table = ioc.problem.solution_table(sol)
    errors = signal_errors(ioc.signals(sol), reference_signals(reference, ioc.problem, ioc.task.mass))
    meta.update({"weights": [float(v) for v in weights], "errors": errors, "solver": sol.report.as_dict(),
                 "cost_vector": [float(v) for v in ioc.cost_vector(sol, weights)]})
    return table


def _ioc_options(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The update-rule options of the config's ``ioc`` section (the step size ``eta`` apart)."""
    return {"momentum": float(cfg["momentum"]), "clip": cfg["clip"],
            "lower_fraction": float(cfg["lower_fraction"]), "patience": int(cfg["patience"]),
            "max_failures": int(cfg["max_failures"])}


def run_ioc(kind: str, inputs: Mapping[str, str], subject: Mapping[str, Any], settings: Mapping[str, Any],
            initial_weights: Sequence[float], max_iterations: int, true_weights: Sequence[float] | None = None,
            progress=None, eta: float | None = None) -> StageOutput:  # noqa: ANN001
    """Adaptive-reference IOC of one participant (and initialisation): iteration log + final
    prediction. ``eta``: the step size (default: the config's ``ioc.eta`` when it is a number)."""
    import time

    from gaitflow.ioc.adaptive import run_adaptive_ioc

    begin = time.perf_counter()
    cfg = settings["ioc"]
    eta = float(cfg["eta"] if eta is None else eta)
    prep = prepare_ioc(kind, inputs, subject, settings, initial_weights)
    ioc, reference = prep.ioc, prep.reference
    w0 = np.asarray(initial_weights, dtype=float)
    result = run_adaptive_ioc(WalkingInner(ioc, reference), w0, prep.prediction, prep.adaptive,
                              max_iterations=int(max_iterations), tolerance=float(cfg["tolerance"]),
                              true_weights=true_weights, progress=progress, eta=eta, **_ioc_options(cfg))
    ref_signals = reference_signals(reference, ioc.problem, ioc.task.mass)
    before = prep.prediction
    meta: dict[str, Any] = {"stage": "adaptive_ioc", "kind": kind, "synthetic": prep.synthetic,
                            "initial_weights": [float(v) for v in w0], "ioc_status": result.status, "eta": eta,
                            "true_weights": None if true_weights is None else [float(v) for v in true_weights],
                            "preprocessing": prep.preprocessing, "dc_solves": result.solves + prep.solves,
                            "ioc_wall_s": result.wall_time_s, "setup_s": prep.setup_s,
                            "errors_before": signal_errors(ioc.signals(before), ref_signals) if before.report.success
                            else None, "task": prep.task, "settings": dict(cfg)}
    table = _solution_output(ioc, result.prediction, reference, result.weights, meta)
    meta["wall_s"] = time.perf_counter() - begin
    meta["solves_per_s"] = meta["dc_solves"] / meta["wall_s"]
    return StageOutput(table, meta, result.log)


def run_eta_grid(inputs: Mapping[str, str], subject: Mapping[str, Any], settings: Mapping[str, Any],
                 initial_weights: Sequence[float], true_weights: Sequence[float], etas: Sequence[float],
                 iterations: int, progress=None) -> StageOutput:  # noqa: ANN001
    """The step size by grid search on the synthetic known-weight problem: ``iterations`` updates
    per eta from ``initial_weights``; the table (best first) and the chosen eta in the metadata."""
    import time

    from gaitflow.ioc.adaptive import eta_grid_search

    begin = time.perf_counter()
    cfg = settings["ioc"]
    prep = prepare_ioc("synthetic", inputs, subject, settings, initial_weights)
    grid = eta_grid_search(WalkingInner(prep.ioc, prep.reference), initial_weights, prep.prediction, prep.adaptive,
                           true_weights, etas, iterations=int(iterations), tolerance=0.0, progress=progress,
                           **_ioc_options(cfg))
    ok = grid[grid["status"] != "inner_failed"]
    chosen = float((ok if len(ok) else grid)["eta"].iloc[0])
    meta = {"stage": "adaptive_ioc_eta_grid", "synthetic": True, "eta": chosen, "iterations": int(iterations),
            "initial_weights": [float(v) for v in initial_weights], "true_weights": [float(v) for v in true_weights],
            "dc_solves": int(grid["solves"].sum()) + prep.solves, "wall_s": time.perf_counter() - begin}
    return StageOutput(grid, meta)


def run_ga(kind: str, inputs: Mapping[str, str], subject: Mapping[str, Any], settings: Mapping[str, Any],
           progress=None) -> StageOutput:  # noqa: ANN001
    """The GA baseline of one participant: evaluation log + the best weights' prediction."""
    import time

    from gaitflow.ioc.genetic import gait_fitness, run_genetic

    begin = time.perf_counter()
    prep = prepare_ioc(kind, inputs, subject, settings, settings["ioc"]["initial_weights"], adaptive=False)
    ioc, reference, base = prep.ioc, prep.reference, prep.prediction
    inner = WalkingInner(ioc, reference)
    ref_signals = reference_signals(reference, ioc.problem, ioc.task.mass)
    fitness = gait_fitness(lambda w, warm: inner.predict(w, base, warm),
                           lambda sol: signal_errors(ioc.signals(sol), ref_signals))
    cfg = settings["ga"]
    result = run_genetic(fitness, population=int(cfg["population"]), generations=cfg["generations"],
                         lower=float(cfg["lower"]), upper=float(cfg["upper"]), seed=int(cfg["seed"]),
                         ftol=float(cfg["ftol"]), period=int(cfg["period"]),
                         max_generations=int(cfg["max_generations"]), progress=progress)
    meta: dict[str, Any] = {"stage": "adaptive_ioc_ga", "kind": kind, "synthetic": prep.synthetic,
                            "preprocessing": prep.preprocessing, "dc_solves": result.solves + prep.solves,
                            "ga_wall_s": result.wall_time_s, "generations": result.generations,
                            "setup_s": prep.setup_s, "settings": dict(cfg), "task": prep.task}
    best = result.best_solution if result.best_solution is not None else base
    table = _solution_output(ioc, best, reference, result.weights, meta)
    meta["fitness"] = result.fitness
    meta["wall_s"] = time.perf_counter() - begin
    meta["solves_per_s"] = meta["dc_solves"] / meta["wall_s"]
    return StageOutput(table, meta, result.log)


def iteration_units(table: pd.DataFrame) -> dict[str, str]:
    """Units of an IOC iteration log or a GA evaluation log."""
    units = {}
    for c in table.columns:
        units[c] = "s" if c.endswith("_s") else "rad" if c.startswith("rmse_") and c[5:] in ("hip", "knee", "ankle") \
            else "BW" if c.startswith("rmse_grf") else "1"
    return units
