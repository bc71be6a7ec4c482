"""gaitflow.io.parquet: units and metadata in the schema, atomic writes, errors."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import gaitflow
from gaitflow.errors import DataError
from gaitflow.io import parquet as gparquet
from gaitflow.io.parquet import GAITFLOW_METADATA_KEY, read_metadata, read_parquet, write_parquet

UNITS = {"time": "s", "knee_angle_r": "rad", "grf_r.fy": "N", "soleus_r.activation": "1"}


def _table(n: int = 5) -> pd.DataFrame:
    t = np.arange(n) / 100.0
    return pd.DataFrame(
        {"time": t, "knee_angle_r": np.sin(t), "grf_r.fy": 700.0 + t, "soleus_r.activation": np.linspace(0, 1, n)}
    )


def test_round_trip_with_metadata(tmp_path: Path) -> None:
    df = _table()
    meta = {
        "sources": [Path("data/opensim_rajagopal_walk/markers_walk.trc")],
        "config": {"cutoff_hz": 6.0, "subjects": ["s01"]},
        "solver": {"status": "Solve_Succeeded", "iterations": np.int64(42), "wall_time_s": 1.5},
    }
    out = tmp_path / "results" / "ik" / "study" / "s01" / "ik.parquet"  # parents created
    write_parquet(out, df, units={**UNITS, "unused": "m"}, metadata=meta)
    back, record = read_parquet(out)
    pd.testing.assert_frame_equal(back, df)
    assert record["units"] == UNITS  # only the columns present
    assert record["gaitflow_version"] == gaitflow.__version__
    assert record["sources"] == ["data/opensim_rajagopal_walk/markers_walk.trc"]
    assert record["solver"] == {"status": "Solve_Succeeded", "iterations": 42, "wall_time_s": 1.5}
    assert record["config"] == meta["config"]
    assert read_metadata(out) == record
    assert os.listdir(out.parent) == ["ik.parquet"]


def test_schema_carries_units(tmp_path: Path) -> None:
    out = tmp_path / "t.parquet"
    write_parquet(out, _table(), units=UNITS)
    schema = pq.read_schema(out)
    assert json.loads(schema.metadata[GAITFLOW_METADATA_KEY.encode()])["units"]["grf_r.fy"] == "N"
    for name, unit in UNITS.items():
        assert schema.field(name).metadata == {b"unit": unit.encode()}


def test_index_not_stored(tmp_path: Path) -> None:
    out = tmp_path / "i.parquet"
    write_parquet(out, _table().set_index(pd.Index(range(10, 15))), units=UNITS)
    back, _ = read_parquet(out)
    assert list(back.index) == list(range(5)) and list(back.columns) == list(UNITS)


def test_missing_units_listed(tmp_path: Path) -> None:
    out = tmp_path / "m.parquet"
    with pytest.raises(ValueError, match=r"knee_angle_r.*grf_r\.fy|grf_r\.fy.*knee_angle_r"):
        write_parquet(out, _table(), units={"time": "s", "soleus_r.activation": "1"})
    assert not out.exists() and os.listdir(tmp_path) == []


@pytest.mark.parametrize("meta", [{"units": {}}, {"gaitflow_version": "x"}, {"bad": object()}])
def test_bad_metadata_rejected(tmp_path: Path, meta: dict) -> None:
    with pytest.raises(ValueError):
        write_parquet(tmp_path / "b.parquet", _table(), units=UNITS, metadata=meta)
    assert os.listdir(tmp_path) == []


def test_failure_mid_write_leaves_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out.parquet"
    write_parquet(out, _table(), units=UNITS)
    before = out.read_bytes()

    def crash(table: object, where: object, **kwargs: object) -> None:
        Path(str(where)).write_bytes(b"PAR1 half written")
        raise OSError("disk full")

    monkeypatch.setattr(gparquet.pq, "write_table", crash)
    with pytest.raises(OSError, match="disk full"):
        write_parquet(out, _table(7), units=UNITS)
    assert out.read_bytes() == before  # previous output intact
    assert os.listdir(tmp_path) == ["out.parquet"]  # no temporary file left
    new = tmp_path / "new.parquet"
    with pytest.raises(OSError):
        write_parquet(new, _table(), units=UNITS)
    assert not new.exists()


def test_read_errors(tmp_path: Path) -> None:
    plain = tmp_path / "plain.parquet"
    _table().to_parquet(plain)
    with pytest.raises(DataError, match="plain.parquet.*gaitflow"):
        read_parquet(plain)
    with pytest.raises(DataError, match="plain.parquet"):
        read_metadata(plain)
    corrupt = tmp_path / "corrupt.parquet"
    corrupt.write_bytes(b"not parquet")
    with pytest.raises(DataError, match="corrupt.parquet"):
        read_parquet(corrupt)
    with pytest.raises(DataError, match="absent.parquet"):
        read_metadata(tmp_path / "absent.parquet")
