"""gaitflow.muscles.paths / wrapping: musculotendon path geometry given body poses.

Reading (every shipped model, OpenSim 3.0 and 4.x layouts), the OpenSim rules on small
hand-made geometries (conditional/moving points, cylinder wrapping with quadrants, finite
length and PathWrap ranges), bad input, and lengths held against OpenSim 4.6 at random
poses of every shipped model and of random synthetic cylinder / sphere wraps.

OpenSim cannot share a process with the casadi gaitflow uses (both bundle a libcasadi of the
same soname, see tests/opensim_ref.py), so the OpenSim side runs in a child interpreter
(``path_states`` and ``path_synthetic_wraps`` of tests/opensim_ref.py, through the
``opensim_ref`` fixture), which removes OpenSim's log file sink right after importing it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gaitflow.errors import DataError, ModelError
from gaitflow.muscles import wrapping as W
from gaitflow.muscles.paths import (
    ConditionalPathPoint,
    MovingPathPoint,
    MusclePath,
    PathPoint,
    PathWrap,
    path_length,
    path_points_in_ground,
    read_muscle_paths,
    read_wrap_objects,
)

ROOT = Path(__file__).resolve().parents[3]
DATA = ROOT / "data"
RAJAGOPAL = DATA / "opensim_rajagopal_walk/subject_walk_scaled.osim"
MOCO18 = DATA / "opensim_moco_18musc_walk/subject_walk_armless_18musc.osim"
GAIT1018 = DATA / "opensim_gait10dof18musc/moco/walk_gait1018_subject01.osim"
GAIT2D = DATA / "opensim_moco_2d_walking/2D_gait.osim"
GAIT2392 = DATA / "ceinms_rt_subject06_walk45/gait2392.osim"
MODELS = {"rajagopal": RAJAGOPAL, "moco18": MOCO18, "gait1018": GAIT1018, "gait2d": GAIT2D, "gait2392": GAIT2392}
# muscles, path points (all kinds), ConditionalPathPoints, MovingPathPoints, wrap objects, PathWraps
COUNTS = {
    "rajagopal": (80, 288, 0, 0, 44, 46),
    "moco18": (18, 60, 0, 0, 40, 16),
    "gait1018": (18, 60, 8, 4, 0, 0),
    "gait2d": (18, 60, 8, 4, 0, 0),
    "gait2392": (92, 322, 26, 8, 0, 0),
}


def _identity(body: str) -> tuple[np.ndarray, np.ndarray]:
    return np.eye(3), np.zeros(3)


# --------------------------------------------------------------------------- reading
@pytest.mark.parametrize("key", list(MODELS))
def test_read_every_shipped_model(key: str) -> None:
    paths = read_muscle_paths(MODELS[key])
    wraps = read_wrap_objects(MODELS[key])
    points = [p for path in paths.values() for p in path.points]
    counts = (
        len(paths),
        len(points),
        sum(isinstance(p, ConditionalPathPoint) for p in points),
        sum(isinstance(p, MovingPathPoint) for p in points),
        len(wraps),
        sum(len(path.wraps) for path in paths.values()),
    )
    assert counts == COUNTS[key]
    assert "default" not in paths  # the <defaults> template of the OpenSim 3 files
    assert all(isinstance(w, W.WrapCylinder) for w in wraps.values())
    for w in wraps.values():
        assert np.allclose(w.rotation @ w.rotation.T, np.eye(3), atol=1e-14)
        assert w.radius > 0 and w.length > 0 and w.quadrant in ("all", "+x", "-x", "x", "+y", "-y", "y")
    for path in paths.values():
        assert len(path.points) >= 2 and all(p.location.shape == (3,) for p in path.points)
        assert all(pw.wrap_object in wraps for pw in path.wraps)


def test_rajagopal_spot_values() -> None:
    paths = read_muscle_paths(RAJAGOPAL)
    wraps = read_wrap_objects(RAJAGOPAL)
    glmax = paths["glmax1_r"]
    assert [p.body for p in glmax.points] == ["pelvis", "pelvis", "femur_r", "femur_r"]
    assert np.allclose(glmax.points[0].location, [-0.14160499555930001, 0.038999944589250005, 0.060890171237379997])
    assert glmax.wraps == [PathWrap("Gmax1_at_pelvis_r", "hybrid", (-1, -1))]
    assert glmax.coordinates == []
    cyl = wraps["Gmax1_at_pelvis_r"]
    assert cyl.body == "pelvis" and cyl.quadrant == "-x" and (cyl.wrap_axis, cyl.wrap_sign) == (0, -1)
    assert cyl.radius == 0.04511134994154839 and cyl.length == 0.1661360570978975
    assert np.allclose(cyl.translation, [-0.088575017531, -0.11191288447350001, 0.065973364928599995])
    assert np.allclose(cyl.rotation, W.body_fixed_xyz([-0.6, 0.45, 0.0]))
    ranges = {pw.range for path in paths.values() for pw in path.wraps}
    assert ranges == {(-1, -1), (2, 3)}


@pytest.mark.parametrize("model", [GAIT1018, GAIT2D], ids=["3.0 layout", "4.0 layout"])
def test_conditional_and_moving_points(model: Path) -> None:
    paths = read_muscle_paths(model)
    psoas = paths["iliopsoas_r"] if "iliopsoas_r" in paths else paths["psoas_r"]
    via = [p for p in psoas.points if isinstance(p, ConditionalPathPoint)]
    assert [(p.coordinate, p.range) for p in via] == [("hip_flexion_r", (-1.5708, 0.785398))]
    assert psoas.coordinates == ["hip_flexion_r"]
    rf = paths["rect_fem_r"]
    moving = [p for p in rf.points if isinstance(p, MovingPathPoint)]
    assert len(moving) == 1 and moving[0].body == "tibia_r"
    mp = moving[0]
    assert (mp.x_coordinate, mp.y_coordinate, mp.z_coordinate) == ("knee_angle_r",) * 3
    assert mp.x_range == mp.y_range == mp.z_range and mp.x_range[0] < mp.x_range[1]
    assert rf.coordinates == ["knee_angle_r"]
    # the knee splines (times the MultiplierFunction scale) at 0 rad
    scale = 0.988523 if model == GAIT1018 else 0.966732152034662
    assert mp.x(0.0) == pytest.approx(0.0617576 * scale, abs=1e-15)
    assert mp.z(0.3) == pytest.approx(0.0014 * scale, abs=1e-15)


# --------------------------------------------------------------------------- evaluation rules
def _straight(points: list[np.ndarray]) -> float:
    return float(sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:])))


def test_straight_path_with_poses() -> None:
    rot = W.body_fixed_xyz([0.3, -0.2, 1.1])
    poses = {"a": (np.eye(3), np.array([0.0, 1.0, 0.0])), "b": (rot, np.array([0.1, 0.2, 0.3]))}
    path = MusclePath("m", [PathPoint("p1", "a", np.array([0.1, 0.0, 0.0])),
                             PathPoint("p2", "ground", np.array([0.0, 0.5, 0.0])),
                             PathPoint("p3", "b", np.array([0.0, 0.0, 0.2]))])
    ground = [np.array([0.1, 1.0, 0.0]), np.array([0.0, 0.5, 0.0]), rot @ [0.0, 0.0, 0.2] + [0.1, 0.2, 0.3]]
    assert path_length(path, {}, poses.__getitem__, {}) == pytest.approx(_straight(ground), abs=1e-15)
    assert np.allclose(path_points_in_ground(path, {}, poses.__getitem__, {}), ground, atol=1e-15)


def test_conditional_point_active_within_range_and_tolerance() -> None:
    via = ConditionalPathPoint("via", "ground", np.array([0.0, 1.0, 0.0]), "q", (-0.5, 0.5))
    path = MusclePath("m", [PathPoint("a", "ground", np.zeros(3)), via,
                             PathPoint("b", "ground", np.array([2.0, 0.0, 0.0]))], [], ["q"])
    bent, straight = 1.0 + math.sqrt(5.0), 2.0
    for q, expected in [(0.0, bent), (0.5, bent), (0.5 + 0.9e-5, bent), (0.5 + 1.1e-5, straight),
                        (-0.5 - 0.9e-5, bent), (-0.6, straight)]:
        assert path_length(path, {}, _identity, {"q": q}) == pytest.approx(expected, abs=1e-15), q
    with pytest.raises(KeyError, match="coordinate 'q'"):
        path_length(path, {}, _identity, {})


def test_moving_point_functions_clamped_to_coordinate_range() -> None:
    from gaitflow.model.functions import LinearFunction

    moving = MovingPathPoint("mv", "ground", np.array([9.0, 9.0, 9.0]), x=LinearFunction(2.0, 0.0),
                             y=LinearFunction(0.0, 1.0), z=None, x_coordinate="q", y_coordinate=None,
                             x_range=(-1.0, 0.5))
    path = MusclePath("m", [PathPoint("a", "ground", np.zeros(3)), moving], [], ["q"])
    # x = 2 q (q clamped to [-1, 0.5]), y = f(0) = 1 without a coordinate, z = 0 without a function
    for q, x in [(0.25, 0.5), (0.5, 1.0), (3.0, 1.0), (-2.0, -2.0)]:
        assert path_length(path, {}, _identity, {"q": q}) == pytest.approx(math.hypot(x, 1.0), abs=1e-15)


R = 0.05


def _cylinder(quadrant: str = "all", length: float = 0.5, translation=(0.0, 0.0, 0.0)) -> W.WrapCylinder:
    return W.WrapCylinder("cyl", "ground", np.eye(3), np.array(translation), R, length, quadrant)


def _two_point_path(p1, p2, wraps=("cyl",), extra=None) -> MusclePath:
    points = [PathPoint("p1", "ground", np.array(p1, float))]
    points += [PathPoint(f"x{i}", "ground", np.array(p, float)) for i, p in enumerate(extra or [])]
    points.append(PathPoint("p2", "ground", np.array(p2, float)))
    return MusclePath("m", points, [PathWrap(w) for w in wraps])


def _over_the_top(d1: np.ndarray) -> tuple[float, float]:
    """(length over the +y side, length round the -y side) for P1 = d1, P2 = mirror of d1 in x."""
    d = float(np.hypot(d1[0], d1[1]))
    phi, a, tangent = math.atan2(d1[1], d1[0]), math.acos(R / d), math.sqrt(d * d - R * R)
    return 2 * tangent + R * (math.pi - 2 * phi - 2 * a), 2 * tangent + R * (math.pi + 2 * phi - 2 * a)


def test_cylinder_wrap_quadrants_match_geometry() -> None:
    p1, p2 = np.array([0.1, 0.02, 0.0]), np.array([-0.1, 0.02, 0.0])
    top, bottom = _over_the_top(p1)
    path = _two_point_path(p1, p2)
    lengths = {q: path_length(path, {"cyl": _cylinder(q)}, _identity, {}) for q in ("all", "+y", "-y", "+x", "-x")}
    assert lengths["all"] == pytest.approx(top, abs=1e-15)  # mandatory: the line penetrates
    assert lengths["+y"] == pytest.approx(top, abs=1e-15)
    assert lengths["-y"] == pytest.approx(bottom, abs=1e-15)  # pushed round the active side
    # p1 on +x, p2 on -x: one end on the active side and the line penetrates: mandatory, and
    # OpenSim's choice of tangent points sends "+x" over the top, "-x" round the bottom
    assert lengths["+x"] == pytest.approx(top, abs=1e-15)
    assert lengths["-x"] == pytest.approx(bottom, abs=1e-15)
    # points on the +y side, the line clear of the cylinder: no wrap for "all" or "+y", but
    # with "-y" both ends are on the inactive side and OpenSim always wraps round -y
    high = _two_point_path([0.1, 0.06, 0.0], [-0.1, 0.06, 0.0])
    straight = 0.2
    assert path_length(high, {"cyl": _cylinder("all")}, _identity, {}) == pytest.approx(straight, abs=1e-15)
    assert path_length(high, {"cyl": _cylinder("+y")}, _identity, {}) == pytest.approx(straight, abs=1e-15)
    assert path_length(high, {"cyl": _cylinder("-y")}, _identity, {}) == pytest.approx(
        _over_the_top(np.array([0.1, 0.06]))[1], abs=1e-15)


def test_cylinder_finite_length_and_inside_radius() -> None:
    top, _ = _over_the_top(np.array([0.1, 0.02]))
    for z, expected in [(0.2, top), (0.26, 0.2)]:  # half length 0.25: wraps on the cylinder only
        path = _two_point_path([0.1, 0.02, z], [-0.1, 0.02, z])
        assert path_length(path, {"cyl": _cylinder()}, _identity, {}) == pytest.approx(expected, abs=1e-15), z
    # the penetration test uses the axis segment: past the end the line misses it
    assert path_length(_two_point_path([0.1, 0.02, 0.3], [-0.1, 0.02, 0.3]),
                       {"cyl": _cylinder(length=0.5)}, _identity, {}) == pytest.approx(0.2, abs=1e-15)
    inside = _two_point_path([0.03, 0.0, 0.0], [-0.1, 0.02, 0.0])  # p1 within the radius
    assert path_length(inside, {"cyl": _cylinder()}, _identity, {}) == pytest.approx(
        math.hypot(0.13, 0.02), abs=1e-15)


def test_pathwrap_range_limits_the_segments() -> None:
    # p1 -> x0 passes through the cylinder, x0 -> p2 does not
    p1, x0, p2 = [0.1, 0.02, 0.0], [-0.1, 0.02, 0.0], [-0.1, 0.3, 0.0]
    wraps = {"cyl": _cylinder()}
    top, _ = _over_the_top(np.array([0.1, 0.02]))
    for rng, expected in [((-1, -1), top + 0.28), ((1, 2), top + 0.28), ((2, 3), 0.2 + 0.28), ((2, -1), 0.48)]:
        path = MusclePath("m", [PathPoint("p1", "ground", np.array(p1)), PathPoint("x0", "ground", np.array(x0)),
                                 PathPoint("p2", "ground", np.array(p2))], [PathWrap("cyl", "hybrid", rng)])
        assert path_length(path, wraps, _identity, {}) == pytest.approx(expected, abs=1e-15), rng


def test_wrapped_points_lie_on_the_surface() -> None:
    rot = W.body_fixed_xyz([0.2, -0.4, 0.3])
    cyl = W.WrapCylinder("cyl", "bone", rot, np.array([0.01, -0.02, 0.03]), R, 0.5, "all")
    pose = {"bone": (W.body_fixed_xyz([1.0, 0.5, -0.3]), np.array([0.3, 0.9, -0.2]))}

    def ground(local):
        r, p = pose["bone"]
        return r @ (rot @ np.asarray(local) + [0.01, -0.02, 0.03]) + p

    path = MusclePath("m", [PathPoint("p1", "bone", rot @ [0.1, 0.02, 0.03] + [0.01, -0.02, 0.03]),
                             PathPoint("p2", "bone", rot @ [-0.1, 0.03, -0.05] + [0.01, -0.02, 0.03])],
                      [PathWrap("cyl")])
    points = path_points_in_ground(path, {"cyl": cyl}, pose.__getitem__, {})
    assert np.allclose(points[0], ground([0.1, 0.02, 0.03])) and np.allclose(points[-1], ground([-0.1, 0.03, -0.05]))
    r, p = pose["bone"]
    local = (rot.T @ (r.T @ (points[1:-1] - p).T - np.array([[0.01], [-0.02], [0.03]]))).T  # wrap frame
    assert len(local) > 10 and np.allclose(np.hypot(local[:, 0], local[:, 1]), R, atol=1e-12)
    polyline = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
    assert polyline == pytest.approx(path_length(path, {"cyl": cyl}, pose.__getitem__, {}), abs=2e-5)


def test_sphere_wrap_great_circle() -> None:
    sphere = W.WrapSphere("sph", "ground", np.eye(3), np.zeros(3), R, "all")
    p1, p2 = np.array([0.1, 0.02, 0.0]), np.array([-0.1, 0.02, 0.0])
    top, _ = _over_the_top(p1)  # the great circle in z = 0 is the cylinder's cross-section
    path = _two_point_path(p1, p2, wraps=("sph",))
    assert path_length(path, {"sph": sphere}, _identity, {}) == pytest.approx(top, abs=1e-15)


def test_unimplemented_surface_is_an_error() -> None:
    ellipsoid = W.WrapEllipsoid("ell", "ground", np.eye(3), np.zeros(3), dimensions=np.full(3, R))
    path = _two_point_path([0.1, 0.02, 0.0], [-0.1, 0.02, 0.0], wraps=("ell",))
    with pytest.raises(ModelError, match="WrapEllipsoid 'ell'"):
        path_length(path, {"ell": ellipsoid}, _identity, {})
    with pytest.raises(ModelError, match="'nope'"):
        path_length(_two_point_path([0, 0, 0], [1, 0, 0], wraps=("nope",)), {}, _identity, {})


# --------------------------------------------------------------------------- bad input
def _model_file(tmp_path: Path, points: str, wrap_objects: str = "", pathwraps: str = "") -> Path:
    text = f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <Model name="synthetic">
    <Ground name="ground" />
    <BodySet name="bodyset"><objects>
      <Body name="femur_r"><mass>1</mass>
        <WrapObjectSet name="wrapobjectset"><objects>{wrap_objects}</objects></WrapObjectSet>
      </Body>
    </objects></BodySet>
    <ForceSet name="forceset"><objects>
      <Thelen2003Muscle name="vas_r">
        <GeometryPath name="path">
          <PathPointSet><objects>{points}</objects></PathPointSet>
          <PathWrapSet><objects>{pathwraps}</objects></PathWrapSet>
        </GeometryPath>
      </Thelen2003Muscle>
    </objects></ForceSet>
  </Model>
</OpenSimDocument>
"""
    path = tmp_path / "synthetic.osim"
    path.write_text(text)
    return path


