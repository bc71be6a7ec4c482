"""CasADi dynamics generated from a ``pinocchio.Model`` (the PyPI wheels have no pinocchio.casadi).

:func:`rnea` walks ``model.joints / parents / jointPlacements / inertias`` and builds the
recursive Newton-Euler inverse dynamics as CasADi expressions (SX or MX), with external forces;
:func:`frame_placements` and :func:`center_of_mass` give forward kinematics. Spatial algebra
follows Pinocchio's conventions: a motion is (linear, angular), a force (linear, angular), the
joint frame velocity is expressed in the joint frame, and external forces are given per joint in
the joint's local frame (as ``pin.rnea(..., fext)``) or, with :func:`world_force_to_local`, from
a force and a point in ground.

Joint types: revolute and prismatic on any axis (``JointModelR{X,Y,Z}``, ``...Unaligned``, which
is what gaitflow's importer produces) and free-flyer / spherical are not generated: a model with
those raises ModelError naming the joint.

:class:`SymbolicModel` adds the OpenSim coordinate map q_pin = f(q) of an :class:`OsimModel`
(exact spline/polynomial/coupler functions in CasADi), so inverse dynamics takes the independent
coordinates, speeds and accelerations and returns ``tau = J^T tau_pin``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from gaitflow.errors import ModelError

__all__ = ["SymbolicModel", "center_of_mass", "frame_placements", "joint_placements", "rnea", "world_force_to_local"]

Vec = ca.SX | ca.MX


def _axis_angle(axis: np.ndarray, angle):
    k = ca.DM(_np_skew(axis))
    return ca.DM.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def _np_skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]], dtype=float)


@dataclass
class _SE3:
    rotation: object  # 3x3
    translation: object  # 3x1

    def __mul__(self, other: _SE3) -> _SE3:
        return _SE3(self.rotation @ other.rotation, self.translation + self.rotation @ other.translation)

    def act_inv_motion(self, v, w):
        rt = self.rotation.T
        return rt @ (v - ca.cross(self.translation, w)), rt @ w

    def act_force(self, f, n):
        rf = self.rotation @ f
        return rf, self.rotation @ n + ca.cross(self.translation, rf)

    def act_inv_force(self, f, n):
        rt = self.rotation.T
        return rt @ f, rt @ (n - ca.cross(self.translation, f))

    def act_point(self, p):
        return self.translation + self.rotation @ p


def _const(m: pin.SE3) -> _SE3:
    return _SE3(ca.DM(m.rotation), ca.DM(m.translation))


def _joint(jm, name: str):
    """(kind, axis) of a one-DoF joint model."""
    short = jm.shortname()
    fixed = {"JointModelRX": ("revolute", (1, 0, 0)), "JointModelRY": ("revolute", (0, 1, 0)),
             "JointModelRZ": ("revolute", (0, 0, 1)), "JointModelPX": ("prismatic", (1, 0, 0)),
             "JointModelPY": ("prismatic", (0, 1, 0)), "JointModelPZ": ("prismatic", (0, 0, 1))}
    if short in fixed:
        kind, axis = fixed[short]
        return kind, np.array(axis, dtype=float)
    if short == "JointModelRevoluteUnaligned":
        return "revolute", np.asarray(jm.extract().axis, dtype=float)
    if short == "JointModelPrismaticUnaligned":
        return "prismatic", np.asarray(jm.extract().axis, dtype=float)
    raise ModelError(f"joint {name!r} of type {short} is not supported by the symbolic dynamics generator")


def _joint_motion(kind: str, axis: np.ndarray, q) -> _SE3:
    if kind == "revolute":
        return _SE3(_axis_angle(axis, q), ca.DM.zeros(3))
    return _SE3(ca.DM.eye(3), ca.DM(axis) * q)


def joint_placements(model: pin.Model, q: Vec) -> list[_SE3]:
    """oMi of every joint (index 0 = universe) at configuration q (nq = nv one-DoF joints)."""
    omi: list[_SE3] = [_SE3(ca.DM.eye(3), ca.DM.zeros(3))]
    for i in range(1, model.njoints):
        kind, axis = _joint(model.joints[i], model.names[i])
        limi = _const(model.jointPlacements[i]) * _joint_motion(kind, axis, q[model.joints[i].idx_q])
        omi.append(omi[model.parents[i]] * limi)
    return omi


def frame_placements(model: pin.Model, q: Vec, frames: Sequence[str] | None = None,
                     frame_type: pin.FrameType | None = None) -> dict[str, _SE3]:
    """Frame name -> placement in ground (``rotation``, ``translation``) at q."""
    omi = joint_placements(model, q)
    out = {}
    for frame in model.frames:
        if frames is not None and frame.name not in frames:
            continue
        if frame_type is not None and frame.type != frame_type:
            continue
        out[frame.name] = omi[frame.parentJoint] * _const(frame.placement)
    return out


def center_of_mass(model: pin.Model, q: Vec):
    """Centre of mass in ground (m) at q."""
    omi = joint_placements(model, q)
    total = 0.0
    weighted = ca.DM.zeros(3)
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        if inertia.mass == 0.0:
            continue
        weighted = weighted + inertia.mass * omi[i].act_point(ca.DM(inertia.lever))
        total += inertia.mass
    return weighted / total


def world_force_to_local(placement: _SE3, force, point, torque=None):
    """Spatial force (linear, angular) in a joint's local frame of a force F (N) at ``point`` (m) plus
    a free torque T (N m), all in ground: the wrench about the ground origin moved to the joint."""
    moment = ca.cross(point, force) + (0 if torque is None else torque)
    return placement.act_inv_force(force, moment)


def rnea(model: pin.Model, q: Vec, v: Vec, a: Vec,
         fext: Mapping[int, tuple[object, object]] | None = None) -> Vec:
    """Joint forces tau_pin = RNEA(q, v, a, fext); ``fext[j] = (f, n)`` in joint j's local frame."""
    nj = model.njoints
    gravity = ca.DM(model.gravity.linear)
    vel = [(ca.DM.zeros(3), ca.DM.zeros(3))] + [None] * (nj - 1)
    acc = [(-gravity, ca.DM.zeros(3))] + [None] * (nj - 1)
    forces: list[list] = [[0, 0] for _ in range(nj)]
    specs = [None] + [_joint(model.joints[i], model.names[i]) for i in range(1, nj)]
    limis: list[_SE3 | None] = [None] * nj
    for i in range(1, nj):
        kind, axis = specs[i]
        idx = model.joints[i].idx_v
        limi = _const(model.jointPlacements[i]) * _joint_motion(kind, axis, q[model.joints[i].idx_q])
        limis[i] = limi
        parent = model.parents[i]
        s_lin, s_ang = (ca.DM.zeros(3), ca.DM(axis)) if kind == "revolute" else (ca.DM(axis), ca.DM.zeros(3))
        pv, pw = limi.act_inv_motion(*vel[parent])
        vi = (pv + s_lin * v[idx], pw + s_ang * v[idx])
        pa, paw = limi.act_inv_motion(*acc[parent])
        # a_i = X a_parent + S qdd + v_i x (S qd)
        sv_lin, sv_ang = s_lin * v[idx], s_ang * v[idx]
        cross_lin = ca.cross(vi[1], sv_lin) + ca.cross(vi[0], sv_ang)
        cross_ang = ca.cross(vi[1], sv_ang)
        ai = (pa + s_lin * a[idx] + cross_lin, paw + s_ang * a[idx] + cross_ang)
        vel[i], acc[i] = vi, ai
        inertia = model.inertias[i]
        m, c, ic = inertia.mass, ca.DM(inertia.lever), ca.DM(inertia.inertia)

        def apply(lin, ang, m=m, c=c, ic=ic):
            f = m * (lin - ca.cross(c, ang))
            return f, ic @ ang + ca.cross(c, f)

        ia_f, ia_n = apply(*ai)
        iv_f, iv_n = apply(*vi)
        # v x* (I v)
        fv = ca.cross(vi[1], iv_f)
        nv = ca.cross(vi[1], iv_n) + ca.cross(vi[0], iv_f)
        f_i = ia_f + fv
        n_i = ia_n + nv
        if fext and i in fext:
            f_i = f_i - fext[i][0]
            n_i = n_i - fext[i][1]
        forces[i] = [f_i, n_i]
    tau = [None] * model.nv
    for i in range(nj - 1, 0, -1):
        kind, axis = specs[i]
        f_i, n_i = forces[i]
        tau[model.joints[i].idx_v] = ca.dot(ca.DM(axis), n_i if kind == "revolute" else f_i)
        parent = model.parents[i]
        if parent > 0:
            pf, pn = limis[i].act_force(f_i, n_i)
            forces[parent][0] = forces[parent][0] + pf
            forces[parent][1] = forces[parent][1] + pn
    return ca.vertcat(*tau)


