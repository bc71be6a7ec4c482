"""Zero-lag Butterworth low-pass: gain, phase, validation, tables."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gaitflow.errors import DataError
from gaitflow.signal import lowpass, lowpass_frame, sampling_rate


def _sine(freq_hz: float, rate_hz: float, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    return t, np.sin(2 * np.pi * freq_hz * t)


def _interior(x: np.ndarray, rate_hz: float, margin_s: float = 1.0) -> np.ndarray:
    """Samples away from the ends, where the filter's edge transients have died out."""
    m = int(margin_s * rate_hz)
    return x[m:-m]


def test_passband_sine_keeps_gain_and_has_no_phase_lag() -> None:
    rate = 100.0
    t, x = _sine(1.0, rate, 10.0)
    y = lowpass(x, rate, cutoff_hz=6.0, order=4)
    xi, yi, ti = _interior(x, rate), _interior(y, rate), _interior(t, rate)
    assert np.max(np.abs(yi)) == pytest.approx(1.0, abs=1e-3)
    # Peaks at the same samples: zero lag.
    x_peaks = np.flatnonzero((xi[1:-1] > xi[:-2]) & (xi[1:-1] > xi[2:]))
    y_peaks = np.flatnonzero((yi[1:-1] > yi[:-2]) & (yi[1:-1] > yi[2:]))
    np.testing.assert_array_equal(x_peaks, y_peaks)
    # Least-squares phase of the output against the input sine: zero to numerical precision.
    w = 2 * np.pi * ti
    phase = np.arctan2(yi @ np.cos(w), yi @ np.sin(w))
    assert abs(phase) < 1e-6


def test_stopband_component_is_removed() -> None:
    rate = 100.0
    _, x = _sine(30.0, rate, 10.0)
    y = lowpass(x, rate, cutoff_hz=6.0, order=4)
    assert np.max(np.abs(_interior(y, rate))) < 1e-3


@pytest.mark.parametrize("order", [2, 4])
def test_zero_lag_gain_at_cutoff_is_one_half(order: int) -> None:
    # |H(fc)|^2 = 1/2 for a Butterworth, and the forward-backward pass applies |H|^2.
    rate, cutoff = 1000.0, 6.0
    _, x = _sine(cutoff, rate, 20.0)
    y = lowpass(x, rate, cutoff_hz=cutoff, order=order)
    assert np.max(np.abs(_interior(y, rate))) == pytest.approx(0.5, abs=1e-2)


def test_filters_along_the_given_axis_of_2d_arrays() -> None:
    rate = 100.0
    t = np.arange(300) / rate
    x = np.column_stack([np.sin(2 * np.pi * 1 * t), np.cos(2 * np.pi * 15 * t), t**2])
    y0 = lowpass(x, rate, 6.0)
    y1 = lowpass(x.T, rate, 6.0, axis=1)
    for j in range(x.shape[1]):
        np.testing.assert_allclose(y0[:, j], lowpass(x[:, j], rate, 6.0), rtol=0, atol=1e-12)
    np.testing.assert_allclose(y1, y0.T, rtol=0, atol=1e-12)


def test_constant_is_unchanged_and_short_signals_do_not_crash() -> None:
    np.testing.assert_allclose(lowpass(np.full(50, 3.5), 100.0, 6.0), 3.5, atol=1e-12)
    short = np.array([1.0, 2.0, 1.5, 1.0, 0.5])  # shorter than scipy's default pad of 15
    y = lowpass(short, 100.0, 6.0)
    assert y.shape == short.shape and np.isfinite(y).all()
    np.testing.assert_array_equal(lowpass(np.array([2.0]), 100.0, 6.0), [2.0])


def test_cutoff_at_or_above_nyquist_is_rejected() -> None:
    with pytest.raises(DataError, match="Nyquist frequency \\(50 Hz") as err:
        lowpass(np.zeros(100), 100.0, cutoff_hz=50.0)
    assert err.value.key == "cutoff_hz"
    with pytest.raises(DataError, match="order"):
        lowpass(np.zeros(100), 100.0, 6.0, order=0)


def test_nan_is_rejected_with_advice() -> None:
    x = np.sin(np.arange(100) / 10.0)
    x[40] = np.nan
    with pytest.raises(DataError, match="fill the gaps"):
        lowpass(x, 100.0, 6.0)


def _frame(rate: float = 200.0, n: int = 400) -> pd.DataFrame:
    t = np.arange(n) / rate
    return pd.DataFrame(
        {
            "time": t,
            "knee_angle_r": np.sin(2 * np.pi * 1.0 * t) + 0.1 * np.sin(2 * np.pi * 40.0 * t),
            "grf_r.fy": 700 + 50 * np.sin(2 * np.pi * 2.0 * t),
        }
    )


def test_lowpass_frame_filters_columns_and_keeps_time() -> None:
    df = _frame()
    out = lowpass_frame(df, cutoff_hz=6.0)
    pd.testing.assert_series_equal(out["time"], df["time"])
    expected = lowpass(df["knee_angle_r"].to_numpy(), 200.0, 6.0)
    np.testing.assert_allclose(out["knee_angle_r"], expected, atol=1e-12)
    only = lowpass_frame(df, cutoff_hz=6.0, columns=["grf_r.fy"])
    pd.testing.assert_series_equal(only["knee_angle_r"], df["knee_angle_r"])
    assert list(out.columns) == list(df.columns)


def test_lowpass_frame_names_the_nan_column() -> None:
    df = _frame()
    df.loc[10, "grf_r.fy"] = np.nan
    with pytest.raises(DataError, match="grf_r.fy") as err:
        lowpass_frame(df, 6.0)
    assert err.value.key == "grf_r.fy"


def test_lowpass_frame_refuses_non_uniform_time() -> None:
    df = _frame()
    df.loc[200:, "time"] += 0.001  # one step 20 % longer
    with pytest.raises(DataError, match="resample first") as err:
        lowpass_frame(df, 6.0)
    assert err.value.key == "time"


def test_sampling_rate_tolerates_printed_time_stamps() -> None:
    t = np.round(np.arange(1000) * 0.0005, 4)  # 2000 Hz written with 4 decimals
    assert sampling_rate(t) == pytest.approx(2000.0, rel=1e-9)
