"""Gait cycles from events, and time normalisation to 0-100 % of the cycle."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from gaitflow.errors import DataError
from gaitflow.signal._checks import signal_columns
from gaitflow.signal.events import HEEL_STRIKE, SIDES, TOE_OFF, GaitEvent
from gaitflow.signal.resampling import TIME_TOLERANCE_S, resample_frame

__all__ = ["GaitCycle", "gait_cycles", "normalise_cycles", "half_cycle"]


@dataclass(frozen=True)
class GaitCycle:
    """One gait cycle of one side: heel strike (``start_s``, s) to the next heel strike (``end_s``, s).

    ``toe_off_s`` (s) is the toe off of the same side inside the cycle, None if none was detected.
    ``index`` counts the cycles of one side from 0.
    """

    index: int
    side: str
    start_s: float
    end_s: float
    toe_off_s: float | None

    @property
    def duration_s(self) -> float:
        """Cycle duration (s)."""
        return self.end_s - self.start_s

    @property
    def stance_percent(self) -> float | None:
        """Toe off as percent (0-100) of the cycle: the stance phase duration; None without toe off."""
        if self.toe_off_s is None:
            return None
        return 100.0 * (self.toe_off_s - self.start_s) / (self.end_s - self.start_s)


def gait_cycles(events: list[GaitEvent], side: str = "r", *, min_cycles: int = 0) -> list[GaitCycle]:
    """Gait cycles of ``side`` between consecutive heel strikes of that side.

    Each cycle carries the first toe off of the same side strictly inside it (None if none).
    A trial with fewer than two heel strikes of ``side`` has no cycle: the result is empty,
    unless ``min_cycles`` asks for more.

    Raises:
        DataError: unknown side, or fewer than ``min_cycles`` cycles (the message says how many
            heel strikes were found, and when).
    """
    if side not in SIDES:
        raise DataError(f"side must be one of {SIDES}, got {side!r}", key="side")
    strikes = sorted(e.time_s for e in events if e.side == side and e.event == HEEL_STRIKE)
    toe_offs = sorted(e.time_s for e in events if e.side == side and e.event == TOE_OFF)
    cycles = []
    for k, (start, end) in enumerate(zip(strikes[:-1], strikes[1:], strict=True)):
        inside = [t for t in toe_offs if start < t < end]
        cycles.append(GaitCycle(k, side, start, end, inside[0] if inside else None))
    if len(cycles) < min_cycles:
        found = ", ".join(f"{s:.3f}" for s in strikes)
        raise DataError(
            f"{min_cycles} gait cycle(s) of side {side!r} needed, found {len(cycles)}: a cycle runs from one "
            f"heel strike to the next, and {len(strikes)} heel strike(s){f' (t={found} s)' if strikes else ''} "
            f"were found among {len(events)} events; check the trial length and the force threshold",
            key="events",
        )
    return cycles


def normalise_cycles(
    df: pd.DataFrame,
    cycles: Sequence[GaitCycle],
    n_points: int = 101,
    columns: Sequence[str] | None = None,
    time_column: str = "time",
) -> pd.DataFrame:
    """Time-normalise a wide table to percent of each gait cycle.

    Each cycle is sampled at ``start_s + percent / 100 * (end_s - start_s)`` for ``n_points``
    percent values from 0 to 100 inclusive, by cubic interpolation
    (:func:`gaitflow.signal.resample_frame`; NaN runs stay NaN).

    Returns:
        Long-wide table: ``cycle`` (the cycle's ``index``), ``percent`` (0-100), then the signal
        columns (default all but the time column), cycles in the given order.

    Raises:
        DataError: no cycles, repeated cycle indices, ``n_points < 2``, or a cycle outside the
            time range of ``df``.
    """
    if not cycles:
        raise DataError(
            "no gait cycles to normalise (gait_cycles needs at least two heel strikes of one side)", key="cycles"
        )
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 2:
        raise DataError(f"n_points must be an integer >= 2, got {n_points!r}", key="n_points")
    indices = [c.index for c in cycles]
    if len(set(indices)) != len(indices):
        raise DataError(
            f"cycle indices repeat ({indices}); normalise the cycles of one side at a time", key="cycles"
        )
    cols = signal_columns(df, columns, time_column)

    t = df[time_column].to_numpy(dtype=float)
    t0, t1 = float(np.nanmin(t)), float(np.nanmax(t))
    for c in cycles:
        if c.end_s <= c.start_s:
            raise DataError(
                f"cycle {c.index} ends (t={c.end_s:.4f} s) before it starts (t={c.start_s:.4f} s)", key="cycles"
            )
        if c.start_s < t0 - TIME_TOLERANCE_S or c.end_s > t1 + TIME_TOLERANCE_S:
            raise DataError(
                f"cycle {c.index} ({c.side}, t={c.start_s:.4f}-{c.end_s:.4f} s) is not inside the data "
                f"(t={t0:.4f}-{t1:.4f} s)",
                key="cycles",
            )

    # linspace hits 0 and 100 exactly (and whole percents for 101 points).
    percent = np.linspace(0.0, 100.0, n_points)
    # One interpolation for all cycles: the spline of each column is built once.
    new_time = np.concatenate([c.start_s + percent / 100.0 * (c.end_s - c.start_s) for c in cycles])
    sampled = resample_frame(df[[time_column, *cols]], new_time, kind="cubic", time_column=time_column)
    head = pd.DataFrame(
        {"cycle": np.repeat(np.asarray(indices, dtype=np.int64), n_points), "percent": np.tile(percent, len(cycles))}
    )
    out = pd.concat([head, sampled[cols].reset_index(drop=True)], axis=1)
    out.attrs = dict(df.attrs)
    return out


def half_cycle(
    df: pd.DataFrame,
    cycle: GaitCycle,
    contralateral_heel_strike_s: float,
    time_column: str = "time",
) -> pd.DataFrame:
    """Rows of ``df`` from the cycle's heel strike to the opposite foot's heel strike (s), inclusive.

    This is the half gait cycle used by predictive simulations with left-right symmetry. The
    rows are the samples inside the span (no interpolation to the event times), index reset.

    Raises:
        DataError: the contralateral heel strike is not inside the cycle, or no samples in the span.
    """
    if time_column not in df.columns:
        raise DataError(f"table has no time column {time_column!r}", key=time_column)
    hs = float(contralateral_heel_strike_s)
    if not cycle.start_s < hs < cycle.end_s:
        raise DataError(
            f"contralateral heel strike at t={hs:.4f} s is not inside cycle {cycle.index} "
            f"({cycle.side}, t={cycle.start_s:.4f}-{cycle.end_s:.4f} s)",
            key="contralateral_heel_strike_s",
        )
    t = df[time_column].to_numpy(dtype=float)
    rows = (t >= cycle.start_s - TIME_TOLERANCE_S) & (t <= hs + TIME_TOLERANCE_S)
    if not rows.any():
        raise DataError(
            f"no samples between t={cycle.start_s:.4f} s and t={hs:.4f} s "
            f"(data t={np.nanmin(t):.4f}-{np.nanmax(t):.4f} s)",
            key=time_column,
        )
    return df.loc[rows].reset_index(drop=True)
