"""gaitflow.signal: filtering, resampling, gap filling, gait events, cycles and mirroring.

All functions work on numpy arrays or on wide tables (a ``time`` column in s and one column per
variable, gaitflow/OpenSim names) and raise :class:`gaitflow.errors.DataError` on bad input.
"""

from gaitflow.signal.cycles import GaitCycle, gait_cycles, half_cycle, normalise_cycles
from gaitflow.signal.events import GaitEvent, detect_gait_events, events_frame
from gaitflow.signal.filtering import lowpass, lowpass_frame, sampling_rate
from gaitflow.signal.gaps import Gap, fill_gaps, fill_marker_gaps, find_gaps, marker_columns
from gaitflow.signal.mirror import LATERAL_COORDINATES, mirror_left_right, mirror_name
from gaitflow.signal.resampling import common_time_base, resample_frame, uniform_time

__all__ = [
    "LATERAL_COORDINATES",
    "Gap",
    "GaitCycle",
    "GaitEvent",
    "common_time_base",
    "detect_gait_events",
    "events_frame",
    "fill_gaps",
    "fill_marker_gaps",
    "find_gaps",
    "gait_cycles",
    "half_cycle",
    "lowpass",
    "lowpass_frame",
    "marker_columns",
    "mirror_left_right",
    "mirror_name",
    "normalise_cycles",
    "resample_frame",
    "sampling_rate",
    "uniform_time",
]
