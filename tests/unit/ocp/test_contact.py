"""OpenSim's SmoothSphereHalfSpaceForce in gaitflow.ocp.contact, held against OpenSim 4.6.

OpenSim runs in a child process (tests/opensim_ref.py): at seeded random states (coordinates in
their range clipped to +-0.5, speeds +-0.5 for the gait models / +-0.3 for the constructed one, the
deepest sphere pressed 0-5 mm into the floor) it reports each force's getRecordValues (force and
torque on the sphere's body and on the half space's body, torques about the body origins, in
ground) and the sphere centre's position and velocity, the sphere body's angular velocity and the
half-space frame, all in ground. gaitflow recomputes force and application point from those
kinematics alone; the torques check the application point.

Tolerance: |F - F_osim| <= 1e-9 |F_osim| + 1e-10 N (and the same on torques). The absolute floor
is for spheres far above the floor: there OpenSim's own 1/2 + 1/2 tanh(bd d) cancels to a few
1e-9 and carries its ~1e-16 rounding of tanh, relative 1e-7 of a 1e-6 N force. Reached (seeds
below): relative <= 1e-13 on every loaded (> 1 N) contact of the 2D, Rajagopal and constructed
(sphere and half space both moving and rotating) models, <= 3e-12 down to 1 mN, absolute
<= 1.1e-11 N; torques (hence the application point) the same.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

from gaitflow.errors import ModelError
from gaitflow.model.osim import read_osim
from gaitflow.ocp.contact import (
    SmoothContactParameters,
    SmoothSphereContact,
    half_space_plane,
    read_smooth_contacts,
    sphere_half_space_force,
)

DATA = Path(__file__).resolve().parents[3] / "data"
GAIT2D = DATA / "opensim_moco_2d_walking/2D_gait.osim"
RAJAGOPAL = DATA / "opensim_rajagopal_walk/subject_walk_scaled.osim"
RAJAGOPAL_EXTRA = [DATA / "opensim_rajagopal_walk/subject_walk_scaled_ContactGeometrySet.xml",
                   DATA / "opensim_rajagopal_walk/subject_walk_scaled_ContactForceSet.xml"]
SHIPPED = SmoothContactParameters(stiffness=3067776.0, dissipation=2.0, static_friction=0.8,
                                  dynamic_friction=0.8, viscous_friction=0.5, transition_velocity=0.2)
# non-default everything, static > dynamic friction (both friction branches differ)
CONSTRUCTED = {"stiffness": 2e6, "dissipation": 1.5, "static_friction": 0.9, "dynamic_friction": 0.6,
               "viscous_friction": 0.3, "transition_velocity": 0.1, "derivative_smoothing": 1e-4,
               "hertz_smoothing": 250.0, "hunt_crossley_smoothing": 40.0}
RTOL, ATOL = 1e-9, 1e-10


# --------------------------------------------------------------------------------------------
# reader
# --------------------------------------------------------------------------------------------


def test_read_smooth_contacts_2d_model() -> None:
    contacts = read_smooth_contacts(GAIT2D)
    assert sorted(contacts) == ["contactFront_l", "contactFront_r", "contactHeel_l", "contactHeel_r"]
    assert contacts["contactHeel_r"] == SmoothSphereContact("contactHeel_r", "heel_r", "floor", SHIPPED)
    assert {c.sphere for c in contacts.values()} == {"heel_r", "heel_l", "front_r", "front_l"}
    assert all(c.half_space == "floor" and c.parameters == SHIPPED for c in contacts.values())
    spheres = read_osim(GAIT2D).contact_spheres
    assert all(c.sphere in spheres for c in contacts.values())


def test_read_smooth_contacts_with_separate_contact_files() -> None:
    contacts = read_smooth_contacts(RAJAGOPAL, RAJAGOPAL_EXTRA)
    assert len(contacts) == 12
    heel = contacts["contactHeel_r"]
    assert (heel.sphere, heel.half_space) == ("heel_r", "floor")
    # the file has no constant_contact_force: OpenSim's default
    assert heel.parameters == SmoothContactParameters(1e6, 2.0, 0.8, 0.8, 0.5, 0.2, 1e-5, 300.0, 50.0)
    with pytest.raises(ModelError, match="heel_r"):  # the geometry lives in the other file
        read_smooth_contacts(RAJAGOPAL, RAJAGOPAL_EXTRA[1:])


def _write_model(tmp_path: Path, force_xml: str) -> Path:
    path = tmp_path / "m.osim"
    path.write_text(f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40600"><Model name="m">
 <components>{force_xml}</components>
 <ForceSet name="forceset"><objects/></ForceSet>
 <ContactGeometrySet name="contactgeometryset"><objects>
  <ContactSphere name="ball"><socket_frame>/ground</socket_frame><radius>0.02</radius></ContactSphere>
  <ContactHalfSpace name="floor"><socket_frame>/ground</socket_frame></ContactHalfSpace>
 </objects></ContactGeometrySet>
</Model></OpenSimDocument>""")
    return path


