"""Model scaling held against OpenSim 4.6's ScaleTool (test-only reference, run out of process).

OpenSim runs its ScaleTool (ModelScaler only, MarkerPlacer off) and prints the generic model as
it loaded it and the scaled model; gaitflow scales the printed generic model and both outputs
are read with ``read_osim``. Comparing against the *printed* generic model makes the comparison
exact: OpenSim rounds a 3.0 model's joint offsets to six significant digits when it upgrades it
(gait10dof18musc is a 3.0 file), which shifts the model's marker distances by ~1e-7 relative.
Scaling the 3.0 file itself is checked too, at tolerances that allow for that rounding.

Tolerances: scale factors 1e-12 (1e-6 from the 3.0 file; the 6-digit scale file OpenSim prints
5e-6 relative); masses 1e-12 relative; COM, marker, joint-offset and wrap-object positions
1e-12 m (1e-5 m from the 3.0 file); inertias 1e-12 relative to the body's largest moment;
optimal fiber / tendon slack lengths 1e-9 relative (they agree to ~2e-15).

OpenSim prints some socket paths as '../../../ground', which read_osim does not resolve yet;
``_read_printed`` rewrites them to '/ground' (same frame) before reading.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gaitflow.errors import DataError, ModelError
from gaitflow.io import MarkerTrajectories, read_trc
from gaitflow.model.functions import LinearFunction, MultiplierFunction, PolynomialFunction
from gaitflow.model.osim import Axis, read_osim
from gaitflow.model.scaling import (
    Measurement,
    MeasurementSet,
    anthropometric_scale_factors,
    default_pose,
    measurement_factors,
    measurement_scale_factors,
    read_scale_setup,
    scale_factors_from_setup,
    scale_inertia,
    scale_model,
)
from gaitflow.muscles.paths import MovingPathPoint, read_muscle_paths, read_wrap_objects
from gaitflow.muscles.scaling import (
    HANDSFIELD_2014,
    handsfield_max_isometric_force,
    handsfield_total_volume,
    scale_muscles,
    scale_paths,
    scale_wrap_objects,
)

DATA = Path(__file__).resolve().parents[3] / "data"
GAIT1018 = DATA / "opensim_gait10dof18musc/moco/walk_gait1018_subject01.osim"
RAJAGOPAL = DATA / "opensim_rajagopal_walk/subject_walk_scaled.osim"
GAIT2D = DATA / "opensim_moco_2d_walking/2D_gait.osim"
SETUP = DATA / "opensim_gait2354/subject01_Setup_Scale.xml"
STATIC = DATA / "opensim_subject01_walk/subject01_static.trc"

# the gait2354 measurement 'thigh' also scales patellae, which gait10dof18musc lacks (OpenSim
# ignores them silently; gaitflow warns)
pytestmark = pytest.mark.filterwarnings("ignore:measurement 'thigh' scales body 'patella")


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def _read_printed(path: str | Path) -> Path:
    """Copy of an OpenSim-printed model with '../../../ground' written as '/ground'."""
    path = Path(path)
    fixed = path.with_name(path.stem + ".gaitflow.osim")
    fixed.write_text(path.read_text().replace("../../../ground", "/ground"))
    return fixed


def _manual_setup(path: Path, scales: dict, *, preserve: bool, mass: float) -> Path:
    """A ScaleTool setup (OpenSim 4 layout) with a manual ScaleSet only."""
    items = "".join(
        f"<Scale><scales>{' '.join(repr(float(v)) for v in s)}</scales><segment>{b}</segment>"
        f"<apply>true</apply></Scale>"
        for b, s in scales.items()
    )
    path.write_text(f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <ScaleTool name="manual">
    <mass>{mass}</mass>
    <height>-1</height>
    <GenericModelMaker><model_file>Unassigned</model_file><marker_set_file>Unassigned</marker_set_file></GenericModelMaker>
    <ModelScaler>
      <apply>true</apply>
      <scaling_order> manualScale</scaling_order>
      <MeasurementSet><objects/></MeasurementSet>
      <ScaleSet><objects>{items}</objects></ScaleSet>
      <marker_file>Unassigned</marker_file>
      <time_range>-1 -1</time_range>
      <preserve_mass_distribution>{str(preserve).lower()}</preserve_mass_distribution>
    </ModelScaler>
    <MarkerPlacer><apply>false</apply></MarkerPlacer>
  </ScaleTool>
</OpenSimDocument>
""")
    return path


def _max(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))))


