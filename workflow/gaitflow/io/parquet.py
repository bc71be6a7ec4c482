"""Parquet cache files with gaitflow metadata (units, sources, config, solver report).

Every stage output is a wide table (docs/architecture.md). The Arrow schema carries, under the key
``b"gaitflow"``, a JSON object ``{"units": {column: unit}, "gaitflow_version": ...,
**metadata}``, and each field carries ``{"unit": ...}`` so tools that only look at
field metadata still see the unit. Units are SI strings: ``"s"``, ``"m"``, ``"rad"``,
``"N"``, ``"N m"``, ``"m/s"``, ``"rad/s"``, ``"1"`` for dimensionless.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

import gaitflow
from gaitflow.errors import DataError
from gaitflow.io.storage import atomic_path

__all__ = ["GAITFLOW_METADATA_KEY", "read_metadata", "read_parquet", "write_parquet"]

GAITFLOW_METADATA_KEY = "gaitflow"
_KEY = GAITFLOW_METADATA_KEY.encode()
_RESERVED = ("units", "gaitflow_version")


def _json_default(value: Any) -> Any:
    """JSON for the non-JSON types metadata commonly holds (paths, numpy values, sets)."""
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f"metadata value of type {type(value).__name__} is not JSON serialisable: {value!r}")


def write_parquet(
    path: str | os.PathLike[str],
    df: pd.DataFrame,
    *,
    units: Mapping[str, str],
    metadata: Mapping[str, Any] | None = None,
) -> None:
    """Write ``df`` (its index is not stored) to ``path`` atomically with gaitflow metadata.

    ``units`` must give a unit string for every column (extra entries are ignored);
    ``metadata`` (e.g. ``sources``, ``config``, ``solver``) must be JSON serialisable and may
    not use the reserved keys ``units`` / ``gaitflow_version``. Parent directories are
    created; on any error no file (and no temporary file) is left at ``path``.
    """
    columns = list(df.columns)
    bad = [c for c in columns if not isinstance(c, str)]
    if bad:
        raise ValueError(f"write_parquet: column names must be strings, got {bad!r}")
    if len(set(columns)) != len(columns):
        dupes = sorted({c for c in columns if columns.count(c) > 1})
        raise ValueError(f"write_parquet: duplicate column names {dupes}")
    missing = [c for c in columns if c not in units]
    if missing:
        raise ValueError(f"write_parquet: no unit given for column(s) {missing}")
    not_str = {c: units[c] for c in columns if not isinstance(units[c], str) or not units[c]}
    if not_str:
        raise ValueError(f"write_parquet: units must be non-empty strings, got {not_str}")
    extra = dict(metadata or {})
    clash = [k for k in _RESERVED if k in extra]
    if clash:
        raise ValueError(f"write_parquet: metadata may not use the reserved key(s) {clash}")
    record = {"units": {c: units[c] for c in columns}, "gaitflow_version": gaitflow.__version__, **extra}
    try:
        blob = json.dumps(record, default=_json_default, sort_keys=False).encode()
    except TypeError as exc:
        raise ValueError(f"write_parquet: {exc}") from exc

    table = pa.Table.from_pandas(df, preserve_index=False)
    fields = [f.with_metadata({b"unit": units[f.name].encode()}) for f in table.schema]
    schema_meta = dict(table.schema.metadata or {})
    schema_meta[_KEY] = blob
    table = pa.Table.from_arrays(table.columns, schema=pa.schema(fields, metadata=schema_meta))
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def _metadata_from_schema(schema: pa.Schema, path: Path) -> dict[str, Any]:
    meta = schema.metadata or {}
    if _KEY not in meta:
        raise DataError(f"no {GAITFLOW_METADATA_KEY!r} schema metadata: not written by gaitflow", path=path)
    try:
        record = json.loads(meta[_KEY])
    except ValueError as exc:
        raise DataError(f"corrupt {GAITFLOW_METADATA_KEY!r} metadata: {exc}", path=path) from exc
    if not isinstance(record, dict) or not isinstance(record.get("units"), dict):
        raise DataError(f"{GAITFLOW_METADATA_KEY!r} metadata has no 'units' mapping", path=path)
    return record


def read_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The gaitflow metadata of a Parquet file (``units``, ``gaitflow_version``, ...), no data read."""
    path = Path(path)
    try:
        schema = pq.read_schema(path)
    except (OSError, pa.ArrowException) as exc:
        raise DataError(f"cannot read Parquet schema: {exc}", path=path) from exc
    return _metadata_from_schema(schema, path)


def read_parquet(path: str | os.PathLike[str]) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Read a gaitflow Parquet file: ``(table, metadata)`` with ``metadata["units"]``."""
    path = Path(path)
    try:
        table = pq.read_table(path)
    except (OSError, pa.ArrowException) as exc:
        raise DataError(f"cannot read Parquet file: {exc}", path=path) from exc
    record = _metadata_from_schema(table.schema, path)
    missing = [c for c in table.column_names if c not in record["units"]]
    if missing:
        raise DataError(f"no unit recorded for column(s) {missing}", path=path)
    return table.to_pandas(), record