_GOOD = """<PathPoint name="vas_r-P1"><socket_parent_frame>/bodyset/femur_r</socket_parent_frame>
<location>0 0 0</location></PathPoint>
<PathPoint name="vas_r-P2"><socket_parent_frame>/ground</socket_parent_frame><location>0 1 0</location></PathPoint>"""


def test_point_on_missing_body_names_muscle_point_and_body(tmp_path: Path) -> None:
    bad = _GOOD.replace("/ground", "/bodyset/tibia_r")
    with pytest.raises(ModelError, match=r"PathPoint 'vas_r-P2' of muscle 'vas_r'.*body 'tibia_r'"):
        read_muscle_paths(_model_file(tmp_path, bad))
    paths = read_muscle_paths(_model_file(tmp_path, _GOOD))
    assert [p.body for p in paths["vas_r"].points] == ["femur_r", "ground"]


def test_unknown_wrap_object_type_is_named(tmp_path: Path) -> None:
    wrap = '<WrapCone name="cone_r"><radius>0.1</radius></WrapCone>'
    with pytest.raises(ModelError, match=r"'cone_r'.*WrapCone"):
        read_wrap_objects(_model_file(tmp_path, _GOOD, wrap))


def test_bad_quadrant_and_missing_wrap_object(tmp_path: Path) -> None:
    wrap = '<WrapCylinder name="cyl"><quadrant>up</quadrant><radius>0.1</radius></WrapCylinder>'
    with pytest.raises(ModelError, match=r"WrapCylinder 'cyl'.*quadrant 'up'"):
        read_wrap_objects(_model_file(tmp_path, _GOOD, wrap))
    pathwrap = "<PathWrap><wrap_object>missing_cyl</wrap_object><range>-1 -1</range></PathWrap>"
    with pytest.raises(ModelError, match=r"muscle 'vas_r'.*'missing_cyl'"):
        read_muscle_paths(_model_file(tmp_path, _GOOD, "", pathwrap))