def _assert_same_model(ours, theirs, *, length_tol: float, rel_tol: float) -> None:
    """Bodies, markers, joint frames and transform functions of two models agree."""
    assert set(ours.bodies) == set(theirs.bodies)
    for name, b in theirs.bodies.items():
        a = ours.bodies[name]
        assert a.mass == pytest.approx(b.mass, rel=rel_tol, abs=1e-300), name
        assert _max(a.com, b.com) <= length_tol, name
        scale = max(np.max(np.abs(b.inertia)), 1e-300)
        assert _max(a.inertia, b.inertia) <= rel_tol * scale, (name, a.inertia, b.inertia)
    assert set(ours.markers) == set(theirs.markers)
    for name, m in theirs.markers.items():
        assert ours.markers[name].body == m.body
        assert _max(ours.markers[name].location, m.location) <= length_tol, name
    assert [j.name for j in ours.joints] == [j.name for j in theirs.joints]
    xs = np.linspace(-2.0, 2.0, 41)
    for a, b in zip(ours.joints, theirs.joints, strict=True):
        assert _max(a.parent_offset, b.parent_offset) <= length_tol, a.name
        assert _max(a.child_offset, b.child_offset) <= length_tol, a.name
        assert len(a.chain) == len(b.chain), a.name
        for x, y in zip(a.chain, b.chain, strict=True):
            if isinstance(x, Axis):
                assert isinstance(y, Axis) and x.kind == y.kind and x.coordinate == y.coordinate
                assert _max(x.function(xs), y.function(xs)) <= length_tol, (a.name, x.name)
            else:
                assert _max(x[1], y[1]) <= length_tol, a.name


def _parameters(table: dict) -> pd.DataFrame:
    """OpenSim's muscle table (name -> (l_opt, l_slack, F_max)) as a parameters DataFrame."""
    return pd.DataFrame(
        {m: {"optimal_fiber_length": v[0], "tendon_slack_length": v[1], "max_isometric_force": v[2]}
         for m, v in table.items()}
    ).T


def _muscle_parameters(osim_path: Path, table: dict) -> pd.DataFrame:
    """The muscles of an .osim as gaitflow reads them (read_muscle_parameters: a ``muscle``
    column), checked against OpenSim's values of the same file; OpenSim's table if gaitflow
    has no reader."""
    expected = _parameters(table)
    try:
        from gaitflow.muscles.parameters import read_muscle_parameters
    except ImportError:
        return expected.rename_axis("muscle").reset_index()
    ours = read_muscle_parameters(osim_path)
    indexed = ours.set_index("muscle").loc[expected.index, list(expected.columns)]
    np.testing.assert_allclose(indexed.to_numpy(dtype=float), expected.to_numpy(dtype=float), rtol=1e-15)
    return ours


# --------------------------------------------------------------------------------------------
# OpenSim runs (cached per session by the opensim_ref fixture)
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("scaling")


@pytest.fixture(scope="module")
def gait1018_run(opensim_ref, workdir):
    """Measurements then the setup's manual femur/tibia factors, preserve mass distribution, 72.6 kg."""
    out = opensim_ref("scale_tool", setup=str(SETUP), model=str(GAIT1018), marker_file=str(STATIC),
                      scaling_order=["measurements", "manualScale"],
                      output_model=str(workdir / "gait1018_scaled.osim"),
                      generic_out=str(workdir / "gait1018_generic.osim"),
                      setup_out=str(workdir / "gait1018_setup.xml"))
    return out


@pytest.fixture(scope="module")
def gait1018_volume_run(opensim_ref, workdir):
    """Measurements only, masses scaled with the segment volumes (preserve_mass_distribution
    false), 72.6 kg, a time range between frames."""
    return opensim_ref("scale_tool", setup=str(SETUP), model=str(GAIT1018), marker_file=str(STATIC),
                       scaling_order=["measurements"], preserve_mass_distribution=False,
                       time_range=[1.01, 1.49], output_model=str(workdir / "gait1018_volume.osim"),
                       generic_out=str(workdir / "gait1018_generic2.osim"))


def _rajagopal_with_products(workdir: Path) -> Path:
    """The Rajagopal model with products of inertia on femur_r and tibia_l (exercises the
    non-uniform product rule) and walker_knee_r's first translation along (-0.6, 0.8, 0)
    (exercises the factor |axis| . s of an oblique axis)."""
    text = RAJAGOPAL.read_text()
    knee = text.index('<CustomJoint name="walker_knee_r">')
    axis = text.index("<axis>1 0 0</axis>", text.index('<TransformAxis name="translation1">', knee))
    text = text[:axis] + "<axis>-0.6 0.8 0</axis>" + text[axis + len("<axis>1 0 0</axis>"):]
    for body, products in (("femur_r", "0.0021 -0.0013 0.0008"), ("tibia_l", "-0.0011 0.0004 0.0017")):
        start = text.index(f'<Body name="{body}">')
        m = re.compile(r"<inertia>\s*(\S+)\s+(\S+)\s+(\S+)\s+\S+\s+\S+\s+\S+\s*</inertia>").search(text, start)
        text = text[: m.start()] + f"<inertia>{m.group(1)} {m.group(2)} {m.group(3)} {products}</inertia>" \
            + text[m.end():]
    path = workdir / "rajagopal_products.osim"
    path.write_text(text)
    return path


RAJAGOPAL_NONUNIFORM = {"femur_r": (1.05, 0.95, 1.1), "tibia_l": (0.9, 1.2, 1.0), "pelvis": (1.02, 0.97, 1.08),
                        "calcn_r": (1.1, 0.9, 1.05), "torso": (0.96, 1.04, 1.01)}


