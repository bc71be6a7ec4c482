"""Config and subject sheet validation: defaults, and errors that name key/row/rule."""

from __future__ import annotations

from pathlib import Path

import pytest

from gaitflow.config import load_yaml, read_subject_sheet, validate_config
from gaitflow.errors import DataError

ROOT = Path(__file__).resolve().parents[2]
CONFIG_SCHEMA = ROOT / "workflow/schemas/config.schema.yaml"
SHEET_SCHEMA = ROOT / "workflow/schemas/subjects.schema.yaml"


def test_shipped_config_validates_and_defaults_fill_in() -> None:
    config = validate_config(load_yaml(ROOT / "config/config.yaml"), CONFIG_SCHEMA)
    assert config["preprocess"]["markers"]["lowpass_hz"] == 6.0
    assert config["preprocess"]["grf"]["contact_threshold_n"] == 20.0
    # not written in config.yaml, so it comes from the schema default
    assert config["preprocess"]["c3d"]["foot_markers"]["r"][0] == "R.Heel"


def test_empty_config_gets_every_default() -> None:
    config = validate_config({}, CONFIG_SCHEMA)
    assert config["subjects"] == "config/subjects.tsv"
    assert config["preprocess"]["rate_hz"] == 100.0
    assert config["preprocess"]["events"]["threshold_n"] == 20.0
    assert config["studies"]["force_sharing"]["enabled"] is True


def test_full_preset_validates() -> None:
    validate_config(load_yaml(ROOT / "config/full.yaml"), CONFIG_SCHEMA)


@pytest.mark.parametrize(
    ("config", "key", "rule"),
    [
        ({"preprocess": {"markers": {"lowpass_hz": -6}}}, "preprocess.markers.lowpass_hz", "exclusiveMinimum"),
        ({"preprocess": {"cycles": {"side": "x"}}}, "preprocess.cycles.side", "enum"),
        ({"preprocess": {"rate_hz": "fast"}}, "preprocess.rate_hz", "type"),
        ({"preprocess": {"markers": {"cutoff": 6}}}, "preprocess.markers.cutoff", "additionalProperties"),
    ],
)
def test_bad_config_names_key_and_rule(config: dict, key: str, rule: str) -> None:
    with pytest.raises(DataError) as info:
        validate_config(config, CONFIG_SCHEMA, source="config/config.yaml")
    message = str(info.value)
    assert key in message
    assert repr(rule) in message
    assert "config/config.yaml" in message


def test_renamed_key_names_its_new_name() -> None:
    with pytest.raises(DataError) as info:  # a config from before the engine_reference study
        validate_config({"collocation": {"track_2d": {"n_intervals": 10}}}, CONFIG_SCHEMA)
    message = str(info.value)
    assert "'collocation'" in message and "'additionalProperties'" in message
    assert "renamed to 'engine_reference'" in message
    config = validate_config({"engine_reference": {"track_2d": {"n_intervals": 10}}}, CONFIG_SCHEMA)
    assert config["engine_reference"]["track_2d"]["n_intervals"] == 10
    assert config["engine_reference"]["track_3d"]["n_intervals"] == 50  # the default (the full preset)
    assert config["engine_reference"]["track_3d"]["window"] == "right_cycle"


def test_shipped_sheet_validates() -> None:
    sheet = read_subject_sheet(ROOT / "config/subjects.tsv", SHEET_SCHEMA, base_dir=ROOT)
    assert sheet.subjects("adaptive_ioc")[:2] == ["subject01", "p01"]
    assert len(sheet.subjects("adaptive_ioc")) == 11
    assert sheet.subjects("adaptive_ioc", with_trial=True) == ["subject01"]
    p09 = sheet.row("adaptive_ioc", "p09")
    assert p09["body_mass_kg"] == 94.3 and p09["leg_length_m"] == 1.02 and p09["synthetic"] is True
    assert sheet.row("force_sharing", "ceinms_s06")["end_s"] == 20.0


def _write_sheet(tmp_path: Path, rows: list[str]) -> Path:
    header = "subject\tstudy\tbody_mass_kg\theight_m\tmodel_file\tnotes"
    path = tmp_path / "subjects.tsv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


MODEL = "data/opensim_moco_2d_walking/2D_gait.osim"


def test_negative_mass_names_row_column_and_rule(tmp_path: Path) -> None:
    path = _write_sheet(
        tmp_path,
        [f"p01\tadaptive_ioc\t64.9\t1.71\t{MODEL}\tok", f"p02\tadaptive_ioc\t-57.7\t1.58\t{MODEL}\tbad"],
    )
    with pytest.raises(DataError) as info:
        read_subject_sheet(path, SHEET_SCHEMA, base_dir=ROOT)
    message = str(info.value)
    assert f"{path}:3" in message  # line 3 of the file = second subject
    assert "'p02'" in message and "body_mass_kg" in message and "'exclusiveMinimum'" in message
    assert info.value.line == 3 and info.value.column == "body_mass_kg"


def test_non_numeric_cell_names_row(tmp_path: Path) -> None:
    path = _write_sheet(tmp_path, [f"p01\tadaptive_ioc\tsixty\t1.71\t{MODEL}\t"])
    with pytest.raises(DataError, match=r"subjects\.tsv:2.*body_mass_kg.*'type'"):
        read_subject_sheet(path, SHEET_SCHEMA, base_dir=ROOT)


def test_missing_file_and_duplicate_subject(tmp_path: Path) -> None:
    path = _write_sheet(tmp_path, ["p01\tadaptive_ioc\t64.9\t1.71\tdata/none.osim\t"])
    with pytest.raises(DataError, match=r"subjects\.tsv:2.*model_file.*does not exist"):
        read_subject_sheet(path, SHEET_SCHEMA, base_dir=ROOT)
    path = _write_sheet(
        tmp_path, [f"p01\tadaptive_ioc\t64.9\t1.71\t{MODEL}\t", f"p01\tadaptive_ioc\t64.9\t1.71\t{MODEL}\t"]
    )
    with pytest.raises(DataError, match=r"subjects\.tsv:3.*twice.*first on line 2"):
        read_subject_sheet(path, SHEET_SCHEMA, base_dir=ROOT)


def test_unknown_column_and_missing_required(tmp_path: Path) -> None:
    path = tmp_path / "subjects.tsv"
    path.write_text(f"subject\tstudy\tweight\tmodel_file\np01\tadaptive_ioc\t64\t{MODEL}\n")
    with pytest.raises(DataError, match=r"subjects\.tsv:1.*unknown column.*weight"):
        read_subject_sheet(path, SHEET_SCHEMA, base_dir=ROOT)
    path.write_text(f"subject\tstudy\tmodel_file\np01\tadaptive_ioc\t{MODEL}\n")
    with pytest.raises(DataError, match=r"subjects\.tsv:2.*body_mass_kg.*'required'"):
        read_subject_sheet(path, SHEET_SCHEMA, base_dir=ROOT)


def test_unknown_subject_lookup_names_sheet() -> None:
    sheet = read_subject_sheet(ROOT / "config/subjects.tsv", SHEET_SCHEMA, base_dir=ROOT)
    with pytest.raises(DataError, match=r"subjects\.tsv.*unknown subject 'nobody'.*p01"):
        sheet.row("adaptive_ioc", "nobody")