def test_defaults_and_unknown_point_type(tmp_path: Path) -> None:
    wrap = '<WrapCylinder name="cyl" />'  # OpenSim defaults: radius 1, length 1, quadrant all
    cyl = read_wrap_objects(_model_file(tmp_path, _GOOD, wrap))["cyl"]
    assert (cyl.radius, cyl.length, cyl.quadrant, cyl.active) == (1.0, 1.0, "all", True)
    assert np.array_equal(cyl.rotation, np.eye(3)) and np.array_equal(cyl.translation, np.zeros(3))
    odd = _GOOD.replace("PathPoint", "SlidingPathPoint")
    with pytest.raises(ModelError, match="SlidingPathPoint"):
        read_muscle_paths(_model_file(tmp_path, odd))


def test_unreadable_files(tmp_path: Path) -> None:
    broken = tmp_path / "broken.osim"
    broken.write_text("<OpenSimDocument><Model>")
    with pytest.raises(DataError, match="broken.osim"):
        read_muscle_paths(broken)
    with pytest.raises(DataError, match="missing.osim"):
        read_wrap_objects(tmp_path / "missing.osim")


# --------------------------------------------------------------------------- against OpenSim


N_STATES = {"rajagopal": 40, "moco18": 40, "gait1018": 30, "gait2d": 30, "gait2392": 20}