@pytest.fixture(scope="module")
def rajagopal_run(opensim_ref, workdir):
    """Manual: 1.1 on every body, non-uniform factors on five; masses by volume, then 80 kg."""
    model = _rajagopal_with_products(workdir)
    bodies = [b.name for b in read_osim(RAJAGOPAL).bodies.values()]
    scales = {b: (1.1, 1.1, 1.1) for b in bodies}
    scales.update(RAJAGOPAL_NONUNIFORM)
    setup = _manual_setup(workdir / "rajagopal_setup.xml", scales, preserve=False, mass=80.0)
    out = opensim_ref("scale_tool", setup=str(setup), model=str(model),
                      output_model=str(workdir / "rajagopal_scaled.osim"),
                      generic_out=str(workdir / "rajagopal_generic.osim"))
    out["setup"] = setup
    return out


# --------------------------------------------------------------------------------------------
# setup files
# --------------------------------------------------------------------------------------------


def test_read_scale_setup_20302() -> None:
    measurements, settings = read_scale_setup(SETUP)
    assert list(measurements.measurements) == ["torso", "pelvis", "thigh", "shank", "foot"]
    thigh = measurements.measurements["thigh"]
    assert thigh.marker_pairs == [("R.ASIS", "R.Knee.Lat"), ("L.ASIS", "L.Knee.Lat")]
    assert thigh.bodies == {"femur_r": "X Y Z", "femur_l": "X Y Z", "patella_r": "X Y Z", "patella_l": "X Y Z"}
    assert thigh.apply and thigh.axes("femur_r") == [0, 1, 2]
    assert settings["mass"] == 72.6
    assert settings["height"] == pytest.approx(1.8034)  # 1803.4 mm in the file
    assert settings["scaling_order"] == ["measurements", "manualScale"]
    assert settings["time_range"] == (1.0, 2.0)
    assert settings["preserve_mass_distribution"] is True
    np.testing.assert_array_equal(settings["scale_set"]["femur_r"], [1.14724] * 3)
    np.testing.assert_array_equal(settings["scale_set"]["tibia_l"], [0.988523] * 3)
    assert settings["marker_file"] == SETUP.parent / "subject01_static.trc"
    assert settings["model_file"] == SETUP.parent / "gait2354_simbody.osim"
    placer = settings["marker_placer"]
    assert placer["apply"] is True
    assert placer["marker_weights"]["R.ASIS"] == 1000.0 and placer["marker_weights"]["Sternum"] == 1.0
    assert placer["coordinate_tasks"]["subtalar_angle_r"]["value_type"] == "default_value"


def test_read_scale_setup_as_opensim4_prints_it(gait1018_run, workdir) -> None:
    """The setup OpenSim 4.6 printed after our overrides reads the same as the 20302 original."""
    old_m, old = read_scale_setup(SETUP)
    new_m, new = read_scale_setup(workdir / "gait1018_setup.xml")
    assert new_m == old_m
    assert new["mass"] == pytest.approx(72.6, rel=1e-15)
    assert new["time_range"] == old["time_range"] and new["scaling_order"] == old["scaling_order"]
    assert new["preserve_mass_distribution"] is True
    assert new["model_file"] == GAIT1018 and new["marker_file"] == STATIC
    assert new["marker_placer"]["apply"] is False
    assert {k: list(v) for k, v in new["scale_set"].items()} == {k: list(v) for k, v in old["scale_set"].items()}


def test_read_scale_setup_errors(tmp_path: Path) -> None:
    text = SETUP.read_text()
    bad = tmp_path / "bad_mass.xml"
    bad.write_text(text.replace("72.60000000", "seventy"))
    with pytest.raises(DataError, match="mass"):
        read_scale_setup(bad)
    three = tmp_path / "three_markers.xml"
    three.write_text(text.replace("<markers> R.ASIS L.ASIS </markers>", "<markers> R.ASIS L.ASIS V.Sacral </markers>"))
    with pytest.raises(DataError, match="pelvis.*3 markers"):
        read_scale_setup(three)
    order = tmp_path / "order.xml"
    order.write_text(text.replace("measurements manualScale", "measurements byHand"))
    with pytest.raises(DataError, match="byHand"):
        read_scale_setup(order)
    with pytest.raises(DataError, match="ScaleTool"):
        read_scale_setup(GAIT1018)


# --------------------------------------------------------------------------------------------
# scale factors
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def static() -> MarkerTrajectories:
    return read_trc(STATIC)


def test_measurement_factors_match_opensim(gait1018_run, gait1018_volume_run, workdir, static) -> None:
    measurements, settings = read_scale_setup(SETUP)
    for run, time_range, generic in ((gait1018_run, settings["time_range"], "gait1018_generic.osim"),
                                     (gait1018_volume_run, (1.01, 1.49), "gait1018_generic2.osim")):
        model = read_osim(_read_printed(workdir / generic))
        ours = measurement_factors(model, static, measurements, time_range)
        assert set(ours) == set(run["measurement_factors"])
        for name, value in run["measurement_factors"].items():
            assert ours[name] == pytest.approx(value, rel=1e-12, abs=0), name
    # and from the 3.0 file itself (unrounded joint offsets)
    raw = read_osim(GAIT1018)
    ours = measurement_factors(raw, static, measurements, settings["time_range"])
    for name, value in gait1018_run["measurement_factors"].items():
        assert ours[name] == pytest.approx(value, rel=1e-6), name