def test_read_smooth_contacts_defaults_and_errors(tmp_path: Path) -> None:
    bare = ("<SmoothSphereHalfSpaceForce name='c'><socket_sphere>/contactgeometryset/ball</socket_sphere>"
            "<socket_half_space>/contactgeometryset/floor</socket_half_space>{}</SmoothSphereHalfSpaceForce>")
    contacts = read_smooth_contacts(_write_model(tmp_path, bare.format("<stiffness>5e5</stiffness>")))
    assert contacts["c"].parameters == SmoothContactParameters(5e5, 0.0, 0.0, 0.0, 0.0, 0.01, 1e-5, 300.0, 50.0)
    cf = read_smooth_contacts(
        _write_model(tmp_path, bare.format("<constant_contact_force>2e-5</constant_contact_force>")))
    assert cf["c"].parameters.derivative_smoothing == 2e-5
    with pytest.warns(UserWarning, match="ignored as in OpenSim 4.6"):
        legacy = read_smooth_contacts(
            _write_model(tmp_path, bare.format("<derivative_smoothing>1e-3</derivative_smoothing>")))
    assert legacy["c"].parameters.derivative_smoothing == 1e-5
    assert read_smooth_contacts(_write_model(tmp_path, bare.format("<appliesForce>false</appliesForce>"))) == {}
    unknown = bare.replace("/ball<", "/toe_r<").format("")
    with pytest.raises(ModelError, match="'toe_r'"):
        read_smooth_contacts(_write_model(tmp_path, unknown))
    swapped = bare.replace("/ball<", "/floor<", 1).format("")
    with pytest.raises(ModelError, match="ContactSphere 'floor'"):
        read_smooth_contacts(_write_model(tmp_path, swapped))
    with pytest.raises(ModelError, match="two SmoothSphereHalfSpaceForce"):
        read_smooth_contacts(_write_model(tmp_path, bare.format("") * 2))


# --------------------------------------------------------------------------------------------
# against OpenSim
# --------------------------------------------------------------------------------------------


def _ours(record: dict, plane: tuple[np.ndarray, np.ndarray] | None = None, backend: str = "numpy"):
    point, normal = plane if plane is not None else (record["half_space_point"], -record["half_space_rotation"][:, 0])
    params = SmoothContactParameters(**record["parameters"])
    force, at = sphere_half_space_force(
        record["centre"], record["centre_velocity"], record["radius"], point, normal, params,
        sphere_angular_velocity=record["sphere_angular_velocity"],
        plane_velocity=record["half_space_point_velocity"],
        plane_angular_velocity=record["half_space_angular_velocity"], backend=backend)
    return np.asarray(force, dtype=float).reshape(3), np.asarray(at, dtype=float).reshape(3)


def _slip(record: dict, at: np.ndarray) -> tuple[float, float]:
    """Slip speed and normal approach speed (into the half space) of the contact point."""
    n = record["half_space_rotation"][:, 0]
    v = (record["centre_velocity"] + np.cross(record["sphere_angular_velocity"], at - record["centre"])
         - record["half_space_point_velocity"]
         - np.cross(record["half_space_angular_velocity"], at - record["half_space_point"]))
    return float(np.linalg.norm(v - v.dot(n) * n)), float(v.dot(n))


