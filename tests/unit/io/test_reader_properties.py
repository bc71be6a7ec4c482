"""Property-based tests of the TRC and Storage (.sto/.mot) readers: a damaged file gives either the right
table or a DataError naming the file, never a silently different table.

Each example writes a random table with gaitflow's own writer, damages the text in one way (random
truncation, a dropped field, a NaN/empty or non-numeric cell, shuffled columns, a flipped inDegrees
flag) and reads it back. "The right table" is what the damaged file says: the written table, columns
matched by name, with NaN where a cell was made empty or NaN (a missing sample the preprocessing then
fills or refuses, docs/foundation.md).

One case cannot be told apart from a complete file: a file cut inside the very last number of its
last row, when that row still has every field and the header's row count agrees. OpenSim reads such
a file (CEINMS writes files without a final line break), and so does gaitflow, but never silently: the
reader logs a warning naming the file and the line. The property checks that warning in that case.
"""

from __future__ import annotations

import logging
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from gaitflow.errors import DataError  # noqa: E402
from gaitflow.io import MarkerTrajectories, read_storage, read_trc, write_storage, write_trc  # noqa: E402

PROPERTY = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
NAME = st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,7}", fullmatch=True)
MUTATIONS = ("none", "truncate", "drop_field", "missing_cell", "bad_cell", "shuffle")


@contextmanager
def _captured_warnings() -> Iterator[list[str]]:
    records: list[str] = []

    class _Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record.getMessage())

    handler = _Keep(level=logging.WARNING)
    logger = logging.getLogger("gaitflow.io")
    logger.addHandler(handler)
    try:
        yield records
    finally:
        logger.removeHandler(handler)


def _data_lines(lines: list[str], first: int) -> list[int]:
    """Indices of the data rows (non-blank lines from ``first`` on)."""
    return [i for i in range(first, len(lines)) if lines[i].strip()]


def _check_error(err: DataError, path: Path) -> None:
    assert str(path) in str(err), f"the error does not name the file: {err}"


def _read_or_check_error(read: Callable[[], Any], path: Path, bad_cell: tuple[int, int] | None
                         ) -> tuple[Any, list[str]]:
    """(what ``read()`` returned, the warnings it logged), or (None, warnings) when it raised a
    DataError, which must name ``path`` and, where given, the ``bad_cell`` (line, column)."""
    with _captured_warnings() as warnings:
        try:
            return read(), warnings
        except DataError as err:
            _check_error(err, path)
            if bad_cell is not None:
                assert (err.line, err.column) == bad_cell, str(err)
            return None, warnings


@dataclass
class _Damage:
    """A damaged file: its text, whether reading it must fail, the (line, column) the error must
    name, and for a missing cell (data row, column, the cell's text, fields in its line)."""

    text: str
    must_fail: bool = False
    bad_cell: tuple[int, int] | None = None
    missing: tuple[int, int, str, int] | None = None


def _damage(text: str, lines: list[str], rows: list[int], mutation: str, data: st.DataObject) -> _Damage | None:
    """The mutations every tab-separated reader meets alike (a cut file, a row short of a field, an
    empty or NaN cell, a cell that is not a number); None for the others (e.g. shuffle)."""
    if mutation == "truncate":
        return _Damage(text[: data.draw(st.integers(1, len(text) - 1), label="cut at")])
    if mutation == "drop_field":
        i = data.draw(st.sampled_from(rows), label="row")
        fields = lines[i].split("\t")
        del fields[data.draw(st.integers(0, len(fields) - 1), label="field")]
        return _Damage("\n".join([*lines[:i], "\t".join(fields), *lines[i + 1:]]) + "\n", must_fail=True)
    if mutation not in ("missing_cell", "bad_cell"):
        return None
    r = data.draw(st.integers(0, len(rows) - 1), label="row")
    fields = lines[rows[r]].split("\t")
    col = data.draw(st.integers(0, len(fields) - 1), label="column")
    if mutation == "missing_cell":
        fields[col] = data.draw(st.sampled_from(["", "nan", "NaN"]), label="cell")
        damage = _Damage("", missing=(r, col, fields[col], len(fields)))
    else:
        fields[col] = data.draw(st.sampled_from(["abc", "1.2.3", "inf", "-Infinity", "0x1F", "--1"]))
        damage = _Damage("", must_fail=True, bad_cell=(rows[r] + 1, col + 1))
    damage.text = "\n".join([*lines[:rows[r]], "\t".join(fields), *lines[rows[r] + 1:]]) + "\n"
    return damage


