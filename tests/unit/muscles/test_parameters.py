"""gaitflow.muscles.parameters: Hill-type parameters of every muscle, equal to OpenSim's getters.

The OpenSim side runs in a child interpreter (``muscle_parameters`` of tests/opensim_ref.py,
through the ``opensim_ref`` fixture: OpenSim and casadi cannot share a process).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gaitflow.errors import DataError
from gaitflow.muscles.parameters import COLUMNS, read_muscle_parameters
from tests.unit.muscles import test_paths as _paths

DATA = _paths.DATA
MODELS = {
    "rajagopal": (_paths.RAJAGOPAL, 80, "Millard2012EquilibriumMuscle"),
    "moco18": (_paths.MOCO18, 18, "Millard2012EquilibriumMuscle"),
    "gait1018": (_paths.GAIT1018, 18, "Millard2012EquilibriumMuscle"),
    "gait2d": (_paths.GAIT2D, 18, "DeGrooteFregly2016Muscle"),  # muscles in <components>
    "gait2392": (_paths.GAIT2392, 92, "Thelen2003Muscle"),
    "falisse2019": (DATA / "falisse2019_3dpredictsim/subject1_v2.osim", 92, "Thelen2003Muscle"),
}
VALUES = COLUMNS[2:9]


@pytest.mark.parametrize("key", list(MODELS))
def test_counts_types_and_sides(key: str) -> None:
    path, count, kind = MODELS[key]
    table = read_muscle_parameters(path)
    assert list(table.columns) == COLUMNS
    assert len(table) == count and table["muscle"].is_unique and "default" not in set(table["muscle"])
    assert set(table["type"]) == {kind}
    assert (table["side"] == "r").sum() == (table["side"] == "l").sum() == count // 2
    assert table[VALUES].notna().all().all()
    assert (table["max_isometric_force"] > 0).all() and (table["optimal_fiber_length"] > 0).all()
    assert table.attrs["units"]["max_isometric_force"] == "N"


def test_spot_values() -> None:
    table = read_muscle_parameters(_paths.RAJAGOPAL).set_index("muscle")
    row = table.loc["glmax1_r"]
    assert row["max_isometric_force"] == 983.78360655737799
    assert row["optimal_fiber_length"] == 0.15986425674142235
    assert row["tendon_slack_length"] == 0.094939793385670587
    assert row["pennation_angle_at_optimal"] == 0.35401178
    # not in the file: Millard2012EquilibriumMuscle defaults
    assert (row["max_contraction_velocity"], row["activation_time_constant"], row["deactivation_time_constant"]) == (
        10.0, 0.01, 0.04)
    gait2d = read_muscle_parameters(_paths.GAIT2D).set_index("muscle")
    hamstrings = gait2d.loc["hamstrings_r"]
    assert (hamstrings["activation_time_constant"], hamstrings["deactivation_time_constant"]) == (0.015, 0.06)


_SYNTHETIC = """<?xml version="1.0" encoding="UTF-8" ?>
<OpenSimDocument Version="40000">
  <Model name="synthetic">
    <defaults>
      <Millard2012EquilibriumMuscle name="default">
        <max_isometric_force>546</max_isometric_force>
        <max_contraction_velocity>7</max_contraction_velocity>
      </Millard2012EquilibriumMuscle>
    </defaults>
    <ForceSet name="forceset"><objects>
      <Millard2012EquilibriumMuscle name="a_r">
        <max_isometric_force>100</max_isometric_force>
        <optimal_fiber_length>0.05</optimal_fiber_length>
        <deactivation_time_constant>0.06</deactivation_time_constant>
      </Millard2012EquilibriumMuscle>
      <Millard2012EquilibriumMuscle name="b_l" />
      <Thelen2003Muscle name="c" />
      <DeGrooteFregly2016Muscle name="d_L"><tendon_slack_length>0.3</tendon_slack_length></DeGrooteFregly2016Muscle>
      <RigidTendonMuscle name="e_r" />
    </objects></ForceSet>
  </Model>
</OpenSimDocument>
"""


def test_defaults_template_then_type_defaults(tmp_path: Path) -> None:
    path = tmp_path / "synthetic.osim"
    path.write_text(_SYNTHETIC)
    table = read_muscle_parameters(path).set_index("muscle")
    expected = {  # F, l_o, l_ts, alpha, v_max, tau_a, tau_d, side
        "a_r": (100.0, 0.05, 0.2, 0.0, 7.0, 0.01, 0.06, "r"),
        "b_l": (546.0, 0.1, 0.2, 0.0, 7.0, 0.01, 0.04, "l"),
        "c": (1000.0, 0.1, 0.2, 0.0, 10.0, 0.015, 0.05, None),
        "d_L": (1000.0, 0.1, 0.3, 0.0, 10.0, 0.015, 0.06, "l"),
        "e_r": (1000.0, 0.1, 0.2, 0.0, 10.0, math.nan, math.nan, "r"),
    }
    for muscle, values in expected.items():
        got = tuple(table.loc[muscle, VALUES]) + (table.loc[muscle, "side"],)
        assert np.allclose(got[:7], values[:7], rtol=0, atol=0, equal_nan=True), (muscle, got)
        assert got[7] == values[7] or (got[7] is None and values[7] is None), muscle


def test_bad_numbers_and_files(tmp_path: Path) -> None:
    path = tmp_path / "bad.osim"
    path.write_text(_SYNTHETIC.replace("<max_isometric_force>100<", "<max_isometric_force>lots<"))
    with pytest.raises(DataError, match=r"bad.osim.*'a_r'.*max_isometric_force"):
        read_muscle_parameters(path)
    with pytest.raises(DataError, match="nothing.osim"):
        read_muscle_parameters(tmp_path / "nothing.osim")


@pytest.fixture(scope="module")
def opensim_parameters(opensim_ref, tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    # one interpreter per model: OpenSim registers a file's <defaults> for the whole process, and
    # the synthetic model's template leaves properties out
    synthetic = tmp_path_factory.mktemp("synthetic") / "synthetic.osim"
    synthetic.write_text(_SYNTHETIC)
    models = {key: str(path) for key, (path, _, _) in MODELS.items()} | {"synthetic": str(synthetic)}
    return {key: (path, opensim_ref("muscle_parameters", model=path)) for key, path in models.items()}


@pytest.mark.parametrize("key", [*MODELS, "synthetic"])
def test_parameters_equal_opensim_getters(key: str, opensim_parameters: dict) -> None:
    path, reference = opensim_parameters[key]
    table = read_muscle_parameters(path).set_index("muscle")
    assert set(table.index) == set(reference)
    mismatches = []
    for muscle, ref in reference.items():
        assert table.loc[muscle, "type"] == ref["type"]
        for column in VALUES:
            mine, theirs = float(table.loc[muscle, column]), float(ref[column])
            if not (mine == theirs or (math.isnan(mine) and math.isnan(theirs))):
                mismatches.append((muscle, column, mine, theirs))
    assert not mismatches, mismatches[:5]
