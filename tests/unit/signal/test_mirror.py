"""Left-right mirroring by OpenSim names."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gaitflow.errors import DataError
from gaitflow.signal import mirror_left_right, mirror_name


@pytest.mark.parametrize(
    ("name", "mirrored"),
    [
        ("hip_flexion_r", "hip_flexion_l"),
        ("hip_flexion_l.speed", "hip_flexion_r.speed"),
        ("soleus_r.activation", "soleus_l.activation"),
        ("grf_r.fy", "grf_l.fy"),
        ("calcn_r", "calcn_l"),
        ("knee_angle_r_beta", "knee_angle_l_beta"),
        ("R.ASIS.x", "L.ASIS.x"),
        ("L.Heel.z", "R.Heel.z"),
        ("r_heel", "l_heel"),
        ("R_heel.y", "L_heel.y"),
        ("time", "time"),
        ("pelvis_list", "pelvis_list"),
        ("lumbar_extension", "lumbar_extension"),
        ("S2.z", "S2.z"),
        ("pelvis_tilt_moment", "pelvis_tilt_moment"),
    ],
)
def test_mirror_name(name: str, mirrored: str) -> None:
    assert mirror_name(name) == mirrored
    assert mirror_name(mirrored) == name


def _frame() -> pd.DataFrame:
    rng = np.random.default_rng(3)
    cols = [
        "time", "pelvis_tilt", "pelvis_list", "pelvis_rotation", "pelvis_tx", "pelvis_tz", "pelvis_tz.speed",
        "lumbar_bending", "lumbar_rotation_moment", "hip_flexion_r", "hip_flexion_l", "hip_adduction_r",
        "hip_adduction_l", "R.ASIS.x", "R.ASIS.y", "R.ASIS.z", "L.ASIS.x", "L.ASIS.y", "L.ASIS.z", "S2.z",
        "grf_r.fx", "grf_r.fy", "grf_r.fz", "grf_r.pz", "grf_r.mx", "grf_r.my", "grf_r.mz",
        "grf_l.fx", "grf_l.fy", "grf_l.fz", "grf_l.pz", "grf_l.mx", "grf_l.my", "grf_l.mz",
        "soleus_r.activation", "soleus_l.activation",
    ]
    df = pd.DataFrame(rng.normal(size=(5, len(cols))), columns=cols)
    df["time"] = np.arange(5) * 0.01
    return df


def test_known_swaps_and_negations() -> None:
    df = _frame()
    m = mirror_left_right(df)
    assert list(m.columns) == list(df.columns)
    same = ["time", "pelvis_tilt", "pelvis_tx"]
    negated = [
        "pelvis_list", "pelvis_rotation", "pelvis_tz", "pelvis_tz.speed", "lumbar_bending",
        "lumbar_rotation_moment", "S2.z",
    ]
    swapped = {
        "hip_flexion_r": "hip_flexion_l", "hip_adduction_l": "hip_adduction_r", "R.ASIS.x": "L.ASIS.x",
        "L.ASIS.y": "R.ASIS.y", "grf_r.fx": "grf_l.fx", "grf_l.fy": "grf_r.fy", "grf_r.mz": "grf_l.mz",
        "soleus_r.activation": "soleus_l.activation",
    }
    swapped_negated = {
        "R.ASIS.z": "L.ASIS.z", "grf_r.fz": "grf_l.fz", "grf_l.pz": "grf_r.pz", "grf_r.mx": "grf_l.mx",
        "grf_l.my": "grf_r.my",
    }
    for c in same:
        np.testing.assert_array_equal(m[c], df[c])
    for c in negated:
        np.testing.assert_array_equal(m[c], -df[c])
    for a, b in swapped.items():
        np.testing.assert_array_equal(m[a], df[b])
        np.testing.assert_array_equal(m[b], df[a])
    for a, b in swapped_negated.items():
        np.testing.assert_array_equal(m[a], -df[b])
        np.testing.assert_array_equal(m[b], -df[a])


def test_mirroring_twice_is_the_identity() -> None:
    df = _frame()
    pd.testing.assert_frame_equal(mirror_left_right(mirror_left_right(df)), df)
    pd.testing.assert_frame_equal(mirror_left_right(mirror_left_right(df, "x"), "x"), df)


def test_other_lateral_axis() -> None:
    df = _frame()
    m = mirror_left_right(df, lateral_axis="x")
    np.testing.assert_array_equal(m["R.ASIS.x"], -df["L.ASIS.x"])
    np.testing.assert_array_equal(m["R.ASIS.z"], df["L.ASIS.z"])
    np.testing.assert_array_equal(m["grf_r.mz"], -df["grf_l.mz"])
    np.testing.assert_array_equal(m["grf_r.mx"], df["grf_l.mx"])


def test_missing_partner_is_an_error() -> None:
    df = _frame().drop(columns=["hip_flexion_l", "L.ASIS.z"])
    with pytest.raises(DataError, match=r"hip_flexion_r \(needs hip_flexion_l\), R.ASIS.z \(needs L.ASIS.z\)") as err:
        mirror_left_right(df)
    assert err.value.key == "hip_flexion_r"