# ----------------------------------------------------------------------------- TRC
@st.composite
def marker_tables(draw: st.DrawFn) -> MarkerTrajectories:
    names = draw(st.lists(NAME, min_size=1, max_size=4, unique_by=str.lower))
    n = draw(st.integers(2, 20))
    rate = draw(st.sampled_from([50.0, 60.0, 100.0, 120.0, 250.0]))
    t0 = draw(st.sampled_from([0.0, 0.5, 1.25]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    positions = rng.uniform(-2.0, 2.0, size=(n, len(names), 3))
    positions[rng.random((n, len(names))) < 0.1] = np.nan  # occluded markers
    return MarkerTrajectories(time=t0 + np.arange(n) / rate, names=names, positions=positions, rate_hz=rate)


def _same_markers(read: MarkerTrajectories, expected: MarkerTrajectories) -> bool:
    if sorted(read.names) != sorted(expected.names) or read.n_frames != expected.n_frames:
        return False
    if not np.allclose(read.time, expected.time, rtol=0, atol=1e-12):
        return False
    for k, name in enumerate(expected.names):
        got = read.positions[:, read.names.index(name)]
        if not np.allclose(got, expected.positions[:, k], rtol=1e-12, atol=1e-15, equal_nan=True):
            return False
    return True


@PROPERTY
@given(markers=marker_tables(), units=st.sampled_from(["mm", "m"]), mutation=st.sampled_from(MUTATIONS),
       data=st.data())
def test_trc_reader_gives_the_right_table_or_names_the_file(markers: MarkerTrajectories, units: str, mutation: str,
                                                           data: st.DataObject) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "trial.trc"
        write_trc(path, markers, units=units)
        text = path.read_text()
        lines = text.splitlines()
        rows = _data_lines(lines, 5)
        expected = MarkerTrajectories(markers.time, list(markers.names), markers.positions.copy(), markers.rate_hz)
        must_fail = False
        bad_cell: tuple[int, int] | None = None
        damage = _damage(text, lines, rows, mutation, data)
        if damage is not None:
            text, must_fail, bad_cell = damage.text, damage.must_fail, damage.bad_cell
            if damage.missing is not None:
                r, col = damage.missing[:2]
                if col == 1:
                    must_fail = True  # a frame without a time stamp
                elif col >= 2:
                    expected.positions[r, (col - 2) // 3] = np.nan  # the whole marker is missing there
        elif mutation == "shuffle":
            order = data.draw(st.permutations(range(len(markers.names))), label="marker order")
            for i in [3, *rows]:
                fields = lines[i].split("\t")
                triplets = [fields[2 + 3 * k : 5 + 3 * k] for k in range(len(markers.names))]
                lines[i] = "\t".join(fields[:2] + [f for k in order for f in triplets[k]])
            text = "\n".join(lines) + "\n"
        path.write_text(text)

        read, warnings = _read_or_check_error(lambda: read_trc(path), path, bad_cell)
        if read is None:
            return
        assert not must_fail, f"{mutation}: read without an error"
        if not _same_markers(read, expected):
            # only a file cut inside its last number, with every field and NumFrames intact, may read so
            assert mutation == "truncate" and not text.endswith("\n"), mutation
            assert any("ends without a line break" in w and str(path) in w for w in warnings)


# ----------------------------------------------------------------------------- Storage (.sto/.mot)
@st.composite
def storage_tables(draw: st.DrawFn) -> pd.DataFrame:
    names = draw(st.lists(NAME.filter(lambda s: s.lower() != "time"), min_size=1, max_size=5,
                          unique_by=str.lower))
    n = draw(st.integers(1, 20))
    rate = draw(st.sampled_from([60.0, 100.0, 1000.0]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    values = rng.normal(0.0, 10.0 ** rng.integers(-3, 4, size=len(names)), size=(n, len(names)))
    values[rng.random(values.shape) < 0.05] = np.nan  # written as nan: read back as NaN
    table = pd.DataFrame(values, columns=names)
    table.insert(0, "time", draw(st.sampled_from([0.0, 0.83])) + np.arange(n) / rate)
    return table


def _same_table(read: pd.DataFrame, expected: pd.DataFrame, rtol: float = 0.0) -> bool:
    if sorted(read.columns) != sorted(expected.columns) or len(read) != len(expected):
        return False
    return all(np.allclose(read[c].to_numpy(), expected[c].to_numpy(), rtol=rtol, atol=0.0, equal_nan=True)
               for c in expected.columns)


@PROPERTY
@given(table=storage_tables(), mutation=st.sampled_from(MUTATIONS), data=st.data())
def test_storage_reader_gives_the_right_table_or_names_the_file(table: pd.DataFrame, mutation: str,
                                                               data: st.DataObject) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "grf.mot"
        write_storage(path, table, name="grf")
        text = path.read_text()
        lines = text.splitlines()
        first = lines.index("endheader") + 2
        rows = _data_lines(lines, first)
        expected = table.copy()
        must_fail = False
        bad_cell: tuple[int, int] | None = None
        damage = _damage(text, lines, rows, mutation, data)
        if damage is not None:
            text, must_fail, bad_cell = damage.text, damage.must_fail, damage.bad_cell
            if damage.missing is not None:
                r, col, value, n_fields = damage.missing
                # a missing time stamp is an error; so is an empty LAST cell, which reads as a trailing tab
                must_fail = col == 0 or (value == "" and col == n_fields - 1)
                expected.iloc[r, col] = np.nan
        elif mutation == "shuffle":
            order = [0, *data.draw(st.permutations(range(1, table.shape[1])), label="column order")]
            for i in [first - 1, *rows]:
                fields = lines[i].split("\t")
                lines[i] = "\t".join(fields[k] for k in order)
            text = "\n".join(lines) + "\n"
        path.write_text(text)

        read, warnings = _read_or_check_error(lambda: read_storage(path).data, path, bad_cell)
        if read is None:
            return
        assert not must_fail, f"{mutation}: read without an error"
        if not _same_table(read, expected):
            assert mutation == "truncate" and not text.endswith("\n"), mutation
            assert any("ends without a line break" in w and str(path) in w for w in warnings)
        # the strict policy of the trial readers: any missing sample is an error naming line and column
        if read.drop(columns="time").isna().to_numpy().any():
            with pytest.raises(DataError) as info:
                read_storage(path, missing="error")
            assert info.value.line in {k + 1 for k in rows} and info.value.column is not None


# ----------------------------------------------------------------------------- inDegrees
MOTION = {"hip_flexion_r": "rotational", "knee_angle_r": "rotational", "pelvis_tilt": "rotational",
          "pelvis_ty": "translational", "knee_angle_r_beta": "coupled"}


@st.composite
def coordinate_tables(draw: st.DrawFn) -> pd.DataFrame:
    """Gait-like coordinates over more than 0.5 s: the largest angle amplitude 0.2-1.5 rad (11-86 deg)."""
    n = draw(st.integers(60, 150))
    t = np.arange(n) / 100.0
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    largest = draw(st.floats(0.2, 1.5))
    amplitude = {"hip_flexion_r": largest, "knee_angle_r": rng.uniform(0.0, largest),
                 "pelvis_tilt": rng.uniform(0.0, 0.2)}
    table = pd.DataFrame({"time": t})
    for name in draw(st.permutations(list(MOTION))):
        if name in amplitude:
            table[name] = amplitude[name] * np.sin(2 * np.pi * t + rng.uniform(0, 6))
        elif name == "pelvis_ty":
            table[name] = 0.95 + 0.02 * np.sin(4 * np.pi * t)
        else:
            table[name] = 0.3 * np.sin(2 * np.pi * t)  # coupled: OpenSim leaves it in rad
    return table


@PROPERTY
@given(table=coordinate_tables(), written_in_degrees=st.booleans(), flip=st.booleans())
def test_flipped_in_degrees_flag_is_caught(table: pd.DataFrame, written_in_degrees: bool, flip: bool) -> None:
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "ik.mot"
        write_storage(path, table, name="ik", in_degrees=written_in_degrees, motion_types=MOTION)
        if flip:
            yes, no = "inDegrees=yes", "inDegrees=no"
            text = path.read_text()
            path.write_text(text.replace(yes, no) if written_in_degrees else text.replace(no, yes))
        try:
            read = read_storage(path, motion_types=MOTION).data
        except DataError as err:
            _check_error(err, path)
            assert flip and err.key == "inDegrees" and err.line == 5, str(err)
            return
        assert not flip, "a flipped inDegrees flag was not caught"
        assert _same_table(read, table, rtol=1e-12)
