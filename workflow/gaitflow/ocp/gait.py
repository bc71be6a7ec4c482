"""Gait optimal control problems on an imported model: implicit skeletal dynamics with smooth
foot-ground contact, torque actuators and (optionally) DeGroote-Fregly muscles.

States: coordinates q and speeds qd (independent coordinates, rad/m), muscle activations.
Controls: accelerations qdd (implicit dynamics), actuator controls (torque = control x optimal
force, as OpenSim's CoordinateActuator), muscle excitations. The multibody dynamics are a path
constraint: inverse dynamics of (q, qd, qdd) with the contact forces equals the actuator and
muscle generalised forces (zero for the unactuated pelvis), scaled by body weight.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from gaitflow.errors import ModelError
from gaitflow.model.osim import OsimModel
from gaitflow.ocp.contact import SmoothSphereContact, half_space_plane, sphere_half_space_force
from gaitflow.signal.mirror import mirror_name
from gaitflow.symbolic.dynamics import SymbolicModel, world_force_to_local

__all__ = ["GaitModel", "contact_forces", "mirror_permutation"]


def mirror_permutation(names: Sequence[str], negate: Sequence[str] = ()) -> tuple[np.ndarray, np.ndarray]:
    """(index, sign) so that mirrored[i] = sign[i] * values[index[i]] swaps left/right names
    (``hip_flexion_r`` <-> ``hip_flexion_l``) and negates the out-of-plane ones in ``negate``."""
    position = {n: i for i, n in enumerate(names)}
    index, sign = [], []
    for n in names:
        partner = mirror_name(n)
        if partner not in position:
            raise ModelError(f"{n!r} has no mirror partner {partner!r} among {list(names)}")
        index.append(position[partner])
        sign.append(-1.0 if n in negate else 1.0)
    return np.array(index), np.array(sign)


@dataclass
class GaitModel:
    """The symbolic pieces of a gait problem for one model."""

    model: OsimModel
    contacts: Mapping[str, SmoothSphereContact]
    torque_actuators: Mapping[str, float] = field(default_factory=dict)  # coordinate -> optimal force (N m)
    #: smooth min in the contact friction (see gaitflow.ocp.contact); None = OpenSim's exact kink
    friction_smoothing: float | None = 1e-4

    def __post_init__(self) -> None:
        self.sym = SymbolicModel(self.model)
        self.coordinates = list(self.model.independent)
        self.nq = len(self.coordinates)
        unknown = [c for c in self.torque_actuators if c not in self.coordinates]
        if unknown:
            raise ModelError(f"torque actuators on coordinates the model does not have: {unknown}")
        self.weight = self.model.total_mass * float(np.linalg.norm(self.model.gravity))

    def contact_wrenches(self, q: Any, qd: Any) -> tuple[dict[int, tuple[Any, Any]], dict[str, Any]]:
        """Per-joint local spatial forces of every contact and the per-foot ground reaction sums
        (``grf_<side>``: force on the foot (3,) in ground)."""
        frames_needed = {c.sphere for c in self.contacts.values()}
        placements = self.sym.frames(q, sorted(frames_needed))
        joints = self.sym.joints(q)
        fext: dict[int, tuple[Any, Any]] = {}
        per_side: dict[str, Any] = {}
        for contact in self.contacts.values():
            sphere = self.model.contact_spheres[contact.sphere]
            plane = self.model.contact_half_spaces[contact.half_space]
            if plane.body != "ground":
                raise ModelError(f"contact {contact.name!r}: half space on body {plane.body!r} (only ground floors)")
            point, normal = half_space_plane(plane)
            position = placements[contact.sphere].translation
            # J qd by one forward sweep (jtimes), not a formed Jacobian: smaller graphs, faster builds
            velocity = ca.jtimes(position, q, qd)
            jid = self.model.body_placements[sphere.body][0]
            rot = joints[jid].rotation
            rdot = ca.reshape(ca.jtimes(ca.vec(rot), q, qd), 3, 3)
            omega_hat = rdot @ rot.T
            omega = ca.vertcat(omega_hat[2, 1], omega_hat[0, 2], omega_hat[1, 0])
            force, at = sphere_half_space_force(position, velocity, sphere.radius, point, normal, contact.parameters,
                                                sphere_angular_velocity=omega, backend="casadi",
                                                friction_smoothing=self.friction_smoothing)
            local = world_force_to_local(joints[jid], force, at)
            if jid in fext:
                fext[jid] = (fext[jid][0] + local[0], fext[jid][1] + local[1])
            else:
                fext[jid] = local
            side = "r" if sphere.body.endswith("_r") else "l" if sphere.body.endswith("_l") else sphere.body
            per_side[f"grf_{side}"] = per_side.get(f"grf_{side}", 0) + force
        return fext, per_side

    def residual(self, q: Any, qd: Any, qdd: Any, generalized_forces: Any) -> tuple[Any, dict[str, Any]]:
        """ID(q, qd, qdd, contacts) - applied generalised forces, and the foot reactions."""
        fext, grf = self.contact_wrenches(q, qd)
        tau = self.sym.inverse_dynamics(q, qd, qdd, fext)
        return tau - generalized_forces, grf


def contact_forces(gait: GaitModel) -> tuple[ca.Function, list[str]]:
    """CasADi function (q, qd) -> per-foot ground reaction forces (3 x feet), and the feet's names."""
    q, qd = ca.SX.sym("q", gait.nq), ca.SX.sym("qd", gait.nq)
    _, grf = gait.contact_wrenches(q, qd)
    names = sorted(grf)
    return ca.Function("grf", [q, qd], [ca.horzcat(*[grf[n] for n in names])], ["q", "qd"], ["grf"]), names