class SymbolicModel:
    """CasADi functions of an :class:`~gaitflow.model.osim.OsimModel` in its independent
    coordinates q (rad, m): the coordinate map, inverse dynamics, frame positions, COM."""

    def __init__(self, model) -> None:
        self.model = model
        self.pin = model.pin_model
        self.nq = len(model.independent)

    def coordinate_values(self, q: Vec) -> dict[str, Vec]:
        """Every coordinate's value (independent, locked, coupled) as an expression of q."""
        values = {n: q[i] for i, n in enumerate(self.model.independent)}
        for c in self.model.coordinates.values():
            if c.role == "locked":
                values[c.name] = c.default_value
        for c in self.model.coordinates.values():
            if c.role == "dependent":
                values[c.name] = c.coupler(values[c.coupled_to])
        return values

    def q_pin(self, q: Vec) -> Vec:
        values = self.coordinate_values(q)
        return ca.vertcat(*[a.function(values[a.coordinate]) for a in self.model.axes])

    def motion(self, q: Vec, qd: Vec, qdd: Vec) -> tuple[Vec, Vec, Vec]:
        """(q_pin, v_pin, a_pin) by exact differentiation of the map along q(t)."""
        qp = self.q_pin(q)
        jac = ca.jacobian(qp, q)
        vp = jac @ qd
        ap = jac @ qdd + ca.jacobian(vp, q) @ qd
        return qp, vp, ap

    def inverse_dynamics(self, q: Vec, qd: Vec, qdd: Vec,
                         fext: Mapping[int, tuple[object, object]] | None = None) -> Vec:
        """Generalised forces of the independent coordinates: J^T RNEA(q_pin, v_pin, a_pin, fext)."""
        qp, vp, ap = self.motion(q, qd, qdd)
        tau_pin = rnea(self.pin, qp, vp, ap, fext)
        return ca.jacobian(qp, q).T @ tau_pin

    def frames(self, q: Vec, names: Sequence[str]) -> dict[str, _SE3]:
        return frame_placements(self.pin, self.q_pin(q), names)

    def joints(self, q: Vec) -> list[_SE3]:
        return joint_placements(self.pin, self.q_pin(q))

    def center_of_mass(self, q: Vec) -> Vec:
        return center_of_mass(self.pin, self.q_pin(q))
