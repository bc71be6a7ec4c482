"""Every shipped data file parses with gaitflow's readers; spot values from data/SOURCES.md."""

from __future__ import annotations

import hashlib
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from gaitflow.errors import DataError
from gaitflow.io import read_mat_table, read_storage, read_trc
from gaitflow.io.files import parse_xml
from gaitflow.model.coordinates import read_coordinate_motion_types

DATA = Path(__file__).resolve().parents[2] / "data"
FILES = sorted(p for p in DATA.rglob("*") if p.is_file())


def test_every_file_has_a_reader_or_is_documentation() -> None:
    readers = {".sto", ".mot", ".trc", ".osim", ".xml", ".mat"}
    docs = {".md", ".txt"}
    unknown = [p.relative_to(DATA) for p in FILES if p.suffix not in readers | docs]
    assert unknown == []


@pytest.mark.parametrize("path", [p for p in FILES if p.suffix in {".sto", ".mot"}], ids=lambda p: p.name)
def test_storage_files_parse(path: Path) -> None:
    storage = read_storage(path)
    assert len(storage.data) > 0 and storage.data.columns[0] == "time"
    assert np.isfinite(storage.data["time"]).all()


@pytest.mark.parametrize("path", [p for p in FILES if p.suffix == ".trc"], ids=lambda p: p.name)
def test_trc_files_parse(path: Path) -> None:
    markers = read_trc(path)
    assert markers.positions.shape == (markers.time.size, len(markers.names), 3)


@pytest.mark.parametrize("path", [p for p in FILES if p.suffix == ".osim"], ids=lambda p: p.name)
def test_models_parse(path: Path) -> None:
    types = read_coordinate_motion_types(path)
    assert "pelvis_tx" in types and types["pelvis_tx"] == "translational"


@pytest.mark.parametrize("path", [p for p in FILES if p.suffix == ".xml"], ids=lambda p: p.name)
def test_xml_files_are_well_formed(path: Path) -> None:
    root = ET.parse(path).getroot()
    assert root.tag in {"OpenSimDocument", "subject", "ExternalLoads"} or root.tag.endswith("subject"), root.tag


def test_mat_tables_spot_values() -> None:
    base = DATA / "falisse2019_3dpredictsim"
    ik = read_mat_table(base / "IK_gait_1.mat")
    assert ik.shape == (146, 38) and ik.columns[0] == "time"
    assert ik["time"].iloc[0] == pytest.approx(3.05) and ik["time"].iloc[-1] == pytest.approx(4.5)
    grf = read_mat_table(base / "GRF_gait_1.mat")
    assert grf.shape == (6420, 19) and "1_ground_force_vy" in grf.columns
    assert read_mat_table(base / "IK_average_walking_HGC.mat").shape == (50, 30)
    with pytest.raises(DataError, match="MTparameters_subject1.mat.*not a \\{data, colheaders\\} struct"):
        read_mat_table(base / "MTparameters_subject1.mat")


def test_sha256_prefixes_match_sources() -> None:
    """data/SOURCES.md states a sha256 prefix per copied file: the shipped bytes are those."""
    text = (DATA / "SOURCES.md").read_text()
    section = None
    checked = 0
    for line in text.splitlines():
        if line.startswith("### "):
            section = line[4:].strip().rstrip("/").split(" ")[0]
        m = re.match(r"\| `([^`]+)` \|.*sha256 `([0-9a-f]{16})`", line)
        if m and section:
            path = DATA / section / m.group(1)
            digest = hashlib.sha256(path.read_bytes()).hexdigest()
            assert digest.startswith(m.group(2)), path
            checked += 1
    assert checked >= 40


def test_parse_xml_names_missing_element(tmp_path: Path) -> None:
    path = tmp_path / "x.xml"
    path.write_text("<OpenSimDocument><Other/></OpenSimDocument>")
    with pytest.raises(DataError, match="x.xml: no <Model> element"):
        parse_xml(path, "Model", "an OpenSim model file")
    path.write_text("<OpenSimDocument>\n<Model>\n</OpenSimDocument>")
    with pytest.raises(DataError, match=r"x.xml:3:\d+: malformed XML"):
        parse_xml(path, "Model", "an OpenSim model file")
