"""gaitflow.model.coordinates: motion types of every shipped model and of each joint type."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from gaitflow.errors import DataError, ModelError
from gaitflow.model.coordinates import read_coordinate_motion_types

DATA = Path(__file__).resolve().parents[3] / "data"
ALL_OSIM = sorted(DATA.rglob("*.osim"))

# model -> (rotational, translational, coupled) counts
COUNTS = {
    "ceinms_rt_subject06_walk45/gait2392.osim": (20, 3, 0),  # 4.0 layout, CustomJoints
    "falisse2019_3dpredictsim/subject1_v2.osim": (28, 3, 0),  # 3.0 layout, motion_type given
    "opensim_gait10dof18musc/moco/walk_gait1018_subject01.osim": (8, 2, 0),
    "opensim_moco_18musc_walk/subject_walk_armless_18musc.osim": (20, 3, 2),  # 3.0, "Coupled" given
    "opensim_moco_2d_walking/2D_gait.osim": (8, 2, 0),  # PlanarJoint + PinJoints
    "opensim_rajagopal_walk/subject_walk_scaled.osim": (28, 3, 2),  # 4.5, coupler constraints
}


@pytest.mark.parametrize("path", ALL_OSIM, ids=lambda p: str(p.relative_to(DATA)))
def test_every_shipped_model(path: Path) -> None:
    types = read_coordinate_motion_types(path)
    assert types and set(types.values()) <= {"rotational", "translational", "coupled"}
    assert types.get("pelvis_tx") == "translational" and types.get("pelvis_ty") == "translational"
    assert types.get("pelvis_tilt") == "rotational"
    rel = str(path.relative_to(DATA))
    if rel in COUNTS:
        counts = Counter(types.values())
        assert (counts["rotational"], counts["translational"], counts["coupled"]) == COUNTS[rel]


def test_rajagopal_spot_values() -> None:
    types = read_coordinate_motion_types(DATA / "opensim_rajagopal_walk/subject_walk_scaled.osim")
    assert len(types) == 33
    assert types["pelvis_tx"] == "translational" and types["pelvis_tz"] == "translational"
    assert types["knee_angle_r"] == "rotational"  # walker_knee: spline translations too
    assert types["knee_angle_r_beta"] == "coupled" and types["knee_angle_l_beta"] == "coupled"
    assert types["pro_sup_l"] == "rotational" and "subtalar_angle_r" not in types  # welded


def test_2d_model() -> None:
    types = read_coordinate_motion_types(DATA / "opensim_moco_2d_walking/2D_gait.osim")
    assert list(types)[:3] == ["pelvis_tilt", "pelvis_tx", "pelvis_ty"]
    assert types["lumbar"] == "rotational" and types["knee_angle_r"] == "rotational"


def _model(joints: str, constraints: str = "") -> str:
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <Model name="synthetic">
    <JointSet name="jointset"><objects>{joints}</objects></JointSet>
    <ConstraintSet name="constraintset"><objects>{constraints}</objects></ConstraintSet>
  </Model>
</OpenSimDocument>
"""


def _coords(*names: str) -> str:
    return "<coordinates>" + "".join(f'<Coordinate name="{n}"/>' for n in names) + "</coordinates>"


def _axis(name: str, coords: str, function: str) -> str:
    return f'<TransformAxis name="{name}"><coordinates>{coords}</coordinates>{function}</TransformAxis>'


LINEAR = '<LinearFunction name="function"><coefficients> 1 0</coefficients></LinearFunction>'
SCALED = '<LinearFunction name="function"><coefficients> 0.5 0</coefficients></LinearFunction>'
SPLINE = '<SimmSpline name="function"><x> 0 1</x><y> 0 1</y></SimmSpline>'


