"""MATLAB v5 tables as shipped by 3dpredictsim: structs ``{data, colheaders, textdata}``."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import scipy.io

from gaitflow.errors import DataError

__all__ = ["read_mat_table"]


def read_mat_table(path: str | Path, variable: str | None = None) -> pd.DataFrame:
    """Read a ``{data, colheaders}`` struct of a .mat file as a DataFrame (values as stored).

    ``variable`` names the struct (default: the only variable in the file). Units are those of
    the source (3dpredictsim IK tables are in degrees; convert with the model's coordinate types).
    """
    path = Path(path)
    try:
        content = scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)
    except (OSError, ValueError, NotImplementedError) as exc:
        raise DataError(f"cannot read MATLAB file: {exc}", path=path) from exc
    names = [k for k in content if not k.startswith("__")]
    if variable is None:
        if len(names) != 1:
            raise DataError(f"file holds variables {names}; name one", path=path, key="variable")
        variable = names[0]
    if variable not in content:
        raise DataError(f"no variable {variable!r} (file holds {names})", path=path, key=variable)
    struct = content[variable]
    fields = getattr(struct, "_fieldnames", None) or []
    if "data" not in fields or "colheaders" not in fields:
        raise DataError(f"variable {variable!r} is not a {{data, colheaders}} struct (fields {fields})", path=path,
                        key=variable)
    data = np.atleast_2d(np.asarray(struct.data, dtype=float))
    headers = [str(h).strip() for h in np.atleast_1d(struct.colheaders)]
    if data.shape[1] != len(headers):
        raise DataError(f"{data.shape[1]} data columns but {len(headers)} column headers", path=path, key=variable)
    if len(set(headers)) != len(headers):
        dupes = sorted({h for h in headers if headers.count(h) > 1})
        raise DataError(f"duplicate column headers {dupes}", path=path, key=variable)
    return pd.DataFrame(data, columns=headers)