def test_body_factors_match_opensim(gait1018_run, workdir, static) -> None:
    measurements, settings = read_scale_setup(SETUP)
    model = read_osim(_read_printed(workdir / "gait1018_generic.osim"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ours = scale_factors_from_setup(model, settings, measurements, static)
    assert any("patella_r" in str(w.message) for w in caught)  # named by 'thigh', not in the model
    assert set(ours) == set(model.bodies)
    for body, s in ours.items():
        np.testing.assert_allclose(s, gait1018_run["factors"][body], rtol=1e-12, atol=0, err_msg=body)
        np.testing.assert_allclose(s, gait1018_run["printed_factors"][body], rtol=5e-6, err_msg=body)
    np.testing.assert_array_equal(ours["femur_r"], [1.14724] * 3)  # manualScale after measurements
    # measurements only: unmeasured bodies keep 1, the rest per measurement
    only = measurement_scale_factors(model, static, measurements, settings["time_range"])
    assert only["femur_r"][0] == pytest.approx(gait1018_run["measurement_factors"]["thigh"], rel=1e-12)
    assert only["torso"][2] == pytest.approx(gait1018_run["measurement_factors"]["torso"], rel=1e-12)


def test_measurement_axes_and_order(static) -> None:
    """Listed axes only; a later measurement overrides an earlier one; pairs are averaged."""
    model = read_osim(GAIT1018)
    both = Measurement("both", [("R.ASIS", "L.ASIS"), ("R.Heel", "R.Toe.Tip")], {"pelvis": "X Y Z"})
    y_only = Measurement("y_only", [("V.Sacral", "Top.Head")], {"pelvis": "y", "torso": "Z"})
    values = measurement_factors(model, static, MeasurementSet({"both": both}), (1.0, 2.0))
    single = measurement_factors(model, static, MeasurementSet({
        "a": Measurement("a", [("R.ASIS", "L.ASIS")], {}), "b": Measurement("b", [("R.Heel", "R.Toe.Tip")], {})}),
        (1.0, 2.0))
    assert values["both"] == pytest.approx((single["a"] + single["b"]) / 2, rel=1e-15)
    factors = measurement_scale_factors(model, static, MeasurementSet({"both": both, "y_only": y_only}), (1.0, 2.0))
    k = measurement_factors(model, static, MeasurementSet({"y_only": y_only}), (1.0, 2.0))["y_only"]
    np.testing.assert_array_equal(factors["pelvis"], [values["both"], k, values["both"]])
    np.testing.assert_array_equal(factors["torso"], [1.0, 1.0, k])
    np.testing.assert_array_equal(factors["femur_r"], [1.0, 1.0, 1.0])
    # a measurement that is not applied is left out
    off = MeasurementSet({"y_only": Measurement("y_only", y_only.marker_pairs, y_only.bodies, apply=False)})
    assert measurement_factors(model, static, off) == {}


def test_missing_marker_in_static_trial(static) -> None:
    model = read_osim(GAIT1018)
    keep = [i for i, n in enumerate(static.names) if n != "R.Knee.Lat"]
    trimmed = MarkerTrajectories(static.time, [static.names[i] for i in keep], static.positions[:, keep],
                                 static.rate_hz, source=static.source)
    measurements, settings = read_scale_setup(SETUP)
    with pytest.raises(DataError, match=r"R\.Knee\.Lat.*thigh") as info:
        measurement_scale_factors(model, trimmed, measurements, settings["time_range"])
    assert info.value.key == "thigh" and info.value.path == STATIC
    with pytest.warns(UserWarning) as caught:
        values = measurement_factors(model, trimmed, measurements, settings["time_range"], on_missing="skip")
    assert sorted(str(w.message).split("measurement ")[-1] for w in caught) == ["'shank' not used", "'thigh' not used"]
    assert "thigh" not in values and "shank" not in values and "pelvis" in values
    # a gap in the time range
    gappy = MarkerTrajectories(static.time, list(static.names), static.positions.copy(), static.rate_hz)
    gappy.positions[70, static.names.index("Top.Head")] = np.nan
    with pytest.raises(DataError, match=r"Top\.Head.*torso"):
        measurement_factors(model, gappy, measurements, (1.0, 2.0))
    assert "torso" in measurement_factors(model, gappy, measurements, (1.5, 2.0))
    # a marker the model does not have
    odd = MeasurementSet({"odd": Measurement("odd", [("R.ASIS", "Nose")], {"pelvis": "X"})})
    with pytest.raises(ModelError, match="Nose.*odd"):
        measurement_factors(model, static, odd)


# --------------------------------------------------------------------------------------------
# scaled models against OpenSim's
# --------------------------------------------------------------------------------------------


def test_scaled_gait1018_matches_opensim(gait1018_run, workdir, static) -> None:
    measurements, settings = read_scale_setup(SETUP)
    generic = read_osim(_read_printed(workdir / "gait1018_generic.osim"))
    theirs = read_osim(_read_printed(workdir / "gait1018_scaled.osim"))
    factors = scale_factors_from_setup(generic, settings, measurements, static)
    ours = scale_model(generic, factors, mass=settings["mass"], preserve_mass_distribution=True)
    _assert_same_model(ours, theirs, length_tol=1e-12, rel_tol=1e-12)
    assert ours.total_mass == pytest.approx(72.6, rel=1e-14)
    # knee translations are splines of the knee angle: now MultiplierFunction(spline, s_femur)
    # (this subject model was scaled once before, so its splines already carry a multiplier)
    knee = next(j for j in ours.joints if j.name == "knee_r")
    before = next(j for j in generic.joints if j.name == "knee_r")
    moving = [(a, b) for a, b in zip(knee.chain, before.chain, strict=True)
              if isinstance(a, Axis) and a.kind == "prismatic"]
    assert moving and all(isinstance(a.function, MultiplierFunction) for a, _ in moving)
    for a, b in moving:
        assert a.function.scale == pytest.approx(b.function.scale * 1.14724, rel=1e-15)
        assert a.function.function == b.function.function
    # the same from the 3.0 file (OpenSim rounded its offsets to 6 significant digits)
    raw = read_osim(GAIT1018)
    from_raw = scale_model(raw, scale_factors_from_setup(raw, settings, measurements, static),
                           mass=settings["mass"], preserve_mass_distribution=True)
    _assert_same_model(from_raw, theirs, length_tol=1e-5, rel_tol=1e-5)


def test_scaled_masses_by_volume_match_opensim(gait1018_volume_run, workdir, static) -> None:
    measurements, _ = read_scale_setup(SETUP)
    generic = read_osim(_read_printed(workdir / "gait1018_generic2.osim"))
    theirs = read_osim(_read_printed(workdir / "gait1018_volume.osim"))
    factors = measurement_scale_factors(generic, static, measurements, (1.01, 1.49))
    ours = scale_model(generic, factors, mass=72.6, preserve_mass_distribution=False)
    _assert_same_model(ours, theirs, length_tol=1e-12, rel_tol=1e-12)
    # without a target mass the masses are just multiplied by the volume ratio
    free = scale_model(generic, factors, preserve_mass_distribution=False)
    for name, b in generic.bodies.items():
        assert free.bodies[name].mass == pytest.approx(b.mass * np.prod(factors[name]), rel=1e-15)


def test_scaled_rajagopal_nonuniform_matches_opensim(rajagopal_run, workdir) -> None:
    measurements, settings = read_scale_setup(rajagopal_run["setup"])
    assert settings["scaling_order"] == ["manualScale"] and settings["mass"] == 80.0
    generic = read_osim(_read_printed(workdir / "rajagopal_generic.osim"))
    theirs = read_osim(_read_printed(workdir / "rajagopal_scaled.osim"))
    factors = scale_factors_from_setup(generic, settings, measurements)
    for body, s in factors.items():
        np.testing.assert_array_equal(s, rajagopal_run["factors"][body])
    np.testing.assert_array_equal(factors["femur_r"], [1.05, 0.95, 1.1])
    ours = scale_model(generic, factors, mass=80.0, preserve_mass_distribution=False)
    _assert_same_model(ours, theirs, length_tol=1e-12, rel_tol=1e-12)
    assert np.any(np.asarray(theirs.bodies["femur_r"].inertia[3:]) != 0)  # products were scaled
    # wrap objects and path points
    wraps = scale_wrap_objects(read_wrap_objects(workdir / "rajagopal_generic.osim"), factors)
    expected = read_wrap_objects(workdir / "rajagopal_scaled.osim")
    assert set(wraps) == set(expected)
    for name, w in expected.items():
        assert _max(wraps[name].translation, w.translation) <= 1e-12, name
        assert _max(wraps[name].rotation, w.rotation) <= 1e-12, name
        assert wraps[name].radius == pytest.approx(w.radius, rel=1e-12), name
        assert wraps[name].length == pytest.approx(w.length, rel=1e-12), name
    paths = scale_paths(read_muscle_paths(workdir / "rajagopal_generic.osim"), factors)
    for name, p in read_muscle_paths(workdir / "rajagopal_scaled.osim").items():
        for a, b in zip(paths[name].points, p.points, strict=True):
            assert a.body == b.body and _max(a.location, b.location) <= 1e-12, name


def test_contact_geometry_is_not_scaled_as_in_opensim(opensim_ref, workdir) -> None:
    scales = {"calcn_r": (1.1, 0.9, 1.2), "calcn_l": (0.95, 1.05, 1.0), "pelvis": (1.1, 1.2, 0.9)}
    setup = _manual_setup(workdir / "2d_setup.xml", scales, preserve=True, mass=-1)
    opensim_ref("scale_tool", setup=str(setup), model=str(GAIT2D), output_model=str(workdir / "2d_scaled.osim"),
                generic_out=str(workdir / "2d_generic.osim"))
    generic = read_osim(_read_printed(workdir / "2d_generic.osim"))
    theirs = read_osim(_read_printed(workdir / "2d_scaled.osim"))
    _, settings = read_scale_setup(setup)
    assert settings["mass"] is None
    ours = scale_model(generic, settings["scale_set"], preserve_mass_distribution=True)
    _assert_same_model(ours, theirs, length_tol=1e-12, rel_tol=1e-12)
    for name, c in theirs.contact_spheres.items():
        assert ours.contact_spheres[name].location == c.location and ours.contact_spheres[name].radius == c.radius
    opt_in = scale_model(generic, scales, scale_contact_geometry=True)
    heel = generic.contact_spheres["heel_r"]
    np.testing.assert_allclose(opt_in.contact_spheres["heel_r"].location, np.asarray(heel.location) * scales["calcn_r"])
    assert opt_in.contact_spheres["heel_r"].radius == heel.radius


# --------------------------------------------------------------------------------------------
# muscles
# --------------------------------------------------------------------------------------------


def test_scale_muscles_gait1018_matches_opensim(gait1018_run, workdir, static) -> None:
    measurements, settings = read_scale_setup(SETUP)
    path = _read_printed(workdir / "gait1018_generic.osim")
    generic = read_osim(path)
    factors = scale_factors_from_setup(generic, settings, measurements, static)
    scaled = scale_model(generic, factors, mass=72.6)
    parameters = _muscle_parameters(path, gait1018_run["generic_muscles"])
    ours = scale_muscles(generic, scaled, parameters, read_muscle_paths(path), factors, read_wrap_objects(path))
    assert list(ours.columns) == list(parameters.columns)
    ours = ours.set_index("muscle")
    expected = _muscle_parameters(_read_printed(workdir / "gait1018_scaled.osim"), gait1018_run["scaled_muscles"])
    expected = expected.set_index("muscle").loc[ours.index]
    for column in ("optimal_fiber_length", "tendon_slack_length", "max_isometric_force"):
        np.testing.assert_allclose(ours[column], expected[column], rtol=1e-9, atol=0, err_msg=column)
    # the quadriceps insertions are MovingPathPoints: their functions are multiplied too
    before = [p for p in read_muscle_paths(path)["vasti_r"].points if isinstance(p, MovingPathPoint)]
    after = [p for p in scale_paths(read_muscle_paths(path), factors)["vasti_r"].points
             if isinstance(p, MovingPathPoint)]
    assert after and isinstance(after[0].x, MultiplierFunction) and after[0].body == "tibia_r"
    for k, axis in enumerate("xyz"):
        old, new = getattr(before[0], axis), getattr(after[0], axis)
        assert new.scale == pytest.approx(getattr(old, "scale", 1.0) * factors["tibia_r"][k], rel=1e-15)


def test_scale_muscles_rajagopal_matches_opensim(rajagopal_run, workdir) -> None:
    measurements, settings = read_scale_setup(rajagopal_run["setup"])
    path = _read_printed(workdir / "rajagopal_generic.osim")
    generic = read_osim(path)
    factors = scale_factors_from_setup(generic, settings, measurements)
    scaled = scale_model(generic, factors, mass=80.0, preserve_mass_distribution=False)
    parameters = _muscle_parameters(path, rajagopal_run["generic_muscles"])
    ours = scale_muscles(generic, scaled, parameters, read_muscle_paths(path), factors,
                         read_wrap_objects(path)).set_index("muscle")
    expected = _muscle_parameters(_read_printed(workdir / "rajagopal_scaled.osim"), rajagopal_run["scaled_muscles"])
    expected = expected.set_index("muscle").loc[ours.index]
    for column in ("optimal_fiber_length", "tendon_slack_length"):
        rel = np.abs(ours[column] / expected[column] - 1.0)
        assert rel.max() <= 1e-9, (column, rel.idxmax(), rel.max())
    np.testing.assert_array_equal(ours["max_isometric_force"], parameters.set_index("muscle")["max_isometric_force"])
    # indexed by name works the same; a muscle without a path is an error
    indexed = parameters.set_index("muscle")[["optimal_fiber_length", "tendon_slack_length", "max_isometric_force"]]
    again = scale_muscles(generic, scaled, indexed, read_muscle_paths(path), factors, read_wrap_objects(path))
    np.testing.assert_array_equal(again["optimal_fiber_length"], ours.loc[indexed.index, "optimal_fiber_length"])
    with pytest.raises(ModelError, match="nope"):
        scale_muscles(generic, scaled, pd.concat([indexed, indexed.iloc[:1].rename(index=lambda _: "nope")]),
                      read_muscle_paths(path), factors, read_wrap_objects(path))


# --------------------------------------------------------------------------------------------
# rules by hand
# --------------------------------------------------------------------------------------------


def test_inertia_rules_by_hand() -> None:
    inertia = [0.1, 0.02, 0.09, 0.001, -0.002, 0.003]
    # equal factors: times s^2 (and the mass factor when masses scale)
    np.testing.assert_allclose(scale_inertia(inertia, 5.0, 5.0, (1.1, 1.1, 1.1), False), np.array(inertia) * 1.21)
    np.testing.assert_allclose(scale_inertia(inertia, 5.0, 5.0 * 1.331, (1.1,) * 3, True),
                               np.array(inertia) * 1.21 * 1.331)
    # unequal: a cylinder along y (smallest moment), radius^2 = 2 Iyy / m, length from Ixx
    s, m = (1.05, 0.95, 1.1), 5.0
    r2 = 2 * 0.02 / m
    length2 = 12 * (0.1 - 0.25 * m * r2) / m
    r2n, l2n = r2 * s[0] * s[2], length2 * s[1] ** 2
    out = scale_inertia(inertia, m, m, s, False)
    np.testing.assert_allclose(out[:3], [m * (l2n / 12 + r2n / 4), 0.5 * m * r2n, m * (l2n / 12 + r2n / 4)])
    np.testing.assert_allclose(out[3:], [0.001 * s[0] * s[1], -0.002 * s[0] * s[2], 0.003 * s[1] * s[2]])
    # massless bodies get no inertia
    assert scale_inertia(inertia, 0.0, 0.0, s, False) == [0.0] * 6


def test_custom_joint_translation_rules_by_hand() -> None:
    """Constant and function translations scale by |axis| . s_parent; LinearFunction(1, 0) does not."""
    model = read_osim(GAIT1018)
    knee = next(j for j in model.joints if j.name == "knee_r")
    knee.chain.insert(0, ("fixed", [[1, 0, 0, 0.01], [0, 1, 0, -0.02], [0, 0, 1, 0], [0, 0, 0, 1]]))
    knee.chain.insert(1, Axis("knee_r:p9:knee_angle_r", "prismatic", [0.6, -0.8, 0.0], "knee_angle_r",
                              PolynomialFunction([0.5, 0.0])))
    pelvis = next(j for j in model.joints if j.name == "ground_pelvis")
    s = (1.1, 0.9, 1.3)
    scaled = scale_model(model, {"femur_r": s, "pelvis": (2.0, 2.0, 2.0)})
    sknee = next(j for j in scaled.joints if j.name == "knee_r")
    d = np.array([0.01, -0.02, 0.0])
    np.testing.assert_allclose(np.array(sknee.chain[0][1])[:3, 3], d * (np.abs(d / np.linalg.norm(d)) @ s))
    assert sknee.chain[1].function.scale == pytest.approx(0.6 * 1.1 + 0.8 * 0.9)
    assert sknee.chain[1].function(1.0) == pytest.approx(0.5 * (0.6 * 1.1 + 0.8 * 0.9))
    # pelvis translations are coordinates (LinearFunction 1 0) with ground as parent: unchanged
    spelvis = next(j for j in scaled.joints if j.name == "ground_pelvis")
    for a, b in zip(pelvis.chain, spelvis.chain, strict=True):
        if isinstance(a, Axis):
            assert isinstance(a.function, LinearFunction) and b.function == a.function


def test_scale_model_returns_a_new_model() -> None:
    model = read_osim(GAIT1018)
    before = model.to_dict()
    q_before = model.pin_model.nq
    scaled = scale_model(model, {"femur_r": (1.2, 1.2, 1.2)}, mass=80.0)
    assert model.to_dict() == before and model.pin_model.nq == q_before
    assert scaled is not model and scaled.total_mass == pytest.approx(80.0, rel=1e-14)
    # the Pinocchio model is rebuilt: the knee lies 20 % further from the hip
    pose0, _ = default_pose(model)
    pose1, _ = default_pose(scaled)
    d0 = np.linalg.norm(pose0("tibia_r")[1] - pose0("femur_r")[1])
    d1 = np.linalg.norm(pose1("tibia_r")[1] - pose1("femur_r")[1])
    assert d1 == pytest.approx(1.2 * d0, rel=1e-12)
    # round trip through the saved description
    assert type(scaled).from_dict(scaled.to_dict()).to_dict() == scaled.to_dict()


def test_bad_factors() -> None:
    model = read_osim(GAIT1018)
    with pytest.raises(ModelError, match="femur_x"):
        scale_model(model, {"femur_x": (1.0, 1.0, 1.0)})
    with pytest.raises(ModelError, match="ground"):
        scale_model(model, {"ground": (1.1, 1.0, 1.0)})
    with pytest.raises(DataError, match="femur_r"):
        scale_model(model, {"femur_r": (1.0, -1.0, 1.0)})
    with pytest.raises(DataError, match="femur_r"):
        scale_model(model, {"femur_r": (1.0, 1.0)})
    with pytest.raises(DataError, match="mass"):
        scale_model(model, {}, mass=0.0)
    with pytest.raises(ModelError, match="knee"):
        scale_factors_from_setup(model, {"scaling_order": ["manualScale"], "scale_set": {"knee": [1, 1, 1]}},
                                 MeasurementSet())
    assert scale_model(model, {"ground": (1.0, 1.0, 1.0)}).total_mass == pytest.approx(model.total_mass)


# --------------------------------------------------------------------------------------------
# anthropometry
# --------------------------------------------------------------------------------------------


def test_anthropometric_factors() -> None:
    model = read_osim(GAIT1018)
    pose, _ = default_pose(model)
    up = -np.asarray(model.gravity) / np.linalg.norm(model.gravity)
    head = model.markers["Top.Head"]
    r, p = pose(head.body)
    top = up @ (r @ np.asarray(head.location) + p)
    points = [up @ pose(b)[1] for b in model.bodies]
    points += [up @ (pose(m.body)[0] @ np.asarray(m.location) + pose(m.body)[1]) for m in model.markers.values()]
    generic = top - min(points)
    factors = anthropometric_scale_factors(model, 1.70)
    for s in factors.values():
        np.testing.assert_allclose(s, [1.70 / generic] * 3, rtol=1e-14)
    assert 1.6 < generic < 1.9
    given = anthropometric_scale_factors(model, 1.70, generic_height_m=1.80)
    np.testing.assert_allclose(given["torso"], [1.70 / 1.80] * 3)
    legs = anthropometric_scale_factors(model, 1.70, generic_height_m=1.80, leg_length_m=0.95)
    hip = np.mean([up @ pose(b)[1] for b in ("femur_r", "femur_l")])
    for body in ("femur_r", "tibia_r", "talus_l", "calcn_l", "toes_r"):
        np.testing.assert_allclose(legs[body], [0.95 / (hip - min(points))] * 3, rtol=1e-14)
    np.testing.assert_allclose(legs["pelvis"], [1.70 / 1.80] * 3)
    # without a head marker: hip height / 0.530 (Winter)
    headless = type(model).from_dict({**model.to_dict(), "markers": []})
    s = anthropometric_scale_factors(headless, 1.70)["pelvis"][0]
    low = min(up @ pose(b)[1] for b in model.bodies)
    assert s == pytest.approx(1.70 * 0.530 / (hip - low), rel=1e-12)
    with pytest.raises(DataError, match="height_m"):
        anthropometric_scale_factors(model, -1.7)


# --------------------------------------------------------------------------------------------
# Handsfield et al. 2014
# --------------------------------------------------------------------------------------------


def test_handsfield_total_volume_and_forces() -> None:
    v_total = 47.05 * 70 * 1.75 + 1289.6  # cm^3
    assert handsfield_total_volume(1.75, 70.0) == pytest.approx(v_total, rel=1e-15)
    params = pd.DataFrame(
        {"optimal_fiber_length": [0.044, 0.1, 0.12, 0.14, 0.3],
         "tendon_slack_length": [0.28, 0.1, 0.1, 0.1, 0.1],
         "max_isometric_force": [3000.0, 500.0, 1000.0, 500.0, 123.0]},
        index=["soleus_r", "glmax1_r", "glmax2_r", "glmax3_r", "deltoid_r"],
    )
    out = handsfield_max_isometric_force(params, 1.75, 70.0)
    b1, b2 = HANDSFIELD_2014["soleus"]
    v_soleus = (b1 * v_total + b2) * 1e-6  # m^3
    assert out.loc["soleus_r", "volume"] == pytest.approx(v_soleus, rel=1e-14)
    assert out.loc["soleus_r", "max_isometric_force"] == pytest.approx(60e4 * v_soleus / 0.044, rel=1e-14)
    # glmax compartments share the gluteus maximus volume by their generic volumes F0 l_opt
    b1, b2 = HANDSFIELD_2014["gluteus_maximus"]
    v_glmax = (b1 * v_total + b2) * 1e-6
    w = np.array([500 * 0.1, 1000 * 0.12, 500 * 0.14])
    np.testing.assert_allclose(out.loc[["glmax1_r", "glmax2_r", "glmax3_r"], "volume"], v_glmax * w / w.sum())
    assert out.loc[["glmax1_r", "glmax2_r", "glmax3_r"], "volume"].sum() == pytest.approx(v_glmax)
    # unmapped muscles keep their force
    assert out.loc["deltoid_r", "max_isometric_force"] == 123.0
    assert out.loc["deltoid_r", "volume_source"] == "unchanged" and np.isnan(out.loc["deltoid_r", "volume"])
    # specific tension is a parameter (default 60 N/cm^2)
    out2 = handsfield_max_isometric_force(params, 1.75, 70.0, specific_tension_pa=30e4)
    assert out2.loc["soleus_r", "max_isometric_force"] == pytest.approx(out.loc["soleus_r", "max_isometric_force"] / 2)
    # fallback: the whole limb volume split by the model's own volumes
    frac = handsfield_max_isometric_force(params, 1.75, 70.0, method="model_fractions")
    assert frac["volume"].sum() == pytest.approx(v_total * 1e-6, rel=1e-14)
    generic = params["max_isometric_force"] * params["optimal_fiber_length"]
    np.testing.assert_allclose(frac["volume"], v_total * 1e-6 * generic / generic.sum())
    with pytest.raises(DataError, match="mass_kg"):
        handsfield_max_isometric_force(params, 1.75, -70.0)
    with pytest.raises(DataError, match="optimal_fiber_length"):
        handsfield_max_isometric_force(params.drop(columns="optimal_fiber_length"), 1.75, 70.0)


def test_handsfield_groups_for_the_shipped_models(gait1018_run, rajagopal_run) -> None:
    """Every lower-limb muscle of gait10dof18musc and Rajagopal maps to Handsfield's data."""
    for run in (gait1018_run, rajagopal_run):
        out = handsfield_max_isometric_force(_parameters(run["generic_muscles"]), 1.75, 70.0)
        assert (out["volume_source"] == "handsfield").all(), out.index[out["volume_source"] != "handsfield"].tolist()
    out = handsfield_max_isometric_force(_parameters(gait1018_run["generic_muscles"]), 1.75, 70.0)
    table = _muscle_parameters(GAIT1018, gait1018_run["generic_muscles"])  # a 'muscle' column
    by_column = handsfield_max_isometric_force(table, 1.75, 70.0).set_index("muscle").loc[out.index]
    np.testing.assert_array_equal(by_column["max_isometric_force"], out["max_isometric_force"])
    v_total = handsfield_total_volume(1.75, 70.0)
    hamstrings = sum(HANDSFIELD_2014[k][0] * v_total + HANDSFIELD_2014[k][1]
                     for k in ("semimembranosus", "semitendinosus", "biceps_femoris_long_head"))
    assert out.loc["hamstrings_r", "volume"] == pytest.approx(hamstrings * 1e-6, rel=1e-14)
