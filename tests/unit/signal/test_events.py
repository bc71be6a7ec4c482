"""Gait events from vertical ground reaction forces: synthetic patterns and the Rajagopal walk."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gaitflow.errors import DataError
from gaitflow.signal import GaitEvent, detect_gait_events, events_frame

RATE = 1000.0
GRF_WALK = Path(__file__).resolve().parents[3] / "data" / "opensim_rajagopal_walk" / "grf_walk.mot"


def _trapezoids(
    t: np.ndarray, stances: list[tuple[float, float]], peak: float = 800.0, ramp: float = 0.1
) -> np.ndarray:
    """Piecewise-linear loading: 0 N -> peak over ``ramp`` s from each contact, back to 0 at its end."""
    knots_t, knots_f = [t[0]], [0.0]
    for a, b in stances:
        knots_t += [a, a + ramp, b - ramp, b]
        knots_f += [0.0, peak, peak, 0.0]
    knots_t.append(t[-1])
    knots_f.append(0.0)
    return np.interp(t, knots_t, knots_f)


def test_trapezoids_give_exact_crossing_times() -> None:
    t = np.arange(2001) / RATE
    f_r = _trapezoids(t, [(0.2, 0.9), (1.3, 1.95)])
    f_l = _trapezoids(t, [(0.75, 1.45)])
    events = detect_gait_events(t, {"r": f_r, "l": f_l}, threshold_n=20.0)
    # On a ramp of 800 N per 0.1 s, 20 N is reached 0.0025 s after contact starts.
    d = 20.0 / 800.0 * 0.1
    expected = [
        (0.2 + d, "r", "heel_strike"),
        (0.75 + d, "l", "heel_strike"),
        (0.9 - d, "r", "toe_off"),
        (1.3 + d, "r", "heel_strike"),
        (1.45 - d, "l", "toe_off"),
        (1.95 - d, "r", "toe_off"),
    ]
    assert [(e.side, e.event) for e in events] == [(s, k) for _, s, k in expected]
    np.testing.assert_allclose([e.time_s for e in events], [x for x, _, _ in expected], rtol=0, atol=1e-9)


def test_trial_starting_in_contact_has_no_heel_strike_at_the_start() -> None:
    t = np.arange(1001) / RATE
    f = _trapezoids(t, [(0.4, 0.95)])
    f[t < 0.3] = 600.0  # the previous stance, already loaded at t=0
    f[(t >= 0.3) & (t < 0.4)] = 0.0
    events = detect_gait_events(t, {"l": f})
    assert [e.event for e in events] == ["toe_off", "heel_strike", "toe_off"]
    assert events[0].time_s > 0.29 and events[0].time_s < 0.3


def test_noise_around_the_threshold_is_debounced() -> None:
    t = np.arange(2001) / RATE
    f = _trapezoids(t, [(0.2, 0.9), (1.3, 1.95)])
    rng = np.random.default_rng(1)
    f = f + rng.normal(0.0, 8.0, t.size)  # noise makes the force cross 20 N several times
    f[(t > 1.05) & (t < 1.07)] += 200.0  # a 20 ms spike in swing (a bump on the plate)
    f[(t > 0.5) & (t < 0.52)] = 0.0  # a 20 ms drop-out in stance
    raw = detect_gait_events(t, {"r": f}, min_contact_s=0.0, min_swing_s=0.0)
    assert len(raw) > 4  # the test is meaningful: the raw crossings chatter
    events = detect_gait_events(t, {"r": f})
    assert [e.event for e in events] == ["heel_strike", "toe_off", "heel_strike", "toe_off"]
    # Noise of 8 N on a ramp of 8000 N/s: the crossings scatter over a few ms around the truth.
    np.testing.assert_allclose([e.time_s for e in events], [0.2025, 0.8975, 1.3025, 1.9475], atol=0.004)
    # Events are crossings of the noisy signal, not smoothed times.
    assert {e.time_s for e in events} <= {e.time_s for e in raw}


def test_nan_force_is_an_error() -> None:
    t = np.arange(100) / RATE
    f = np.zeros(100)
    f[50] = np.nan
    with pytest.raises(DataError, match="side 'r' has 1 NaN") as err:
        detect_gait_events(t, {"r": f})
    assert err.value.key == "vertical_force.r"
    with pytest.raises(DataError, match="side must be one of"):
        detect_gait_events(t, {"right": np.zeros(100)})
    with pytest.raises(DataError, match="has 99 samples"):
        detect_gait_events(t, {"r": np.zeros(99)})


def test_events_frame_is_sorted_by_time() -> None:
    events = [GaitEvent(1.2, "r", "toe_off"), GaitEvent(0.3, "l", "heel_strike")]
    df = events_frame(events)
    assert list(df.columns) == ["time", "side", "event"]
    assert df["time"].tolist() == [0.3, 1.2] and df["side"].tolist() == ["l", "r"]
    assert events_frame([]).shape == (0, 3)


def _read_mot(path: Path) -> pd.DataFrame:
    header = [line.strip() for line in path.read_text().splitlines()]
    return pd.read_csv(path, sep="\t", skiprows=header.index("endheader") + 1)


def test_rajagopal_walk_events_are_plausible() -> None:
    grf = _read_mot(GRF_WALK)
    t = grf["time"].to_numpy()
    events = detect_gait_events(t, {"r": grf["ground_force_r_vy"].to_numpy(), "l": grf["ground_force_l_vy"].to_numpy()})
    table = events_frame(events).to_string(index=False)
    for side in ("r", "l"):
        mine = [e for e in events if e.side == side]
        kinds = [e.event for e in mine]
        assert "heel_strike" in kinds and "toe_off" in kinds, table
        assert all(0.0 <= e.time_s <= 2.39 for e in mine), table
        # Events of one foot alternate.
        assert all(a != b for a, b in zip(kinds, kinds[1:])), table
        stances = [b.time_s - a.time_s for a, b in zip(mine, mine[1:]) if a.event == "heel_strike"]
        assert stances and all(0.5 <= s <= 0.9 for s in stances), f"stance durations {stances}\n{table}"
    # Reference values of this data set (threshold 20 N), to 1 ms.
    np.testing.assert_allclose(
        [e.time_s for e in events], [0.2668, 0.8355, 1.0239, 1.4112, 1.5897, 2.1678], atol=1e-3, err_msg=table
    )


def test_force_hovering_at_the_threshold_is_fast_and_alternates() -> None:
    # A drifting plate offset near the threshold: thousands of crossings in 20 s at 2000 Hz.
    t = np.arange(40000) / 2000.0
    f = 20.0 + np.random.default_rng(2).normal(0.0, 5.0, t.size)
    events = detect_gait_events(t, {"r": f})
    kinds = [e.event for e in events]
    assert all(a != b for a, b in zip(kinds, kinds[1:]))
    gaps = np.diff([e.time_s for e in events])
    assert (gaps >= 0.1).all()  # every surviving phase satisfies its minimum
