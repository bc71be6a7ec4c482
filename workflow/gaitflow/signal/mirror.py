"""Left-right mirroring of wide tables named by the gaitflow (OpenSim) conventions.

Mirroring reflects the data in the sagittal plane: the right side's variables become the left's
and vice versa, and every lateral component changes sign. Used to build symmetric data (a
half gait cycle plus its mirror) and to compare the two sides.

Names are recognised by side *tokens* of the base name (the part before the first ``.``), split at
``_``: a token ``r``/``l`` or ``R``/``L`` is swapped. That covers

- OpenSim suffixes: ``hip_flexion_r``, ``soleus_r.activation``, ``grf_r.fy``, ``calcn_r``,
  and inner tokens such as ``knee_angle_r_beta``;
- marker prefixes: ``R.ASIS.x`` (base ``R``), ``R_heel``, ``r_heel``.

Only these canonical names are understood. Lab names without a separator (Plug-in Gait
``RASI``, ``LHEE``) and raw OpenSim file headers (``ground_force_vx``, ``1_ground_force_vx``) are
not: convert names at the readers.

Lateral components (OpenSim frame: x forward, y up, z to the right) change sign:

- point and vector coordinates along the lateral axis: ``.z`` (markers, points), ``.fz``
  (forces), ``.pz`` (centres of pressure);
- moments about the two other axes, ``.mx`` and ``.my`` (a moment is an axial vector: under a
  reflection its components in the mirror plane change sign, the normal one does not);
- every quantity of the out-of-plane coordinates without side, :data:`LATERAL_COORDINATES`
  (value, ``.speed``, ``.acceleration``, ``_moment``/``_force`` of inverse dynamics, ...).

Coordinates with a side (hip adduction, hip rotation, ...) keep their sign: OpenSim models define
the left joint axes mirrored, so the same value means the same motion on either side.
"""

from __future__ import annotations

import pandas as pd

from gaitflow.errors import DataError

__all__ = ["mirror_name", "mirror_left_right", "LATERAL_COORDINATES"]

#: Coordinates of the pelvis and trunk (OpenSim gait models: gait2392, Rajagopal 2016) that move
#: out of the sagittal plane and have no left/right partner: mirroring negates them.
LATERAL_COORDINATES: frozenset[str] = frozenset(
    {"pelvis_list", "pelvis_rotation", "pelvis_tz", "lumbar_bending", "lumbar_rotation"}
)

#: Suffixes of inverse-dynamics generalised forces in OpenSim output (``pelvis_list_moment``).
_GENERALISED_FORCE_SUFFIXES = ("_moment", "_force")

_SWAP = {"r": "l", "l": "r", "R": "L", "L": "R"}
_AXES = ("x", "y", "z")


def mirror_name(name: str) -> str:
    """Name of the left-right partner of a variable; ``name`` itself if it has no side.

    >>> mirror_name("hip_flexion_r"), mirror_name("R.ASIS.x"), mirror_name("grf_l.fy")
    ('hip_flexion_l', 'L.ASIS.x', 'grf_r.fy')
    """
    base, dot, rest = str(name).partition(".")
    tokens = [_SWAP.get(tok, tok) for tok in base.split("_")]
    return "_".join(tokens) + dot + rest


def _negated_attributes(lateral_axis: str) -> frozenset[str]:
    others = [a for a in _AXES if a != lateral_axis]
    return frozenset({lateral_axis, f"f{lateral_axis}", f"p{lateral_axis}", *(f"m{a}" for a in others)})


def _is_lateral_coordinate(base: str) -> bool:
    if base in LATERAL_COORDINATES:
        return True
    return any(base.endswith(s) and base[: -len(s)] in LATERAL_COORDINATES for s in _GENERALISED_FORCE_SUFFIXES)


def _negates(name: str, attributes: frozenset[str]) -> bool:
    base, _, rest = str(name).partition(".")
    if _is_lateral_coordinate(base):
        return True
    # The component is the last dotted part: R.ASIS.z -> z, grf_r.fz -> fz.
    return bool(rest) and rest.rpartition(".")[2] in attributes


def mirror_left_right(df: pd.DataFrame, lateral_axis: str = "z") -> pd.DataFrame:
    """Mirror a wide table left-right (see the module docstring for the rules).

    Args:
        df: wide table with canonical gaitflow names; columns without side (``time``,
            ``pelvis_tilt``, ``S2.x``) stay in place, negated if lateral.
        lateral_axis: axis of the lab/ground frame normal to the sagittal plane (``"z"`` in
            OpenSim).

    Returns:
        A new table with the same columns in the same order: column ``c`` holds the (possibly
        negated) values of column ``mirror_name(c)`` of ``df``.

    Raises:
        DataError: a side-specific column whose partner is not in the table, a duplicated
            column name, or a non-numeric column that would have to be negated.
    """
    if lateral_axis not in _AXES:
        raise DataError(f"lateral_axis must be one of {_AXES}, got {lateral_axis!r}", key="lateral_axis")
    names = [str(c) for c in df.columns]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise DataError(f"duplicated column names {dup}", key=dup[0])
    present = set(names)
    unpaired = [n for n in names if mirror_name(n) not in present]
    if unpaired:
        listed = ", ".join(f"{n} (needs {mirror_name(n)})" for n in unpaired[:10])
        more = f" and {len(unpaired) - 10} more" if len(unpaired) > 10 else ""
        raise DataError(
            f"cannot mirror left-right: {len(unpaired)} column(s) have no partner of the other side: {listed}{more}",
            key=unpaired[0],
        )
    attributes = _negated_attributes(lateral_axis)
    by_name = dict(zip(names, df.columns, strict=True))
    data = {}
    for col, name in zip(df.columns, names, strict=True):
        source = df[by_name[mirror_name(name)]]
        if _negates(name, attributes):
            if not pd.api.types.is_numeric_dtype(source) or pd.api.types.is_bool_dtype(source):
                raise DataError(
                    f"column {name!r} is lateral and must be negated, but is not numeric ({source.dtype})", key=name
                )
            source = -source
        data[col] = source.rename(col)
    # Built from Series: keeps each column's dtype and the index.
    out = pd.DataFrame(data, columns=df.columns)
    out.attrs = dict(df.attrs)
    return out
