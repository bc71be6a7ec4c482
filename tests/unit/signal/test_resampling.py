"""Resampling wide tables: exactness, rates, duplicates, NaN, no extrapolation."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gaitflow.errors import DataError
from gaitflow.signal import common_time_base, resample_frame, uniform_time


def test_uniform_time_includes_start_and_end_on_the_grid() -> None:
    t = uniform_time(0.0, 1.0, 100.0)
    assert t.size == 101 and t[0] == 0.0 and t[-1] == 1.0
    np.testing.assert_allclose(np.diff(t), 0.01, rtol=1e-9)
    assert uniform_time(0.0, 0.999, 100.0)[-1] == pytest.approx(0.99)
    t = uniform_time(0.45, 2.0, 2000.0)
    assert t[0] == 0.45 and t[-1] <= 2.0 + 1e-9 and t.size == 3101
    np.testing.assert_array_equal(uniform_time(0.3, 0.3, 100.0), [0.3])


def test_common_time_base_is_the_overlap() -> None:
    t = common_time_base([(0.0, 2.3885), (0.45, 1.8), (0.2, 2.0)], 100.0)
    assert t[0] == 0.45 and t[-1] == pytest.approx(1.8)
    with pytest.raises(DataError, match="do not overlap"):
        common_time_base([(0.0, 1.0), (1.5, 2.0)], 100.0)


def test_cubic_resampling_of_a_cubic_polynomial_is_exact() -> None:
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0.0, 2.0, 40))  # irregular input times
    poly = np.polynomial.Polynomial([0.3, -1.2, 0.7, 2.5])
    df = pd.DataFrame({"time": t, "pelvis_ty": poly(t), "knee_angle_r": 2 * poly(t)})
    new_t = np.linspace(t[0], t[-1], 333)
    out = resample_frame(df, new_t, kind="cubic")
    np.testing.assert_array_equal(out["time"], new_t)
    np.testing.assert_allclose(out["pelvis_ty"], poly(new_t), rtol=0, atol=1e-10)
    np.testing.assert_allclose(out["knee_angle_r"], 2 * poly(new_t), rtol=0, atol=1e-10)


def test_linear_resampling_of_a_line_is_exact() -> None:
    t = np.linspace(0.0, 1.0, 11)
    df = pd.DataFrame({"time": t, "a": 3 * t - 1})
    out = resample_frame(df, np.linspace(0, 1, 37), kind="linear")
    np.testing.assert_allclose(out["a"], 3 * np.linspace(0, 1, 37) - 1, atol=1e-14)


def test_60_to_100_hz_sine() -> None:
    t60 = uniform_time(0.0, 3.0, 60.0)
    df = pd.DataFrame({"time": t60, "hip_flexion_r": 0.5 * np.sin(2 * np.pi * 1.0 * t60)})
    t100 = uniform_time(0.0, 3.0, 100.0)
    out = resample_frame(df, t100)
    np.testing.assert_allclose(out["hip_flexion_r"], 0.5 * np.sin(2 * np.pi * t100), rtol=0, atol=1e-5)


def test_repeated_time_stamps_are_merged() -> None:
    # OpenSim RRA/CMC write a row at the end of one interval and again at the start of the next.
    df = pd.DataFrame({"time": [0.0, 0.1, 0.1, 0.2, 0.3], "a": [0.0, 1.0, 3.0, 4.0, 6.0]})
    mean = resample_frame(df, np.array([0.0, 0.1, 0.2]), kind="linear")
    np.testing.assert_allclose(mean["a"], [0.0, 2.0, 4.0])
    last = resample_frame(df, np.array([0.1, 0.15]), kind="linear", duplicates="last")
    np.testing.assert_allclose(last["a"], [3.0, 3.5])


def test_decreasing_time_is_an_error() -> None:
    df = pd.DataFrame({"time": [0.0, 0.2, 0.1], "a": [0.0, 1.0, 2.0]})
    with pytest.raises(DataError, match="decreases at row 3") as err:
        resample_frame(df, np.array([0.05]))
    assert err.value.key == "time"


def test_new_time_outside_the_data_is_an_error() -> None:
    df = pd.DataFrame({"time": np.linspace(0.1, 1.0, 10), "a": np.arange(10.0)})
    with pytest.raises(DataError, match="outside the data range 0.1-1 s") as err:
        resample_frame(df, np.array([0.0, 0.5]))
    assert err.value.key == "new_time"
    # Within 1e-9 s of the ends is the end itself.
    out = resample_frame(df, np.array([0.1 - 1e-12, 1.0 + 1e-12]))
    np.testing.assert_allclose(out["a"], [0.0, 9.0], atol=1e-9)


def test_nan_runs_are_not_interpolated_across() -> None:
    t = uniform_time(0.0, 1.0, 100.0)
    a = np.sin(2 * np.pi * t)
    a[40:50] = np.nan  # no samples from 0.40 to 0.49 s
    a[:3] = np.nan  # first valid sample at 0.03 s
    df = pd.DataFrame({"time": t, "R.ASIS.x": a, "R.ASIS.y": np.cos(2 * np.pi * t)})
    new_t = np.array([0.005, 0.025, 0.385, 0.39, 0.395, 0.445, 0.499, 0.50, 0.505, 1.0])
    out = resample_frame(df, new_t)
    expected_nan = [True, True, False, False, True, True, True, False, False, False]
    np.testing.assert_array_equal(out["R.ASIS.x"].isna(), expected_nan)
    valid = ~np.array(expected_nan)
    np.testing.assert_allclose(out["R.ASIS.x"][valid], np.sin(2 * np.pi * new_t[valid]), atol=1e-5)
    np.testing.assert_allclose(out["R.ASIS.y"], np.cos(2 * np.pi * new_t), atol=1e-5)


def test_bad_kind_and_non_numeric_columns_are_errors() -> None:
    df = pd.DataFrame({"time": [0.0, 1.0], "a": [1.0, 2.0]})
    with pytest.raises(DataError, match="kind"):
        resample_frame(df, np.array([0.5]), kind="quadratic")
    df["side"] = ["r", "l"]
    with pytest.raises(DataError, match="'side' is not numeric"):
        resample_frame(df, np.array([0.5]))


def test_empty_new_time_gives_an_empty_table() -> None:
    df = pd.DataFrame({"time": [0.0, 1.0], "a": [1.0, 2.0]})
    out = resample_frame(df, np.array([]))
    assert list(out.columns) == ["time", "a"] and len(out) == 0
