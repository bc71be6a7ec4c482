"""Zero-lag low-pass filtering of gait signals (markers, coordinates, ground reactions).

The filter is a Butterworth low-pass run forward and backward (:func:`scipy.signal.sosfiltfilt`).
``order`` and ``cutoff_hz`` are the parameters of the *designed* filter, the way OpenSim's tools,
Visual3D and most papers report them ("4th-order Butterworth, 6 Hz"). The forward-backward pass
squares the magnitude response, so the applied filter has order ``2 * order``, zero phase lag, and a
gain of exactly 1/2 (-6 dB) at ``cutoff_hz`` instead of 1/sqrt(2). No cutoff correction for the
double pass (Winter 2009, sec. 3.4.4.3) is applied: pass the corrected cutoff if you want one.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from scipy import signal

from gaitflow.errors import DataError
from gaitflow.signal._checks import increasing_time, signal_columns

__all__ = ["lowpass", "lowpass_frame", "sampling_rate"]

#: Largest allowed relative deviation of a time step from the median step before a table is
#: called non-uniform. A filter designed for one rate is wrong at another.
UNIFORM_TOLERANCE = 0.01


def _check_design(rate_hz: float, cutoff_hz: float, order: int) -> None:
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise DataError(f"sampling rate must be a positive number of Hz, got {rate_hz!r}", key="rate_hz")
    nyquist = rate_hz / 2.0
    if not (np.isfinite(cutoff_hz) and 0 < cutoff_hz < nyquist):
        raise DataError(
            f"cutoff frequency must be between 0 and the Nyquist frequency ({nyquist:g} Hz at "
            f"{rate_hz:g} Hz sampling), got {cutoff_hz!r} Hz",
            key="cutoff_hz",
        )
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or order < 1:
        raise DataError(f"filter order must be a positive integer, got {order!r}", key="order")


def lowpass(
    values: np.ndarray,
    rate_hz: float,
    cutoff_hz: float,
    order: int = 4,
    axis: int = 0,
) -> np.ndarray:
    """Zero-lag Butterworth low-pass filter of uniformly sampled data.

    Args:
        values: samples (any unit), filtered along ``axis``; any number of dimensions.
        rate_hz: sampling rate (Hz).
        cutoff_hz: cutoff frequency (Hz) of the designed filter, below ``rate_hz / 2``.
        order: order of the designed Butterworth filter; the zero-lag result has order
            ``2 * order`` and gain 1/2 at ``cutoff_hz`` (see the module docstring).
        axis: time axis of ``values``.

    Returns:
        Filtered array, same shape as ``values``, float.

    Raises:
        DataError: bad rate/cutoff/order, or non-finite samples (fill gaps first).
    """
    _check_design(rate_hz, cutoff_hz, order)
    x = np.asarray(values, dtype=float)
    if x.ndim == 0:
        raise DataError("lowpass needs an array of samples, got a scalar", key="values")
    n = x.shape[axis]
    bad = ~np.isfinite(x)
    if bad.any():
        raise DataError(
            f"{int(bad.sum())} of {x.size} samples are NaN or infinite; fill the gaps "
            "(gaitflow.signal.fill_gaps) before filtering",
            key="values",
        )
    if n < 2:
        # One sample is a constant, and a low-pass filter has unit gain at 0 Hz.
        return x.copy()
    sos = signal.butter(order, cutoff_hz, btype="low", fs=rate_hz, output="sos")
    # scipy's default padding (odd extension of 3*(2*sections+1) samples) needs a signal longer
    # than the pad; short trials (a few frames of a cropped event) get a shorter pad and
    # therefore slightly larger edge transients instead of an exception.
    default_padlen = 3 * (2 * len(sos) + 1 - min(int((sos[:, 2] == 0).sum()), int((sos[:, 5] == 0).sum())))
    return signal.sosfiltfilt(sos, x, axis=axis, padtype="odd", padlen=min(default_padlen, n - 1))


def sampling_rate(time: np.ndarray, name: str = "time", source: str | None = None) -> float:
    """Sampling rate (Hz) of a uniformly sampled time column (s).

    The rate is 1 / median time step. Raises DataError if the time is not strictly increasing or if
    any step differs from the median by more than 1 % (the data must be resampled first).
    """
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise DataError(f"column {name!r} needs at least two samples to define a sampling rate", path=source, key=name)
    t = increasing_time(t, name, source)
    dt = np.diff(t)
    step = float(np.median(dt))
    worst = int(np.argmax(np.abs(dt - step)))
    if abs(dt[worst] - step) > UNIFORM_TOLERANCE * step:
        raise DataError(
            f"column {name!r} is not uniformly sampled: step {dt[worst]:.6g} s at t={t[worst]:.6g} s "
            f"versus median step {step:.6g} s (tolerance 1 %); resample first "
            "(gaitflow.signal.resample_frame)",
            path=source,
            key=name,
        )
    return 1.0 / step


def lowpass_frame(
    df: pd.DataFrame,
    cutoff_hz: float,
    order: int = 4,
    columns: Sequence[str] | None = None,
    time_column: str = "time",
) -> pd.DataFrame:
    """Zero-lag Butterworth low-pass filter of the columns of a uniformly sampled wide table.

    Args:
        df: wide table with a time column (s) and one column per variable.
        cutoff_hz: cutoff frequency (Hz) of the designed filter (see :func:`lowpass`).
        order: order of the designed Butterworth filter (the zero-lag result has ``2 * order``).
        columns: columns to filter; default all columns except the time column.
        time_column: name of the time column (s).

    Returns:
        A copy of ``df`` with the chosen columns filtered; other columns are unchanged.

    Raises:
        DataError: missing/non-numeric columns, NaN samples (named by column), or a time column
            that is not uniformly sampled.
    """
    cols = signal_columns(df, columns, time_column)
    for c in cols:
        if not pd.api.types.is_numeric_dtype(df[c]) or pd.api.types.is_bool_dtype(df[c]):
            raise DataError(f"column {c!r} is not numeric ({df[c].dtype})", key=str(c))
        n_bad = int((~np.isfinite(df[c].to_numpy(dtype=float))).sum())
        if n_bad:
            raise DataError(
                f"column {c!r} has {n_bad} NaN or infinite samples; fill the gaps "
                "(gaitflow.signal.fill_gaps / fill_marker_gaps) before filtering",
                key=str(c),
            )
    rate = sampling_rate(df[time_column].to_numpy(), name=time_column)
    out = df.copy()
    if cols:
        # Filter all columns in one call: the same filter, one sosfiltfilt over a 2-D array.
        filtered = lowpass(df[cols].to_numpy(dtype=float), rate, cutoff_hz, order=order, axis=0)
        for j, c in enumerate(cols):
            out[c] = filtered[:, j]
    return out
