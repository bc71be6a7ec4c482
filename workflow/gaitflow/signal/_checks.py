"""Input checks shared by the signal functions (wide tables with a time column)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from gaitflow.errors import DataError


def increasing_time(time: np.ndarray, name: str = "time", source: str | None = None) -> np.ndarray:
    """The time stamps (s) as float array; DataError unless finite and strictly increasing."""
    t = np.asarray(time, dtype=float)
    if not np.isfinite(t).all():
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise DataError(f"column {name!r} has a NaN or infinite time stamp at row {i + 1}", path=source, key=name)
    dt = np.diff(t)
    if (dt <= 0).any():
        i = int(np.flatnonzero(dt <= 0)[0])
        raise DataError(
            f"column {name!r} is not strictly increasing at row {i + 2} (t={t[i]:.6g} s followed by "
            f"t={t[i + 1]:.6g} s); resample first (gaitflow.signal.resample_frame)",
            path=source,
            key=name,
        )
    return t


def signal_columns(df: pd.DataFrame, columns: Sequence[str] | None, time_column: str) -> list[str]:
    """The columns to process (default: all but time); DataError if time or a column is missing."""
    if time_column not in df.columns:
        raise DataError(f"table has no time column {time_column!r}", key=time_column)
    cols = [c for c in df.columns if c != time_column] if columns is None else list(columns)
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise DataError(f"columns not in the table: {missing}", key=str(missing[0]))
    return cols
