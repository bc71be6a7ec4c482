"""Resampling of wide tables onto a new time base, without extrapolation.

Typical uses: markers at 100 Hz and ground reactions at 2000 Hz onto one common time base, OpenSim
outputs with repeated time stamps (RRA/CMC write a row at the end of one integration interval and
again at the start of the next) onto a uniform grid, and gait cycles onto 0-100 %.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import pandas as pd
from scipy.interpolate import CubicSpline

from gaitflow.errors import DataError

__all__ = ["uniform_time", "resample_frame", "common_time_base", "TIME_TOLERANCE_S"]

#: Two time stamps closer than this (s) are the same instant: it absorbs the rounding of
#: ``start + i / rate`` and of times printed with a few decimals in OpenSim files.
TIME_TOLERANCE_S = 1e-9

_KINDS = ("linear", "cubic")


def uniform_time(start_s: float, end_s: float, rate_hz: float) -> np.ndarray:
    """Uniform time base (s) from ``start_s`` (included) in steps of ``1 / rate_hz``.

    The last sample is the last one not later than ``end_s`` (within 1e-9 s), so ``end_s`` is
    included when ``end_s - start_s`` is a whole number of steps.
    """
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise DataError(f"rate must be a positive number of Hz, got {rate_hz!r}", key="rate_hz")
    if not (np.isfinite(start_s) and np.isfinite(end_s)) or end_s < start_s - TIME_TOLERANCE_S:
        raise DataError(f"time range {start_s!r}-{end_s!r} s is empty or not finite", key="end_s")
    n = int(np.floor((end_s - start_s + TIME_TOLERANCE_S) * rate_hz)) + 1
    # start + i / rate rather than a cumulative sum or start + i * (1 / rate): one rounding only,
    # so 0.01 * 100 is exactly 1.0 and the grid matches stamps written by other tools.
    return start_s + np.arange(n) / rate_hz


def common_time_base(ranges: Sequence[tuple[float, float]], rate_hz: float) -> np.ndarray:
    """Uniform time base (s) at ``rate_hz`` covering the overlap of all ``(start_s, end_s)`` ranges.

    Raises DataError if no ranges are given or if they do not overlap.
    """
    ranges = [(float(a), float(b)) for a, b in ranges]
    if not ranges:
        raise DataError("common_time_base needs at least one time range", key="ranges")
    start = max(a for a, _ in ranges)
    end = min(b for _, b in ranges)
    if end < start - TIME_TOLERANCE_S:
        listed = ", ".join(f"{a:.4f}-{b:.4f} s" for a, b in ranges)
        raise DataError(f"time ranges do not overlap: {listed}", key="ranges")
    return uniform_time(start, max(start, end), rate_hz)


def _clean_time(df: pd.DataFrame, time_column: str, duplicates: str) -> pd.DataFrame:
    """Return ``df`` with a strictly increasing time column: repeated stamps merged."""
    if time_column not in df.columns:
        raise DataError(f"table has no time column {time_column!r}", key=time_column)
    t = df[time_column].to_numpy(dtype=float)
    if not np.isfinite(t).all():
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise DataError(f"column {time_column!r} has a NaN or infinite time stamp at row {i + 1}", key=time_column)
    dt = np.diff(t)
    if (dt < 0).any():
        # Time running backwards is not a repeated stamp but a broken file (two trials
        # concatenated, a wrong sort): refuse rather than guess an order.
        i = int(np.flatnonzero(dt < 0)[0])
        raise DataError(
            f"column {time_column!r} decreases at row {i + 2} (t={t[i]:.6g} s followed by t={t[i + 1]:.6g} s)",
            key=time_column,
        )
    if not (dt == 0).any():
        return df
    if duplicates == "last":
        return df.drop_duplicates(subset=time_column, keep="last").reset_index(drop=True)
    # Mean of the rows sharing a stamp; NaN entries are skipped, so a value present in any of
    # the repeated rows survives.
    return df.groupby(time_column, sort=True, as_index=False).mean()


def _valid_runs(valid: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges ``[i0, i1]`` (inclusive) of consecutive True values."""
    padded = np.concatenate(([False], valid, [False]))
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _interpolate(t: np.ndarray, y: np.ndarray, new_t: np.ndarray, kind: str) -> np.ndarray:
    """Interpolate ``y`` (n, ...) sampled at increasing ``t`` at ``new_t`` inside ``[t0, t-1]``."""
    if t.size == 1:
        return np.broadcast_to(y[0], (new_t.size, *y.shape[1:])).copy()
    if kind == "linear":
        if y.ndim == 1:
            return np.interp(new_t, t, y)
        return np.column_stack([np.interp(new_t, t, y[:, j]) for j in range(y.shape[1])])
    # Not-a-knot end conditions: exact for cubic polynomials, no assumption about end slopes.
    return CubicSpline(t, y, axis=0, bc_type="not-a-knot", extrapolate=False)(new_t)


