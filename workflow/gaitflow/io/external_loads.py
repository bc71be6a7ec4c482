"""OpenSim ExternalLoads XML and the ground-reaction table it describes.

The side of each force-plate column set is written only in the ExternalLoads file:
each ``ExternalForce`` names the body it is applied to and the column prefixes of its
force (``<force_identifier>x/y/z``), point (``<point_identifier>x/y/z``) and torque
(``<torque_identifier>x/y/z``) in the GRF storage. Both the old format (Version 20302:
values padded with spaces, ``<isDisabled>``) and the 3.x/4.x formats (``appliesForce``,
``<datafile>``, ``<data_source_name>``) are read.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from gaitflow.errors import DataError
from gaitflow.io.files import parse_xml
from gaitflow.io.storage import Storage

__all__ = ["ExternalForceSpec", "ExternalLoads", "ground_reactions", "read_external_loads"]

# Units of the ground_reactions columns, by suffix.
GRF_UNITS = {
    "fx": "N", "fy": "N", "fz": "N",
    "px": "m", "py": "m", "pz": "m",
    "mx": "N m", "my": "N m", "mz": "N m",
}  # fmt: skip


@dataclass
class ExternalForceSpec:
    """One enabled ``ExternalForce`` of an ExternalLoads file (all values stripped).

    Identifiers are column-name prefixes ("" when absent); ``side`` is ``"r"``/``"l"`` from
    the ``_r``/``_l`` suffix of ``applied_to_body`` (``calcn_r`` -> ``"r"``), else None.
    ``data_source_name`` is None when absent or OpenSim's placeholder ``Unassigned``.
    """

    name: str
    applied_to_body: str
    force_expressed_in_body: str
    point_expressed_in_body: str
    force_identifier: str
    point_identifier: str
    torque_identifier: str
    data_source_name: str | None
    side: str | None


@dataclass
class ExternalLoads:
    """Contents of an ExternalLoads file; ``datafile`` as written (relative names kept).

    ``lowpass_cutoff_frequency_for_load_kinematics`` is in Hz, None when absent or
    negative (OpenSim: negative = no filtering).
    """

    name: str
    datafile: str | None
    forces: list[ExternalForceSpec]
    source: Path
    lowpass_cutoff_frequency_for_load_kinematics: float | None = None
    disabled: list[str] = field(default_factory=list)  # names of skipped (disabled) forces


def _text(element: ET.Element | None) -> str:
    return "" if element is None or element.text is None else element.text.strip()


def _side_of(body: str) -> str | None:
    base = body.rstrip("/").rsplit("/", 1)[-1]  # 4.x may give a path (/bodyset/calcn_r)
    if base.endswith("_r"):
        return "r"
    if base.endswith("_l"):
        return "l"
    return None


def _is_ground(frame: str) -> bool:
    return frame.rstrip("/").rsplit("/", 1)[-1] == "ground"


def read_external_loads(path: str | os.PathLike[str]) -> ExternalLoads:
    """Read an OpenSim ExternalLoads XML file (any version); disabled forces are skipped.

    Raises :class:`DataError` for unreadable or malformed XML (with the parser's line and
    column), a missing ``<ExternalLoads>`` element, or an ``ExternalForce`` without
    ``applied_to_body``/``force_identifier``.
    """
    path = Path(path)
    loads = parse_xml(path, "ExternalLoads", "an ExternalLoads file")

    cutoff: float | None = None
    cutoff_text = _text(loads.find("lowpass_cutoff_frequency_for_load_kinematics"))
    if cutoff_text:
        try:
            cutoff = float(cutoff_text)
        except ValueError:
            raise DataError(
                f"expected a number, found {cutoff_text!r}",
                path=path,
                key="lowpass_cutoff_frequency_for_load_kinematics",
            ) from None
        if cutoff < 0:
            cutoff = None

    forces: list[ExternalForceSpec] = []
    disabled: list[str] = []
    for element in loads.findall("objects/ExternalForce"):
        name = (element.get("name") or "").strip()
        # 3.x: <isDisabled>true</isDisabled>; 4.x: <appliesForce>false</appliesForce>
        disabled_flag = _text(element.find("isDisabled")).lower() == "true"
        if disabled_flag or _text(element.find("appliesForce")).lower() == "false":
            disabled.append(name)
            continue
        body = _text(element.find("applied_to_body"))
        force_id = _text(element.find("force_identifier"))
        for key, value in (("applied_to_body", body), ("force_identifier", force_id)):
            if not value:
                raise DataError(f"ExternalForce {name!r} has no <{key}>", path=path, key=f"{name}/{key}")
        source = _text(element.find("data_source_name"))
        forces.append(
            ExternalForceSpec(
                name=name,
                applied_to_body=body,
                # OpenSim's defaults for these two are ground.
                force_expressed_in_body=_text(element.find("force_expressed_in_body")) or "ground",
                point_expressed_in_body=_text(element.find("point_expressed_in_body")) or "ground",
                force_identifier=force_id,
                point_identifier=_text(element.find("point_identifier")),
                torque_identifier=_text(element.find("torque_identifier")),
                data_source_name=None if source in ("", "Unassigned") else source,
                side=_side_of(body),
            )
        )
    return ExternalLoads(
        name=(loads.get("name") or "").strip(),
        datafile=_text(loads.find("datafile")) or None,
        forces=forces,
        source=path,
        lowpass_cutoff_frequency_for_load_kinematics=cutoff,
        disabled=disabled,
    )


def ground_reactions(loads: ExternalLoads, grf: Storage) -> pd.DataFrame:
    """Wide ground-reaction table of the forces in ``loads`` from the columns of ``grf``.

    Columns: ``time`` (s), then per force ``grf_<side>.fx/.fy/.fz`` (N, ground frame,
    acting on the body), ``.px/.py/.pz`` (point of application, m, ground frame) and
    ``.mx/.my/.mz`` (torque, N m, ground frame; zeros if the force has no
    ``torque_identifier``); ``grf_<name>`` replaces ``grf_<side>`` for a force on a body
    without ``_r``/``_l`` suffix. Values are copied as they are: the COP of an unloaded
    plate is often garbage (e.g. 331.7 m in grf_walk.mot), mask it by vertical force
    downstream. ``df.attrs["applied_to_body"]`` maps each prefix to its body and
    ``df.attrs["units"]`` gives every column's unit.

    Raises :class:`DataError` naming the XML and the GRF file for a column the XML names
    that the storage lacks, for forces or points not expressed in ground (not supported
    yet), for a force without ``point_identifier`` and for two forces mapping to the same
    prefix.
    """
    data = grf.data
    available = set(data.columns)
    prefixes: dict[str, str] = {}
    missing: list[str] = []
    plan: list[tuple[str, ExternalForceSpec]] = []
    for spec in loads.forces:
        for key in ("force_expressed_in_body", "point_expressed_in_body"):
            frame = getattr(spec, key)
            if not _is_ground(frame):
                raise DataError(
                    f"ExternalForce {spec.name!r} is expressed in {frame!r}; only forces and points "
                    f"expressed in ground are supported yet (GRF file {grf.source})",
                    path=loads.source,
                    key=f"{spec.name}/{key}",
                )
        if not spec.point_identifier:
            raise DataError(
                f"ExternalForce {spec.name!r} has no <point_identifier>: a ground reaction needs its "
                "point of application",
                path=loads.source,
                key=f"{spec.name}/point_identifier",
            )
        prefix = f"grf_{spec.side}" if spec.side else f"grf_{spec.name}"
        if prefix in prefixes:
            raise DataError(
                f"ExternalForces {prefixes[prefix]!r} and {spec.name!r} both map to {prefix!r} "
                f"(applied to {spec.applied_to_body!r}); one force per foot is expected",
                path=loads.source,
                key=f"{spec.name}/applied_to_body",
            )
        prefixes[prefix] = spec.name
        identifiers = [spec.force_identifier, spec.point_identifier]
        if spec.torque_identifier:
            identifiers.append(spec.torque_identifier)
        missing += [f"{i}{a}" for i in identifiers for a in "xyz" if f"{i}{a}" not in available]
        plan.append((prefix, spec))
    if missing:
        shown = ", ".join(list(grf.original_columns)[:24])
        more = "" if len(grf.original_columns) <= 24 else f", ... ({len(grf.original_columns)} in all)"
        raise DataError(
            f"column(s) {', '.join(repr(m) for m in missing)} named by {loads.source} are missing "
            f"from GRF file {grf.source}; its columns are: {shown}{more}",
            path=loads.source,
            key=missing[0],
        )

    n = len(data)
    columns: dict[str, np.ndarray] = {"time": data["time"].to_numpy(dtype=np.float64)}
    bodies: dict[str, str] = {}
    for prefix, spec in plan:
        for axis in "xyz":
            columns[f"{prefix}.f{axis}"] = data[f"{spec.force_identifier}{axis}"].to_numpy(dtype=np.float64)
        for axis in "xyz":
            columns[f"{prefix}.p{axis}"] = data[f"{spec.point_identifier}{axis}"].to_numpy(dtype=np.float64)
        for axis in "xyz":
            columns[f"{prefix}.m{axis}"] = (
                data[f"{spec.torque_identifier}{axis}"].to_numpy(dtype=np.float64)
                if spec.torque_identifier
                else np.zeros(n)
            )
        bodies[prefix] = spec.applied_to_body
    table = pd.DataFrame(columns)
    table.attrs["applied_to_body"] = bodies
    table.attrs["units"] = {c: ("s" if c == "time" else GRF_UNITS[c.rsplit(".", 1)[1]]) for c in table.columns}
    return table
