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
from gaitflow.muscles.batch import BatchPoses, path_lengths
from gaitflow.muscles.paths import MusclePath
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

    def batch(self, q: np.ndarray, bodies: Sequence[str] | None = None) -> BatchPoses:
        """Poses of ``bodies`` (default all) and every coordinate's value at the rows of q (n, n_independent):
        the coordinate map over arrays, one forward kinematics per row."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = len(q)
        model = self.model
        values: dict[str, np.ndarray] = {name: q[:, i] for i, name in enumerate(model.independent)}
        for c in model.coordinates.values():
            if c.role == "locked":
                values[c.name] = np.full(n, float(c.default_value))
        for c in model.coordinates.values():
            if c.role == "dependent":
                values[c.name] = np.asarray(c.coupler(np.asarray(values[c.coupled_to])), dtype=float).reshape(n)
        axes = model.axes
        q_pin = np.empty((n, len(axes)))
        for k, a in enumerate(axes):
            q_pin[:, k] = np.asarray(a.function(np.asarray(values[a.coordinate])), dtype=float).reshape(n)
        names = [b for b in (bodies if bodies is not None else self.frames) if b != GROUND]
        ids = [self.frames[b] for b in names]
        rot = np.empty((len(names), n, 3, 3))
        pos = np.empty((len(names), n, 3))
        pm, data, fk, omf = self.pm, self.data, pin.framesForwardKinematics, self.data.oMf
        for r in range(n):
            fk(pm, data, q_pin[r])
            for k, f in enumerate(ids):
                placement = omf[f]
                rot[k, r] = placement.rotation
                pos[k, r] = placement.translation
        return BatchPoses({b: rot[k] for k, b in enumerate(names)}, {b: pos[k] for k, b in enumerate(names)}, values)


def _path_bodies(path: MusclePath, wraps: Mapping[str, Any]) -> set[str]:
    bodies = {p.body for p in path.points}
    for w in path.wraps:
        obj = wraps.get(w.wrap_object)
        if obj is not None:
            bodies.add(obj.body)
    return bodies


def muscle_geometry(
    model: OsimModel,
    paths: Mapping[str, MusclePath],
    wraps: Mapping[str, Any],
    coordinates: pd.DataFrame,
    *,
    muscles: Sequence[str] | None = None,
    step: float = 1e-6,
    chunk: int = 128,
) -> MuscleGeometry:
    """Lengths and moment arms of ``muscles`` (default all) at every row of ``coordinates``
    (``time`` + independent coordinates, rad/m). ``step``: central-difference step (rad or m).

    Vectorised over frames: per chunk of ``chunk`` frames, the poses at the frames and at
    q +- step on each spanned coordinate come from one forward kinematics per row, and each
    muscle's lengths at all of them from one array evaluation
    (:func:`gaitflow.muscles.batch.path_lengths`). Each value equals the per-frame scalar
    evaluation (:func:`gaitflow.muscles.paths.path_length`) to round-off.
    """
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
    used = [c for c in model.independent if any(c in s for s in spans.values())]
    bodies = sorted(set().union(*(_path_bodies(paths[m], wraps) for m in names)) if names else set())
    arm_index = {mc: k for k, mc in enumerate(arm_cols)}
    for lo in range(0, n, max(int(chunk), 1)):
        q = q_all[lo : lo + chunk]
        nc = len(q)
        blocks = [q]
        block_of: dict[str, int] = {}
        for c in used:
            dq = np.zeros(q.shape[1])
            dq[index[c]] = step
            block_of[c] = len(blocks)
            blocks.extend([q + dq, q - dq])
        poses = poser.batch(np.vstack(blocks), bodies)
        base = np.arange(nc)
        for k, m in enumerate(names):
            span = spans[m]
            rows = [base] + [base + nc * (block_of[c] + s) for c in span for s in (0, 1)]
            values = path_lengths(paths[m], wraps, poses, rows=np.concatenate(rows))
            lengths[lo : lo + nc, k] = values[:nc]
            for j, c in enumerate(span):
                plus = values[nc * (1 + 2 * j) : nc * (2 + 2 * j)]
                minus = values[nc * (2 + 2 * j) : nc * (3 + 2 * j)]
                arms[lo : lo + nc, arm_index[(m, c)]] = -(plus - minus) / (2 * step)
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
    geometry: MuscleGeometry | None = None,
) -> tuple[dict[str, MultivariatePolynomial], pd.DataFrame]:
    """Fit length polynomials per muscle in its spanned coordinates (Falisse et al. 2019).

    Samples: the motion's frames plus ``samples`` random points in the box spanned by the motion
    widened by ``margin`` (rad/m) on each side (clipped to the coordinate ranges); lengths and
    moment arms (central differences) are fitted jointly. Returns the polynomials and a table of
    fit errors per muscle (m) on the motion's own frames.

    ``geometry``: :func:`muscle_geometry` of these ``coordinates`` (and muscles) if the caller
    has it already; then only the random samples are evaluated (same values: each frame's
    geometry does not depend on the others).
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
    n_motion = len(q_motion)
    if geometry is None:
        geo = muscle_geometry(model, paths, wraps, sample_frame, muscles=names)
    else:
        if len(geometry.lengths) != n_motion or any(m not in geometry.lengths for m in names):
            raise ValueError("geometry must be muscle_geometry of the same coordinates and muscles")
        extra = muscle_geometry(model, paths, wraps, sample_frame.iloc[n_motion:].reset_index(drop=True),
                                muscles=names)
        lengths = pd.concat([geometry.lengths[extra.lengths.columns], extra.lengths], ignore_index=True)
        arms = pd.concat([geometry.moment_arms[extra.moment_arms.columns], extra.moment_arms], ignore_index=True)
        geo = MuscleGeometry(lengths, arms, extra.spans)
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