CASES = {
    "2d": ("smooth_contact_forces", {"model": str(GAIT2D), "seed": 11, "n": 40}),
    "rajagopal": ("smooth_contact_forces", {"model": str(RAJAGOPAL), "seed": 12, "n": 25,
                                            "extra_files": [str(p) for p in RAJAGOPAL_EXTRA]}),
    "constructed": ("smooth_contact_constructed", {
        "seed": 13, "n": 40, "speed_scale": 0.3, "parameters": CONSTRUCTED, "radius": 0.03,
        "sphere_location": [0.01, 0.02, -0.03], "half_space_location": [0.1, -0.05, 0.2],
        "half_space_orientation": [0.4, -0.7, 1.1]}),
    "constructed_undamped": ("smooth_contact_constructed", {
        "seed": 14, "n": 20, "speed_scale": 0.3,
        "parameters": {**CONSTRUCTED, "dissipation": 0.0, "static_friction": 0.7, "dynamic_friction": 0.7},
        "radius": 0.05, "sphere_location": [0.0, 0.0, 0.0], "half_space_location": [0.0, 0.0, 0.0],
        "half_space_orientation": [0.0, 0.0, -np.pi / 2]}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_force_matches_opensim(case: str, opensim_ref) -> None:
    name, kwargs = CASES[case]
    ref = opensim_ref(name, **kwargs)
    # the 2D floor from gaitflow's own importer: checks the half-space convention independently
    plane = half_space_plane(read_osim(GAIT2D).contact_half_spaces["floor"]) if case == "2d" else None
    active, slips, approach, worst = 0, [], [], 0.0
    for state in ref["states"]:
        for force_name, record in state.items():
            assert record["labels"][:3] == [f"{force_name}.Sphere.force.{x}" for x in "XYZ"]
            f_sphere, t_sphere, f_half, t_half = np.split(record["values"], 4)
            force, at = _ours(record, plane)
            torque = np.cross(at - record["sphere_body_origin"], force)
            torque_half = np.cross(at - record["half_space_body_origin"], -force)
            for ours, theirs in ((force, f_sphere), (torque, t_sphere), (-force, f_half), (torque_half, t_half)):
                err = np.linalg.norm(ours - theirs)
                assert err <= RTOL * np.linalg.norm(theirs) + ATOL, (force_name, ours, theirs)
            if np.linalg.norm(f_sphere) > 1.0:
                active += 1
                worst = max(worst, np.linalg.norm(force - f_sphere) / np.linalg.norm(f_sphere))
                s, a = _slip(record, at)
                slips.append(s)
                approach.append(a)
    # the samples cover real contact: many loaded spheres, slipping below and above the
    # transition velocity, approaching and separating
    assert active >= 10
    vt = CASES[case][1].get("parameters", {}).get("transition_velocity", 0.2)
    assert min(slips) < vt < max(slips)
    assert min(approach) < 0.0 < max(approach)
    assert worst < 1e-12
    print(f"{case}: {active} loaded contacts, worst relative force error {worst:.1e}, "
          f"slip {min(slips):.3f}-{max(slips):.3f} m/s, approach {min(approach):.2f}-{max(approach):.2f} m/s")


def test_floor_convention_matches_opensim(opensim_ref) -> None:
    """OpenSim's ContactHalfSpace is the solid x > 0 of its frame: the outward normal is -x."""
    name, kwargs = CASES["2d"]
    record = next(iter(opensim_ref(name, **kwargs)["states"][0].values()))
    point, normal = half_space_plane(read_osim(GAIT2D).contact_half_spaces["floor"])
    np.testing.assert_allclose(normal, [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(normal, -record["half_space_rotation"][:, 0], atol=1e-15)
    np.testing.assert_allclose(point, record["half_space_point"], atol=1e-15)


# --------------------------------------------------------------------------------------------
# properties of the force law
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("normal", [[0.0, 1.0, 0.0], [0.3, 0.9, -0.2]])
def test_resting_sphere_carries_its_weight(normal) -> None:
    weight, radius = 700.0, 0.035
    m = np.array(normal) / np.linalg.norm(normal)
    plane_point = np.array([0.2, -0.1, 0.4])
    tangent = np.cross(m, [1.0, 0.0, 0.0])

    def centre(depth: float) -> np.ndarray:
        return plane_point + 0.3 * tangent + (radius - depth) * m

    def normal_force(depth: float) -> float:
        force, _ = sphere_half_space_force(centre(depth), np.zeros(3), radius, plane_point, m, SHIPPED,
                                           backend="numpy")
        return float(force @ m)

    depth = brentq(lambda d: normal_force(d) - weight, 0.0, 0.05, xtol=1e-15, rtol=1e-15)
    assert 0.005 < depth < 0.03  # 700 N on one 35 mm heel sphere: ~19 mm
    force, at = sphere_half_space_force(centre(depth), np.zeros(3), radius, plane_point, m, SHIPPED,
                                        backend="numpy")
    np.testing.assert_allclose(force, weight * m, rtol=0, atol=1e-9 * weight)
    assert np.linalg.norm(force - (force @ m) * m) == 0.0  # no slip, no friction
    # applied midway through the overlap, on the sphere's axis along the normal
    np.testing.assert_allclose(at, centre(depth) - (radius - depth / 2) * m, atol=1e-15)
    np.testing.assert_allclose((at - plane_point) @ m, -depth / 2, atol=1e-15)
    sym, _ = sphere_half_space_force(ca.DM(centre(depth)), ca.DM.zeros(3), radius, plane_point, m, SHIPPED)
    np.testing.assert_allclose(np.array(sym).ravel(), force, rtol=1e-14, atol=1e-12)


def _symbolic():
    p, v, w = ca.SX.sym("p", 3), ca.SX.sym("v", 3), ca.SX.sym("w", 3)
    force, at = sphere_half_space_force(p, v, 0.035, [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], SHIPPED,
                                        sphere_angular_velocity=w)
    x = ca.vertcat(p, v, w)
    out = ca.vertcat(force, at)
    return ca.Function("contact", [x], [out]), x, out


def test_casadi_is_twice_differentiable_and_equals_numpy() -> None:
    fun, x, out = _symbolic()
    weights = ca.DM([1.0, 2.0, -1.0, 0.5, 0.3, 0.7])
    scalar = ca.dot(weights, out)
    hess_fun = ca.Function("contact_hessian", [x], [ca.hessian(scalar, x)[0], ca.jacobian(out, x)])
    rng = np.random.default_rng(5)
    for heightd, slip in [(-0.004, 0.05), (-0.002, 0.6), (0.0, 0.15), (0.01, 1.0), (-0.001, 0.0)]:
        for _ in range(4):
            direction = rng.normal(size=3)
            direction[1] = 0.0
            direction /= np.linalg.norm(direction)
            p = np.array([rng.uniform(-1, 1), 0.035 + heightd, rng.uniform(-1, 1)])
            v = slip * direction + np.array([0.0, rng.uniform(-0.5, 0.5), 0.0])
            w = rng.normal(size=3) * 0.1
            xv = np.concatenate([p, v, w])
            hess, jac = hess_fun(xv)
            assert np.all(np.isfinite(np.array(hess))) and np.all(np.isfinite(np.array(jac)))
            sym = np.array(fun(xv)).ravel()
            force, at = sphere_half_space_force(p, v, 0.035, [0.0, 0.0, 0.0], [0.0, 1.0, 0.0], SHIPPED,
                                                sphere_angular_velocity=w, backend="numpy")
            num = np.concatenate([force, at])
            np.testing.assert_allclose(sym, num, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(num).max()))


def test_casadi_derivatives_match_finite_differences() -> None:
    fun, x, out = _symbolic()
    jac = ca.Function("contact_jacobian", [x], [ca.jacobian(out, x)])
    xv = np.array([0.1, 0.032, -0.2, 0.3, -0.05, 0.1, 0.2, -0.1, 0.4])
    h = 1e-7
    fd = np.column_stack([(np.array(fun(xv + h * e)) - np.array(fun(xv - h * e))).ravel() / (2 * h)
                          for e in np.eye(9)])
    np.testing.assert_allclose(np.array(jac(xv)), fd, rtol=1e-6, atol=1e-6 * np.abs(fd).max())


def test_symbolic_parameters_and_backend_errors() -> None:
    stiffness = ca.SX.sym("E")
    params = SmoothContactParameters(stiffness, 2.0, 0.8, 0.8, 0.5, 0.2)
    force, _ = sphere_half_space_force([0, 0.03, 0], [0.1, 0, 0], 0.035, [0, 0, 0], [0, 1, 0], params)
    value = np.array(ca.Function("f", [stiffness], [force])(SHIPPED.stiffness)).ravel()
    numeric, _ = sphere_half_space_force([0, 0.03, 0], [0.1, 0, 0], 0.035, [0, 0, 0], [0, 1, 0], SHIPPED,
                                         backend="numpy")
    np.testing.assert_allclose(value, numeric, rtol=1e-13)
    with pytest.raises(ValueError, match="backend"):
        sphere_half_space_force([0, 0, 0], [0, 0, 0], 0.03, [0, 0, 0], [0, 1, 0], SHIPPED, backend="jax")
    with pytest.raises(ValueError, match="3-vector"):
        sphere_half_space_force([0, 0], [0, 0, 0], 0.03, [0, 0, 0], [0, 1, 0], SHIPPED, backend="numpy")


def test_friction_smoothing_is_close_to_the_exact_min() -> None:
    """The OCPs' smooth min differs from OpenSim's min(vr, 1) by at most sqrt(eps)/2 in the friction
    ramp: with mu = 0.8 and eps = 1e-4 the tangential force changes by <= 0.5 % of the normal force."""
    from gaitflow.ocp.contact import SmoothContactParameters, sphere_half_space_force

    params = SmoothContactParameters(3067776.0, 2.0, 0.8, 0.8, 0.5, 0.2)
    worst = 0.0
    for slip in np.linspace(0.0, 0.6, 61):
        args = (np.array([0.0, 0.03, 0.0]), np.array([slip, 0.0, 0.0]), 0.035, np.zeros(3), np.array([0.0, 1.0, 0.0]),
                params)
        exact, _ = sphere_half_space_force(*args, backend="numpy")
        smooth, _ = sphere_half_space_force(*args, backend="numpy", friction_smoothing=1e-4)
        assert smooth[1] == exact[1]  # normal force untouched
        worst = max(worst, abs(smooth[0] - exact[0]) / exact[1])
    assert 0.0 < worst <= 0.8 * 0.5 * 1e-2 + 1e-12
