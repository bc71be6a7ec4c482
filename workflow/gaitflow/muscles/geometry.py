"""Musculotendon lengths and moment arms over a motion, and their polynomial surrogates.

Body poses come from the Pinocchio model (``framesForwardKinematics`` of q_pin(q)); path
geometry (points, conditional/moving points, wrapping) from :mod:`gaitflow.muscles.paths`.
Moment arms are r_j = -dl/dq_j (OpenSim's definition for a path whose coordinates are
independent), by central differences on the independent coordinates a muscle spans, through
the exact coordinate map (so the patella's coupled beta is included in the knee's moment arm).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import pinocchio as pin

from gaitflow.errors import ModelError
from gaitflow.model.osim import GROUND, OsimModel
from gaitflow.muscles.paths import MusclePath, path_length
from gaitflow.muscles.surrogates import MultivariatePolynomial, fit_length_polynomial

__all__ = ["MuscleGeometry", "fit_surrogates", "muscle_geometry", "spanned_coordinates"]


def _body_chain(model: OsimModel, body: str) -> list[str]:
    """Joints from ground to ``body`` (names, root first)."""
    parent_joint = {j.child: j for j in model.joints}
    chain = []
    while body != GROUND:
        if body not in parent_joint:
            raise ModelError(f"body {body!r} is not in the model")
        joint = parent_joint[body]
        chain.append(joint.name)
        body = joint.parent
    return chain[::-1]


def spanned_coordinates(model: OsimModel, path: MusclePath, wraps: Mapping[str, Any] | None = None) -> list[str]:
    """Independent coordinates that can change the muscle's length: those of the joints between
    the bodies its points (and wrap objects) are on, plus the coordinates of conditional and moving
    points; a coupled coordinate counts as the coordinate it follows. Model order."""
    bodies = [p.body for p in path.points]
    for w in path.wraps:
        obj = (wraps or {}).get(w.wrap_object)
        if obj is not None:
            bodies.append(obj.body)
    chains = [set(_body_chain(model, b)) for b in set(bodies)]
    common = set.intersection(*chains) if chains else set()
    joints = set.union(*chains) - common if chains else set()
    names = {c for j in model.joints if j.name in joints for c in j.coordinates}
    names |= set(path.coordinates)
    out = set()
    for name in names:
        c = model.coordinates[name]
        if c.role == "independent":
            out.add(name)
        elif c.role == "dependent":
            out.add(c.coupled_to)
    return [n for n in model.independent if n in out]


@dataclass
class MuscleGeometry:
    """Lengths (m) and moment arms (m) per frame; wide tables with a ``time`` column."""

    lengths: pd.DataFrame  # time + <muscle>
    moment_arms: pd.DataFrame  # time + <muscle>.<coordinate>
    spans: dict[str, list[str]] = field(default_factory=dict)

    def wide(self) -> pd.DataFrame:
        """One table: time, <muscle>.length, <muscle>.moment_arm.<coordinate>."""
        lengths = self.lengths.rename(columns={m: f"{m}.length" for m in self.lengths.columns if m != "time"})
        arms = self.moment_arms.drop(columns="time")
        arms = arms.rename(columns={c: c.replace(".", ".moment_arm.", 1) for c in arms.columns})
        return pd.concat([lengths, arms], axis=1)


class _Poser:
    """Body poses of the Pinocchio model at independent coordinates q (cached per call)."""

    def __init__(self, model: OsimModel) -> None:
        self.model = model
        self.pm = model.pin_model
        self.data = self.pm.createData()
        self.frames = {b: self.pm.getFrameId(b, pin.BODY) for b in model.bodies}

    def at(self, q: np.ndarray):  # noqa: ANN204 - returns a BodyPose callable
        pin.framesForwardKinematics(self.pm, self.data, self.model.q_pin(q))
        placements = {b: (self.data.oMf[f].rotation.copy(), self.data.oMf[f].translation.copy())
                      for b, f in self.frames.items()}
        placements[GROUND] = (np.eye(3), np.zeros(3))
        return placements.__getitem__


def muscle_geometry(
    model: OsimModel,
    paths: Mapping[str, MusclePath],
    wraps: Mapping[str, Any],
    coordinates: pd.DataFrame,
    *,
    muscles: Sequence[str] | None = None,
    step: float = 1e-6,
) -> MuscleGeometry:
    """Lengths and moment arms of ``muscles`` (default all) at every row of ``coordinates``
    (``time`` + independent coordinates, rad/m). ``step``: central-difference step (rad or m)."""
    names = list(muscles) if muscles is not None else list(paths)
    unknown = [m for m in names if m not in paths]
    if unknown:
        raise ModelError(f"muscles {unknown} are not in the model")
    poser = _Poser(model)
    index = {n: i for i, n in enumerate(model.independent)}
    spans = {m: spanned_coordinates(model, paths[m], wraps) for m in names}
    q_all = coordinates[model.independent].to_numpy(dtype=float)
    n = len(q_all)
    lengths = np.zeros((n, len(names)))
    arm_cols = [(m, c) for m in names for c in spans[m]]
    arms = np.zeros((n, len(arm_cols)))
    by_coord: dict[str, list[int]] = {}
    for k, (m, c) in enumerate(arm_cols):
        by_coord.setdefault(c, []).append(k)
    for f in range(n):
        q = q_all[f]
        values = model.coordinate_values(q)
        pose = poser.at(q)
        for k, m in enumerate(names):
            lengths[f, k] = path_length(paths[m], wraps, pose, values)
        for c, ks in by_coord.items():
            dq = np.zeros_like(q)
            dq[index[c]] = step
            plus, minus = q + dq, q - dq
            pose_p, pose_m = poser.at(plus), poser.at(minus)
            vp, vm = model.coordinate_values(plus), model.coordinate_values(minus)
            for k in ks:
                m = arm_cols[k][0]
                arms[f, k] = -(path_length(paths[m], wraps, pose_p, vp) - path_length(paths[m], wraps, pose_m, vm)) / (
                    2 * step
                )
    time = coordinates["time"].to_numpy()
    length_frame = pd.DataFrame(lengths, columns=names)
    length_frame.insert(0, "time", time)
    arm_frame = pd.DataFrame(arms, columns=[f"{m}.{c}" for m, c in arm_cols])
    arm_frame.insert(0, "time", time)
    return MuscleGeometry(length_frame, arm_frame, spans)


def fit_surrogates(
    model: OsimModel,
    paths: Mapping[str, MusclePath],
    wraps: Mapping[str, Any],
    coordinates: pd.DataFrame,
    *,
    muscles: Sequence[str] | None = None,
    order: int = 5,
    samples: int = 300,
    margin: float = 0.1,
    seed: int = 0,
) -> tuple[dict[str, MultivariatePolynomial], pd.DataFrame]:
    """Fit length polynomials per muscle in its spanned coordinates (Falisse et al. 2019).

    Samples: the motion's frames plus ``samples`` random points in the box spanned by the motion
    widened by ``margin`` (rad/m) on each side (clipped to the coordinate ranges); lengths and
    moment arms (central differences) are fitted jointly. Returns the polynomials and a table of
    fit errors per muscle (m) on the motion's own frames.
    """
    names = list(muscles) if muscles is not None else list(paths)
    rng = np.random.default_rng(seed)
    q_motion = coordinates[model.independent].to_numpy(dtype=float)
    lo = q_motion.min(axis=0) - margin
    hi = q_motion.max(axis=0) + margin
    for i, n in enumerate(model.independent):
        r0, r1 = model.coordinates[n].range
        lo[i], hi[i] = max(lo[i], r0), min(hi[i], r1)
    random_q = lo + (hi - lo) * rng.random((samples, len(lo)))
    sample_frame = pd.DataFrame(np.vstack([q_motion, random_q]), columns=model.independent)
    sample_frame.insert(0, "time", np.arange(len(sample_frame), dtype=float))
    geo = muscle_geometry(model, paths, wraps, sample_frame, muscles=names)
    n_motion = len(q_motion)
    polys: dict[str, MultivariatePolynomial] = {}
    rows = []
    for m in names:
        span = geo.spans[m]
        if not span:
            raise ModelError(f"muscle {m!r} spans no coordinate (its length is constant)")
        idx = [model.independent.index(c) for c in span]
        q = sample_frame[model.independent].to_numpy()[:, idx]
        arms = geo.moment_arms[[f"{m}.{c}" for c in span]].to_numpy()
        poly, _ = fit_length_polynomial(span, q, geo.lengths[m].to_numpy(), arms, order=min(order, 9))
        polys[m] = poly
        err = poly(q[:n_motion]) - geo.lengths[m].to_numpy()[:n_motion]
        arm_err = -poly.gradient(q[:n_motion]) - arms[:n_motion]
        rows.append({"muscle": m, "coordinates": " ".join(span), "order": poly.order,
                     "length_rms_m": float(np.sqrt(np.mean(err**2))), "length_max_m": float(np.abs(err).max()),
                     "moment_arm_rms_m": float(np.sqrt(np.mean(arm_err**2))),
                     "moment_arm_max_m": float(np.abs(arm_err).max())})
    return polys, pd.DataFrame(rows)