def resample_frame(
    df: pd.DataFrame,
    new_time: np.ndarray,
    kind: str = "cubic",
    time_column: str = "time",
    *,
    duplicates: Literal["mean", "last"] = "mean",
) -> pd.DataFrame:
    """Interpolate every column of a wide table at ``new_time`` (s).

    Args:
        df: wide table: a time column (s, non-decreasing) and numeric columns.
        new_time: times (s) to sample at; all inside the time range of ``df`` (within 1e-9 s).
        kind: ``"cubic"`` (scipy CubicSpline, not-a-knot ends) or ``"linear"``.
        time_column: name of the time column.
        duplicates: rows with the same time stamp (OpenSim RRA/CMC outputs) are merged by their
            ``"mean"`` (default) or the ``"last"`` one is kept.

    NaN samples are never interpolated across: each run of valid samples of a column is
    interpolated on its own, and a new time inside a NaN run gives NaN (fill gaps first with
    :func:`gaitflow.signal.fill_gaps` if you want values there).

    Returns:
        New table: the time column equal to ``new_time``, then the other columns in their order.

    Raises:
        DataError: unknown ``kind``, a decreasing or NaN time column, non-numeric columns, or
            ``new_time`` outside the data (no extrapolation).
    """
    if kind not in _KINDS:
        raise DataError(f"interpolation kind must be one of {_KINDS}, got {kind!r}", key="kind")
    if duplicates not in ("mean", "last"):
        raise DataError(f"duplicates must be 'mean' or 'last', got {duplicates!r}", key="duplicates")
    value_cols = [c for c in df.columns if c != time_column]
    for c in value_cols:
        if not pd.api.types.is_numeric_dtype(df[c]) or pd.api.types.is_bool_dtype(df[c]):
            raise DataError(f"column {c!r} is not numeric ({df[c].dtype}) and cannot be interpolated", key=str(c))
    clean = _clean_time(df, time_column, duplicates)
    t = clean[time_column].to_numpy(dtype=float)
    if t.size == 0:
        raise DataError("cannot resample an empty table", key=time_column)

    new_t = np.asarray(new_time, dtype=float)
    if new_t.ndim != 1 or not np.isfinite(new_t).all():
        raise DataError("new_time must be a 1-D array of finite times (s)", key="new_time")
    if new_t.size and (new_t.min() < t[0] - TIME_TOLERANCE_S or new_t.max() > t[-1] + TIME_TOLERANCE_S):
        raise DataError(
            f"new time {new_t.min():.6g}-{new_t.max():.6g} s lies outside the data range "
            f"{t[0]:.6g}-{t[-1]:.6g} s; resampling does not extrapolate",
            key="new_time",
        )
    # Stamps within the tolerance of the data range are taken as the end samples themselves.
    query = np.clip(new_t, t[0], t[-1])

    values = clean[value_cols].to_numpy(dtype=float) if value_cols else np.empty((t.size, 0))
    result = np.full((new_t.size, len(value_cols)), np.nan)
    complete = np.isfinite(values).all(axis=0)
    # Columns without NaN share one spline over a 2-D array (the common case: one call).
    if complete.any():
        shared = _interpolate(t, values[:, complete], query, kind)
        result[:, complete] = shared.reshape(new_t.size, int(complete.sum()))
    for j in np.flatnonzero(~complete):
        for i0, i1 in _valid_runs(np.isfinite(values[:, j])):
            inside = (query >= t[i0] - TIME_TOLERANCE_S) & (query <= t[i1] + TIME_TOLERANCE_S)
            if inside.any():
                q = np.clip(query[inside], t[i0], t[i1])
                result[inside, j] = _interpolate(t[i0 : i1 + 1], values[i0 : i1 + 1, j], q, kind)
    # One constructor call: inserting hundreds of marker columns one by one fragments the frame.
    out = pd.DataFrame(np.column_stack([new_t, result]), columns=[time_column, *value_cols])
    out.attrs = dict(df.attrs)
    return out
