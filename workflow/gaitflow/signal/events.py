"""Gait events (heel strike, toe off) from the vertical ground reaction force.

A foot is in contact while its vertical force exceeds a threshold (20 N by default: above the
noise floor of a force plate, below the force of any real foot contact). Heel strike is an upward
crossing of the threshold, toe off a downward crossing, each timed by linear interpolation between
the two samples around the crossing, so the event time does not depend on the sampling phase.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pandas as pd

from gaitflow.errors import DataError

__all__ = ["GaitEvent", "detect_gait_events", "events_frame", "HEEL_STRIKE", "TOE_OFF", "SIDES"]

HEEL_STRIKE = "heel_strike"
TOE_OFF = "toe_off"
SIDES = ("r", "l")


@dataclass(frozen=True)
class GaitEvent:
    """One gait event: ``time_s`` (s), ``side`` ("r" or "l"), ``event`` ("heel_strike" or "toe_off")."""

    time_s: float
    side: str
    event: str


def _crossings(t: np.ndarray, f: np.ndarray, threshold: float) -> list[tuple[float, bool]]:
    """Threshold crossings as (time, True for upward / False for downward)."""
    contact = f > threshold
    # i is the last sample before each change of contact state.
    idx = np.flatnonzero(contact[1:] != contact[:-1])
    f0, f1 = f[idx], f[idx + 1]
    # f0 <= threshold < f1 (or the reverse), so f1 != f0 and the fraction lies in [0, 1].
    frac = (threshold - f0) / (f1 - f0)
    times = t[idx] + frac * (t[idx + 1] - t[idx])
    return [(float(x), bool(up)) for x, up in zip(times, contact[idx + 1], strict=True)]


def _debounce(
    crossings: list[tuple[float, bool]], min_contact_s: float, min_swing_s: float
) -> list[tuple[float, bool]]:
    """Remove phases shorter than their minimum duration, shortest first.

    A phase is the interval between two consecutive crossings: contact if it starts with an
    upward crossing, swing otherwise. Removing a phase removes both of its crossings and merges
    its two neighbours into one phase of the other kind. The shortest offending phase (relative
    to its minimum) goes first, so a 1 ms noise spike in swing is dropped before the 80 ms of
    swing that separate it from the real heel strike could be mistaken for a drop-out in stance.
    Phases cut by the start or end of the trial have an unknown duration and are kept.
    """
    times = [c[0] for c in crossings]
    ups = [c[1] for c in crossings]
    n = len(times)

    def score(i: int, j: int) -> float:
        """Duration of the phase from crossing i to j over its minimum; inf if long enough."""
        minimum = min_contact_s if ups[i] else min_swing_s
        duration = times[j] - times[i]
        return duration / minimum if duration < minimum else math.inf

    # A doubly linked list of the surviving crossings and a heap of candidate phases (score,
    # first crossing, second crossing), invalidated lazily: O(n log n) even for a signal that
    # hovers at the threshold for minutes and crosses it thousands of times.
    nxt = list(range(1, n + 1))
    prv = list(range(-1, n - 1))
    alive = [True] * n
    heap = [(sc, i, i + 1) for i in range(n - 1) if (sc := score(i, i + 1)) < math.inf]
    heapq.heapify(heap)
    while heap:
        _, i, j = heapq.heappop(heap)
        if not (alive[i] and alive[j] and nxt[i] == j):
            continue
        alive[i] = alive[j] = False
        p, q = prv[i], nxt[j]
        if p >= 0:
            nxt[p] = q
        if q < n:
            prv[q] = p
        if p >= 0 and q < n and (sc := score(p, q)) < math.inf:
            heapq.heappush(heap, (sc, p, q))
    return [c for c, keep in zip(crossings, alive, strict=True) if keep]


def detect_gait_events(
    time: np.ndarray,
    vertical_force: Mapping[str, np.ndarray],
    threshold_n: float = 20.0,
    min_contact_s: float = 0.1,
    min_swing_s: float = 0.1,
) -> list[GaitEvent]:
    """Heel strikes and toe offs from the vertical ground reaction force of each foot.

    Args:
        time: sample times (s), strictly increasing.
        vertical_force: side ("r"/"l") -> vertical force (N, positive up as in OpenSim), one
            value per time sample.
        threshold_n: contact threshold (N): contact while the force is above it.
        min_contact_s: contact phases shorter than this (s) are noise: ignored (the swing
            around them is one swing).
        min_swing_s: swing phases shorter than this (s) are noise: ignored (the contacts around
            them are one contact). Short phases are removed shortest first; with noise around
            the threshold at loading or unloading the event lands on one of the crossings
            inside the noise band.

    Returns:
        Events sorted by time (then side). Only crossings are events: a trial that starts in
        contact has no heel strike at its first sample, one that ends in contact no toe off.

    Raises:
        DataError: unknown side, length mismatch, non-increasing time, or NaN force (fill or
            trim it first).
    """
    t = np.asarray(time, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise DataError("time must be a 1-D array of at least two samples (s)", key="time")
    if not np.isfinite(t).all() or (np.diff(t) <= 0).any():
        raise DataError("time must be finite and strictly increasing (s)", key="time")
    if not np.isfinite(threshold_n):
        raise DataError(f"threshold_n must be a finite force (N), got {threshold_n!r}", key="threshold_n")
    for name, value in (("min_contact_s", min_contact_s), ("min_swing_s", min_swing_s)):
        if not (np.isfinite(value) and value >= 0):
            raise DataError(f"{name} must be a non-negative duration (s), got {value!r}", key=name)

    events: list[GaitEvent] = []
    for side, force in vertical_force.items():
        if side not in SIDES:
            raise DataError(f"side must be one of {SIDES}, got {side!r}", key="side")
        f = np.asarray(force, dtype=float)
        if f.shape != t.shape:
            raise DataError(
                f"vertical force of side {side!r} has {f.size} samples, time has {t.size}", key=f"vertical_force.{side}"
            )
        nan = ~np.isfinite(f)
        if nan.any():
            i = int(np.flatnonzero(nan)[0])
            raise DataError(
                f"vertical force of side {side!r} has {int(nan.sum())} NaN or infinite samples (first at "
                f"t={t[i]:.4f} s); fill or trim the gaps before detecting events",
                key=f"vertical_force.{side}",
            )
        crossings = _crossings(t, f, float(threshold_n))
        crossings = _debounce(crossings, float(min_contact_s), float(min_swing_s))
        events.extend(GaitEvent(tc, side, HEEL_STRIKE if up else TOE_OFF) for tc, up in crossings)
    events.sort(key=lambda e: (e.time_s, SIDES.index(e.side)))
    return events


def events_frame(events: list[GaitEvent]) -> pd.DataFrame:
    """Events as a table with columns ``time`` (s), ``side``, ``event``, sorted by time."""
    df = pd.DataFrame(
        {
            "time": pd.Series([e.time_s for e in events], dtype=float),
            "side": pd.Series([e.side for e in events], dtype="str"),
            "event": pd.Series([e.event for e in events], dtype="str"),
        }
    )
    return df.sort_values("time", kind="stable").reset_index(drop=True)