@pytest.fixture(scope="module")
def opensim_states(opensim_ref) -> dict[str, list[dict]]:
    logs_before = set(DATA.rglob("opensim.log"))
    results = {k: opensim_ref("path_states", model=str(MODELS[k]), n=N_STATES[k], seed=7) for k in MODELS}
    assert set(DATA.rglob("opensim.log")) == logs_before, "OpenSim wrote a log file under data/"
    return results


def _worst_errors(key: str, states: list[dict]) -> dict[str, tuple[float, str, int]]:
    """Per PathWrap count (0, 1, 2+): worst |gaitflow - OpenSim| (m), its muscle and state."""
    paths, wraps = read_muscle_paths(MODELS[key]), read_wrap_objects(MODELS[key])
    worst: dict[str, tuple[float, str, int]] = {}
    for k, st in enumerate(states):
        poses = {b: (np.array(r), np.array(p)) for b, (r, p) in st["poses"].items()}
        assert set(st["lengths"]) == set(paths)
        for muscle, ref in st["lengths"].items():
            group = str(min(len(paths[muscle].wraps), 2))
            err = abs(path_length(paths[muscle], wraps, poses.__getitem__, st["q"]) - ref)
            if err >= worst.get(group, (-1.0,))[0]:
                worst[group] = (err, muscle, k)
    return worst