def test_each_joint_type(tmp_path: Path) -> None:
    custom = (
        '<CustomJoint name="custom">'
        + _coords("rot", "trans", "spline_only", "both")
        + "<SpatialTransform>"
        + _axis("rotation1", "rot", LINEAR)
        + _axis("rotation2", "spline_only", SPLINE)
        + _axis("rotation3", "both", LINEAR)
        + _axis("translation1", "trans", LINEAR)
        + _axis("translation2", "both", SPLINE)
        + _axis("translation3", "spline_only", SCALED)
        + "</SpatialTransform></CustomJoint>"
    )
    joints = (
        custom
        + f'<FreeJoint name="free">{_coords("f1", "f2", "f3", "f4", "f5", "f6")}</FreeJoint>'
        + f'<SliderJoint name="slider">{_coords("slide")}</SliderJoint>'
        + f'<PlanarJoint name="planar">{_coords("rz", "tx", "ty")}</PlanarJoint>'
        + f'<BallJoint name="ball">{_coords("b1", "b2", "b3")}</BallJoint>'
        + f'<UniversalJoint name="universal">{_coords("u1", "u2")}</UniversalJoint>'
        + f'<PinJoint name="pin">{_coords("pin", "dependent")}</PinJoint>'
        + '<WeldJoint name="weld"/>'
    )
    coupler = (
        '<CoordinateCouplerConstraint name="c"><isEnforced>true</isEnforced>'
        "<independent_coordinate_names>pin</independent_coordinate_names>"
        "<dependent_coordinate_name>dependent</dependent_coordinate_name></CoordinateCouplerConstraint>"
        '<CoordinateCouplerConstraint name="off"><isEnforced>false</isEnforced>'
        "<dependent_coordinate_name>u2</dependent_coordinate_name></CoordinateCouplerConstraint>"
    )
    path = tmp_path / "all.osim"
    path.write_text(_model(joints, coupler))
    types = read_coordinate_motion_types(path)
    assert types == {
        "rot": "rotational",
        "trans": "translational",
        "spline_only": "coupled",  # no unit-slope LinearFunction axis (OpenSim 4 rule)
        "both": "rotational",  # pure rotation axis wins over a spline translation
        "f1": "rotational", "f2": "rotational", "f3": "rotational",
        "f4": "translational", "f5": "translational", "f6": "translational",
        "slide": "translational",
        "rz": "rotational", "tx": "translational", "ty": "translational",
        "b1": "rotational", "b2": "rotational", "b3": "rotational",
        "u1": "rotational", "u2": "rotational",  # its coupler is not enforced
        "pin": "rotational",
        "dependent": "coupled",
    }  # fmt: skip


def test_unknown_joint_type(tmp_path: Path) -> None:
    path = tmp_path / "scap.osim"
    path.write_text(_model(f'<ScapulothoracicJoint name="scapula_r">{_coords("abd")}</ScapulothoracicJoint>'))
    with pytest.raises(ModelError, match="scapula_r.*ScapulothoracicJoint"):
        read_coordinate_motion_types(path)


def test_errors(tmp_path: Path) -> None:
    broken = tmp_path / "broken.osim"
    broken.write_text("<OpenSimDocument>\n<Model>\n</OpenSimDocument>\n")
    with pytest.raises(DataError, match=r"broken.osim:3:") as info:
        read_coordinate_motion_types(broken)
    assert info.value.line == 3
    with pytest.raises(DataError, match="absent.osim"):
        read_coordinate_motion_types(tmp_path / "absent.osim")
    no_model = tmp_path / "nomodel.osim"
    no_model.write_text("<OpenSimDocument><ExternalLoads/></OpenSimDocument>")
    with pytest.raises(DataError, match="nomodel.osim.*Model"):
        read_coordinate_motion_types(no_model)
    dangling = tmp_path / "dangling.osim"
    dangling.write_text(
        _model(
            f'<PinJoint name="pin">{_coords("q")}</PinJoint>',
            "<CoordinateCouplerConstraint name=\"c\"><dependent_coordinate_name>ghost</dependent_coordinate_name>"
            "</CoordinateCouplerConstraint>",
        )
    )
    with pytest.raises(ModelError, match="ghost"):
        read_coordinate_motion_types(dangling)
