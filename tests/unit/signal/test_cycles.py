"""Gait cycles and time normalisation."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gaitflow.errors import DataError
from gaitflow.signal import GaitCycle, GaitEvent, gait_cycles, half_cycle, normalise_cycles, uniform_time

PERIOD = 1.1  # s
FIRST_HS = 0.23  # s, not on the 100 Hz grid


def _periodic() -> tuple[pd.DataFrame, list[GaitEvent]]:
    t = uniform_time(0.0, 4.0, 100.0)
    phase = 2 * np.pi * (t - FIRST_HS) / PERIOD
    knee = 0.6 * np.sin(phase) + 0.2 * np.cos(2 * phase)
    df = pd.DataFrame({"time": t, "knee_angle_r": knee, "grf_r.fy": 300 + 400 * np.cos(phase)})
    events = []
    for k in range(4):
        hs = FIRST_HS + k * PERIOD
        events += [
            GaitEvent(hs, "r", "heel_strike"),
            GaitEvent(hs + 0.62 * PERIOD, "r", "toe_off"),
            GaitEvent(hs + 0.5 * PERIOD, "l", "heel_strike"),
        ]
    return df, events


def test_cycles_between_consecutive_heel_strikes() -> None:
    _, events = _periodic()
    cycles = gait_cycles(events, "r")
    assert [c.index for c in cycles] == [0, 1, 2]
    assert cycles[1].start_s == pytest.approx(FIRST_HS + PERIOD)
    assert cycles[1].end_s == pytest.approx(FIRST_HS + 2 * PERIOD)
    assert all(c.toe_off_s is not None and c.stance_percent == pytest.approx(62.0) for c in cycles)
    assert cycles[0].duration_s == pytest.approx(PERIOD)


def test_periodic_signal_gives_identical_normalised_cycles() -> None:
    df, events = _periodic()
    cycles = gait_cycles(events, "r")
    out = normalise_cycles(df, cycles)
    assert list(out.columns) == ["cycle", "percent", "knee_angle_r", "grf_r.fy"]
    assert len(out) == 3 * 101
    by_cycle = [g for _, g in out.groupby("cycle")]
    for g in by_cycle:
        np.testing.assert_array_equal(g["percent"].to_numpy(), np.arange(101.0))  # exact grid
        phase = 2 * np.pi * g["percent"].to_numpy() / 100
        np.testing.assert_allclose(g["knee_angle_r"], 0.6 * np.sin(phase) + 0.2 * np.cos(2 * phase), atol=1e-4)
    for g in by_cycle[1:]:
        np.testing.assert_allclose(g["knee_angle_r"].to_numpy(), by_cycle[0]["knee_angle_r"].to_numpy(), atol=1e-4)
        np.testing.assert_allclose(g["grf_r.fy"].to_numpy(), by_cycle[0]["grf_r.fy"].to_numpy(), atol=1e-2)
    assert out["cycle"].dtype == np.int64


def test_n_points_and_columns() -> None:
    df, events = _periodic()
    out = normalise_cycles(df, gait_cycles(events, "r")[:1], n_points=51, columns=["grf_r.fy"])
    assert list(out.columns) == ["cycle", "percent", "grf_r.fy"]
    np.testing.assert_array_equal(out["percent"], np.arange(0.0, 101.0, 2.0))


def test_no_cycle_explains_how_many_heel_strikes_were_found() -> None:
    events = [
        GaitEvent(0.267, "r", "heel_strike"),
        GaitEvent(1.024, "r", "toe_off"),
        GaitEvent(0.836, "l", "heel_strike"),
    ]
    assert gait_cycles(events, "r") == []  # a short trial is not an error by itself
    with pytest.raises(DataError, match=r"and 1 heel strike\(s\) \(t=0.267 s\) were found among 3 events"):
        gait_cycles(events, "r", min_cycles=1)
    with pytest.raises(DataError, match="and 0 heel strike"):
        gait_cycles([], "l", min_cycles=1)
    with pytest.raises(DataError, match="no gait cycles to normalise"):
        normalise_cycles(pd.DataFrame({"time": [0.0, 1.0]}), [])


def test_cycle_outside_the_data_is_an_error() -> None:
    df, _ = _periodic()
    with pytest.raises(DataError, match="cycle 7 .* is not inside the data"):
        normalise_cycles(df, [GaitCycle(7, "r", 3.5, 4.6, None)])


def test_half_cycle_runs_to_the_opposite_heel_strike() -> None:
    df, events = _periodic()
    cycle = gait_cycles(events, "r")[0]
    left_hs = FIRST_HS + 0.5 * PERIOD
    half = half_cycle(df, cycle, left_hs)
    assert half["time"].iloc[0] >= cycle.start_s and half["time"].iloc[-1] <= left_hs
    assert half["time"].iloc[0] - cycle.start_s < 0.01 and left_hs - half["time"].iloc[-1] < 0.01
    assert half.index[0] == 0
    with pytest.raises(DataError, match="not inside cycle 0"):
        half_cycle(df, cycle, cycle.end_s + 0.1)
