"""OpenSim's ``SmoothSphereHalfSpaceForce`` (the smooth foot-ground contact of Moco), exactly,
for CasADi (symbolic, for the collocation NLPs) and numpy (numeric), from one implementation.

The force law is that of Simbody's ``SmoothSphereHalfSpaceForceImpl::calcForce``
(simbody ``Simbody/src/SmoothSphereHalfSpaceForce.cpp``, Serrancoli & Falisse), which
``OpenSim::SmoothSphereHalfSpaceForce`` (opensim-core
``OpenSim/Simulation/Model/SmoothSphereHalfSpaceForce.cpp``) builds from its properties. With
ground coordinates throughout, sphere centre ``p`` (radius ``r``), half-space point ``p0`` and
*outward* unit normal ``m`` (``n = -m`` points into the half space, Simbody's "direction of
contact"):

- indentation ``d = r - (p - p0).m``;
- contact point (midway between the two surfaces, Sherman et al. 2011) ``c = p - (r - d/2) m``;
- relative velocity of the two bodies' material points at ``c``:
  ``v = (v_p + w_s x (c - p)) - (v_p0 + w_h x (c - p0))``; ``vn = v.n`` (> 0 approaching),
  ``vt = v - vn n``;
- Hertz: ``k = E^(2/3) / 2``,
  ``fh = 4/3 k sqrt(r k) (sqrt(d^2 + cf))^(3/2) (1/2 + 1/2 tanh(bd d))``;
- Hunt-Crossley: ``fn = fh (1 + 3/2 c vn) (1/2 + 1/2 tanh(bv (vn + 2/(3 c))))``;
- friction: ``vs = sqrt(|vt|^2 + cf)``, ``vr = vs / v_trans``,
  ``ff = fn (min(vr, 1) (ud + 2 (us - ud) / (1 + vr^2)) + uv vs)``;
- force on the sphere ``F = fn m - ff vt / vs`` applied at ``c`` (the half space gets ``-F`` at
  the same point).

``E`` stiffness, ``c`` dissipation, ``us/ud/uv`` static/dynamic/viscous friction, ``v_trans``
transition velocity, ``cf`` OpenSim's ``constant_contact_force`` property (the "constant that
enforces non-null derivatives"; named ``derivative_smoothing`` here and in some model files),
``bd`` hertz_smoothing, ``bv`` hunt_crossley_smoothing.

Smoothness: every term is C-infinity except ``min(vr, 1)`` which OpenSim keeps as a true
``min`` -- the friction coefficient has a kink (continuous value, jump in slope) at slip speed
``vs = v_trans``. By default it is kept exactly (``fmin``): CasADi differentiates the active
branch, so gradients and Hessians are exact everywhere except on that one surface. With
``friction_smoothing=eps`` the min becomes ``(a + b - sqrt((a - b)^2 + eps)) / 2`` (within
sqrt(eps)/2 of it): the optimal control problems use eps = 1e-4, because IPOPT warm re-solves of
the predictive gait stall on the kink (measured: a 1-5 % speed change from a predicted gait hit
3000 iterations with the exact min, 16-24 iterations with the smooth one).

ContactHalfSpace convention (OpenSim/Simbody): the solid occupies ``x > 0`` of the half-space
frame (location + body-fixed XYZ orientation on its socket frame); the contact normal ``n`` is
the frame's +x axis and the outward normal is ``m = -x``. The shipped floors,
orientation ``(0, 0, -pi/2)`` on ground, have ``x = (0, -1, 0)``: outward normal ``+y``.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from gaitflow.errors import DataError, ModelError
from gaitflow.io.files import parse_xml
from gaitflow.symbolic.backend import backend as backend_named

__all__ = [
    "SmoothContactParameters",
    "SmoothSphereContact",
    "half_space_plane",
    "read_smooth_contacts",
    "sphere_half_space_force",
]


@dataclass
class SmoothContactParameters:
    """The properties of an OpenSim ``SmoothSphereHalfSpaceForce`` (SI units).

    ``derivative_smoothing`` is OpenSim 4.6's ``constant_contact_force``. Defaults are OpenSim's
    (``SmoothSphereHalfSpaceForce::constructProperties``) for the smoothing constants; the
    physical ones have no default here because a contact model without them is meaningless."""

    stiffness: float
    dissipation: float
    static_friction: float
    dynamic_friction: float
    viscous_friction: float
    transition_velocity: float
    derivative_smoothing: float = 1e-5
    hertz_smoothing: float = 300.0
    hunt_crossley_smoothing: float = 50.0


@dataclass
class SmoothSphereContact:
    """One SmoothSphereHalfSpaceForce: its name, the ContactSphere and ContactHalfSpace it
    connects (geometry names) and its parameters."""

    name: str
    sphere: str
    half_space: str
    parameters: SmoothContactParameters


# OpenSim 4.6 defaults, SmoothSphereHalfSpaceForce::constructProperties (opensim-core
# OpenSim/Simulation/Model/SmoothSphereHalfSpaceForce.cpp).
_OPENSIM_DEFAULTS = {
    "stiffness": 1.0,
    "dissipation": 0.0,
    "static_friction": 0.0,
    "dynamic_friction": 0.0,
    "viscous_friction": 0.0,
    "transition_velocity": 0.01,
    "constant_contact_force": 1e-5,
    "hertz_smoothing": 300.0,
    "hunt_crossley_smoothing": 50.0,
}


# --------------------------------------------------------------------------------------------
# reader
# --------------------------------------------------------------------------------------------


def _geometry_names(roots: Sequence[ET.Element], tag: str) -> set[str]:
    return {e.get("name", "") for root in roots for e in root.iter(tag)}


def _socket(element: ET.Element, tag: str, force: str, path: Path) -> str:
    found = element.find(tag)
    text = None if found is None or found.text is None else found.text.strip()
    if not text:
        raise ModelError(f"{path}: SmoothSphereHalfSpaceForce {force!r} has no <{tag}> (the pre-4.0 Moco "
                         "form with body sockets and contact_sphere_location is not supported)")
    return text.rstrip("/").split("/")[-1]


def _float(element: ET.Element, tag: str, force: str, path: Path) -> float | None:
    found = element.find(tag)
    if found is None or found.text is None or not found.text.strip():
        return None
    try:
        return float(found.text.strip())
    except ValueError:
        raise DataError(f"SmoothSphereHalfSpaceForce {force!r}: <{tag}> is {found.text.strip()!r}, "
                        "expected a number", path=path, key=tag) from None


def _applies_force(element: ET.Element) -> bool:
    applies = element.find("appliesForce")
    if applies is not None and (applies.text or "").strip().lower() == "false":
        return False
    disabled = element.find("isDisabled")  # OpenSim 3.x spelling
    return not (disabled is not None and (disabled.text or "").strip().lower() == "true")


def read_smooth_contacts(osim_path: str | Path,
                         extra_files: Sequence[str | Path] = ()) -> dict[str, SmoothSphereContact]:
    """Every active ``<SmoothSphereHalfSpaceForce>`` of an .osim (in its ``<ForceSet>`` or
    ``<components>``), plus those of ``extra_files`` (OpenSim XML documents holding a
    ``<ForceSet>`` and/or ``<ContactGeometrySet>``, e.g. the Rajagopal example's
    ``*_ContactForceSet.xml`` / ``*_ContactGeometrySet.xml``), keyed by force name.

    Sockets (``/contactgeometryset/heel_r``) are resolved by their last path element, which must
    be a ``ContactSphere`` / ``ContactHalfSpace`` in one of the documents (else ModelError naming
    it). Missing properties take OpenSim 4.6's defaults. Forces with ``appliesForce`` false are
    left out. A legacy ``<derivative_smoothing>`` element is ignored, as OpenSim 4.6 ignores it
    (it reads only ``<constant_contact_force>``); a warning says so when its value differs.
    """
    paths = [Path(osim_path), *(Path(p) for p in extra_files)]
    roots = [parse_xml(p, "OpenSimDocument", "an OpenSim XML document") for p in paths]
    spheres = _geometry_names(roots, "ContactSphere")
    half_spaces = _geometry_names(roots, "ContactHalfSpace")
    contacts: dict[str, SmoothSphereContact] = {}
    for path, root in zip(paths, roots):
        for element in root.iter("SmoothSphereHalfSpaceForce"):
            name = element.get("name", "")
            if not _applies_force(element):
                continue
            if name in contacts:
                raise ModelError(f"{path}: two SmoothSphereHalfSpaceForce elements are named {name!r}")
            sphere = _socket(element, "socket_sphere", name, path)
            half_space = _socket(element, "socket_half_space", name, path)
            if sphere not in spheres:
                raise ModelError(f"{path}: SmoothSphereHalfSpaceForce {name!r} names ContactSphere {sphere!r}, "
                                 f"which is not in {', '.join(str(p) for p in paths)}")
            if half_space not in half_spaces:
                raise ModelError(f"{path}: SmoothSphereHalfSpaceForce {name!r} names ContactHalfSpace "
                                 f"{half_space!r}, which is not in {', '.join(str(p) for p in paths)}")
            values = {}
            for tag, default in _OPENSIM_DEFAULTS.items():
                value = _float(element, tag, name, path)
                values[tag] = default if value is None else value
            legacy = _float(element, "derivative_smoothing", name, path)
            if legacy is not None and legacy != values["constant_contact_force"]:
                warnings.warn(f"{path}: SmoothSphereHalfSpaceForce {name!r}: <derivative_smoothing> "
                              f"{legacy!r} is ignored as in OpenSim 4.6, which uses constant_contact_force="
                              f"{values['constant_contact_force']!r}", stacklevel=2)
            cf = values.pop("constant_contact_force")
            contacts[name] = SmoothSphereContact(name, sphere, half_space,
                                                 SmoothContactParameters(**values, derivative_smoothing=cf))
    return contacts


def half_space_plane(half_space: Any) -> tuple[np.ndarray, np.ndarray]:
    """(point, outward unit normal) of a :class:`gaitflow.model.osim.ContactHalfSpace`, in the
    frame of its body (``half_space.body``; ground coordinates for a floor on ground).

    The importer stores the half-space frame as location + Pinocchio roll-pitch-yaw of its
    rotation in the body frame; the solid is ``x > 0`` of that frame, so the outward normal is
    minus its x axis."""
    rotation = pin.rpy.rpyToMatrix(np.asarray(half_space.orientation, dtype=float))
    return np.asarray(half_space.location, dtype=float).copy(), -rotation[:, 0]


# --------------------------------------------------------------------------------------------
# force law
# --------------------------------------------------------------------------------------------


def _is_zero(x: Any) -> bool:
    return isinstance(x, (int, float, np.floating, np.integer)) and float(x) == 0.0


def sphere_half_space_force(sphere_position: Any, sphere_velocity: Any, radius: Any,
                            plane_point: Any, plane_normal: Any, params: SmoothContactParameters, *,
                            sphere_angular_velocity: Any = None, plane_velocity: Any = None,
                            plane_angular_velocity: Any = None,
                            friction_smoothing: float | None = None,
                            backend: str = "casadi") -> tuple[Any, Any]:
    """Force on the sphere and its application point, both in ground, of OpenSim's
    ``SmoothSphereHalfSpaceForce`` (formulas in the module docstring).

    ``sphere_position`` / ``sphere_velocity``: the sphere centre (m, m/s); ``plane_point`` and
    ``plane_normal``: a point of the half-space surface and its *outward* unit normal (see
    :func:`half_space_plane`). The sliding velocity is taken, as in OpenSim, at the contact
    point: pass the angular velocity of the sphere's body (rad/s, ground) when it rotates, and
    for a half space on a moving body the velocity of the material point at ``plane_point`` and
    the body's angular velocity (defaults: zero, i.e. a non-rotating sphere / a fixed floor).

    ``backend="casadi"`` takes and returns CasADi (SX/MX/DM, 3x1; numbers and parameters may
    be symbolic), ``"numpy"`` takes array-likes and returns float arrays of shape (3,).
    The torque about a body origin ``o`` is ``cross(point - o, force)``.
    """
    xp = backend_named(backend)
    p = xp.vec(sphere_position)
    vp = xp.vec(sphere_velocity)
    p0 = xp.vec(plane_point)
    m = xp.vec(plane_normal)
    r = radius

    indentation = r - xp.dot(p - p0, m)
    point = p - (r - 0.5 * indentation) * m  # c = p + r n - d/2 n, n = -m

    v = vp
    if sphere_angular_velocity is not None:
        v = v + xp.cross(xp.vec(sphere_angular_velocity), point - p)
    if plane_velocity is not None:
        v = v - xp.vec(plane_velocity)
    if plane_angular_velocity is not None:
        v = v - xp.cross(xp.vec(plane_angular_velocity), point - p0)
    n = -m
    vnormal = xp.dot(v, n)
    vtangent = v - vnormal * n

    stiffness = params.stiffness
    c = params.dissipation
    cf = params.derivative_smoothing
    bd = params.hertz_smoothing
    bv = params.hunt_crossley_smoothing
    # Hertz
    k = 0.5 * stiffness ** (2.0 / 3.0)
    fh_pos = (4.0 / 3.0) * k * xp.sqrt(r * k) * xp.sqrt(indentation * indentation + cf) ** 1.5
    fh_smooth = fh_pos * (0.5 + 0.5 * xp.tanh(bd * indentation))
    # Hunt-Crossley (c = 0: 2/(3c) = inf and tanh(inf) = 1, as in the C++ code)
    fhc_pos = fh_smooth * (1.0 + 1.5 * c * vnormal)
    if _is_zero(c):
        fhc_smooth = fhc_pos
    else:
        fhc_smooth = fhc_pos * (0.5 + 0.5 * xp.tanh(bv * (vnormal + 2.0 / (3.0 * c))))
    # friction
    vslip = xp.sqrt(xp.dot(vtangent, vtangent) + cf)
    vrel = vslip / params.transition_velocity
    us, ud, uv = params.static_friction, params.dynamic_friction, params.viscous_friction
    if friction_smoothing is None:  # OpenSim's exact min (a kink at vslip = transition velocity)
        ramp = xp.fmin(vrel, 1.0)
    else:  # smooth min: 1/2 (a + b - sqrt((a - b)^2 + eps)), within sqrt(eps)/2 of min(a, b)
        ramp = 0.5 * (vrel + 1.0 - xp.sqrt((vrel - 1.0) ** 2 + friction_smoothing))
    ff = fhc_smooth * (ramp * (ud + 2.0 * (us - ud) / (1.0 + vrel * vrel)) + uv * vslip)
    force = fhc_smooth * m - ff * vtangent / vslip
    return force, point