@pytest.mark.parametrize("key", list(MODELS))
def test_lengths_match_opensim(key: str, opensim_states: dict[str, list[dict]]) -> None:
    """Default pose + random poses within the coordinate ranges: 1e-9 m for every path,
    wrapped or not (measured: <= 1e-14 m; multi-wrap paths include OpenSim's stale cache)."""
    worst = _worst_errors(key, opensim_states[key])
    report = {f"{g} PathWraps": f"{e:.2e} m ({m}, state {k})" for g, (e, m, k) in sorted(worst.items())}
    assert max(e for e, _, _ in worst.values()) < 1e-9, f"{key}: worst errors {report}"


def _synthetic_configs(n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    quadrants = ["all", "+x", "-x", "+y", "-y", "x", "y"]
    configs = []
    for k in range(n):
        configs.append({
            "type": "sphere" if k % 3 == 2 else "cylinder",
            "radius": 0.05,
            "length": float(rng.choice([0.08, 0.5])),
            "quadrant": quadrants[k % len(quadrants)],
            "rotation": rng.uniform(-1.0, 1.0, 3).tolist(),
            "translation": rng.uniform(-0.02, 0.02, 3).tolist(),
            "p1": rng.uniform(-0.15, 0.15, 3).tolist(),
            "p2": rng.uniform(-0.15, 0.15, 3).tolist(),
            "second_wrap": bool(k % 2),
        })
    # segments that cross the cylinder near-normally, where wrapping is certain
    for k in range(n // 2):
        z1, z2 = rng.uniform(-0.1, 0.1, 2)
        configs.append({
            "type": "cylinder", "radius": 0.05, "length": 0.5, "quadrant": quadrants[k % 5],
            "rotation": [0.0, 0.0, float(rng.uniform(0, 2 * np.pi))], "translation": [0.0, 0.0, 0.0],
            "p1": [0.1, float(rng.uniform(-0.04, 0.04)), float(z1)],
            "p2": [-0.1, float(rng.uniform(-0.04, 0.04)), float(z2)], "second_wrap": bool(k % 2),
        })
    return configs


def test_synthetic_wraps_match_opensim(opensim_ref) -> None:
    """Random cylinders (all quadrants, short/long, one or two PathWraps) and spheres, 1e-9 m.

    These cover OpenSim's quadrant and far-side rules beyond the shipped models (measured
    over 3000 such cases: <= 2e-12 m, on lengths up to 17 m where OpenSim's multi-wrap
    tangent-point iteration winds round the cylinder several times)."""
    configs = _synthetic_configs(180, seed=11)
    reference = opensim_ref("path_synthetic_wraps", configs=configs)
    errors, wrapped = [], 0
    for c, ref in zip(configs, reference):
        cls = W.WrapSphere if c["type"] == "sphere" else W.WrapCylinder
        extra = {} if c["type"] == "sphere" else {"length": c["length"]}
        obj = cls("w", "ground", W.body_fixed_xyz(c["rotation"]), np.array(c["translation"]),
                  radius=c["radius"], quadrant=c["quadrant"], **extra)
        far = W.WrapCylinder("far", "ground", np.eye(3), np.full(3, 10.0), radius=0.01, length=1.0)
        path = _two_point_path(c["p1"], c["p2"], wraps=("w", "far") if c["second_wrap"] else ("w",))
        mine = path_length(path, {"w": obj, "far": far}, _identity, {})
        wrapped += abs(mine - math.dist(c["p1"], c["p2"])) > 1e-9
        errors.append(abs(mine - ref))
    worst = int(np.argmax(errors))
    assert wrapped > 60
    assert errors[worst] < 1e-9, f"worst {errors[worst]:.2e} m for {configs[worst]}"
