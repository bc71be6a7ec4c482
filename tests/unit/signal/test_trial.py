"""gaitflow.signal.trial on the shipped trials, against values read independently from the files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gaitflow.config import load_yaml, read_subject_sheet, validate_config
from gaitflow.errors import DataError
from gaitflow.io import read_parquet
from gaitflow.signal.trial import preprocess_trial, write_preprocessed

ROOT = Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def settings() -> dict:
    config = validate_config(load_yaml(ROOT / "config/config.yaml"), ROOT / "workflow/schemas/config.schema.yaml")
    return config["preprocess"]


@pytest.fixture(scope="module")
def sheet():
    return read_subject_sheet(ROOT / "config/subjects.tsv", ROOT / "workflow/schemas/subjects.schema.yaml",
                              base_dir=ROOT)


def _raw_table(path: Path) -> pd.DataFrame:
    """Independent minimal reader: the rows after 'endheader' (format of the shipped files)."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == "endheader") + 1
    labels = lines[start].split("\t")
    rows = [[float(v) for v in line.split()] for line in lines[start + 1 :] if line.strip()]
    return pd.DataFrame(rows, columns=[lab.strip() for lab in labels if lab.strip()])


def test_ceinms_treadmill_trial(settings: dict, sheet) -> None:
    row = sheet.row("force_sharing", "ceinms_s06")
    result = preprocess_trial(row, settings, base_dir=ROOT)
    trial = result.trial
    # window 0-20 s at 100 Hz
    assert trial["time"].iloc[0] == pytest.approx(0.0) and trial["time"].iloc[-1] == pytest.approx(20.0)
    assert len(trial) == 2001
    # coordinates: ik.sto is in degrees; hip_flexion_r at t=0 is 27.89344318 deg (file value), no filter
    assert trial["hip_flexion_r"].iloc[0] == pytest.approx(np.deg2rad(27.89344318), abs=1e-9)
    assert trial["pelvis_ty"].iloc[0] == pytest.approx(0.91570341, abs=1e-9)  # metres, not converted
    assert result.units["hip_flexion_r"] == "rad" and result.units["pelvis_tx"] == "m"
    # GRF: XLD.mot l_ground_* is the left foot (XML authored for it); compare filtered vs raw mean
    raw = _raw_table(ROOT / "data/ceinms_rt_subject06_walk45/walk45/XLD.mot")
    raw = raw[raw["time"] <= 20.0 + 1e-9]
    assert trial["grf_l.fy"].mean() == pytest.approx(raw["l_ground_force_vy"].mean(), rel=0.02)
    assert trial["grf_r.fy"].mean() == pytest.approx(raw["ground_force_vy"].mean(), rel=0.02)
    # Data quirk: the mean total vertical force is ~569 N (58 kg), not the model's 75.165 kg;
    # the raw file says the same, so only check that preprocessing preserves it.
    total = (trial["grf_l.fy"] + trial["grf_r.fy"]).mean()
    assert total == pytest.approx((raw["l_ground_force_vy"] + raw["ground_force_vy"]).mean(), rel=0.01)
    # EMG envelopes carried with the emg. prefix, dimensionless
    assert result.units["emg.soleus_r"] == "1"
    # events: treadmill at 4.5 km/h -> stride ~1.0-1.3 s, stance ~60 %
    events = result.events
    hs = events[(events.side == "r") & (events.event == "heel_strike")]["time"].to_numpy()
    strides = np.diff(hs)
    assert len(hs) >= 14, f"right heel strikes {hs}"
    assert np.all((strides > 0.9) & (strides < 1.4)), f"stride times {strides}"
    stance = np.array([v for v in result.cycles.attrs["stance_percent"].values() if v is not None])
    assert np.all((stance > 55) & (stance < 70)), f"stance % {stance}"
    assert result.cycles["cycle"].nunique() == len(hs) - 1


def test_rajagopal_markers_and_grf(settings: dict, sheet) -> None:
    row = sheet.row("tracking_formulations", "rajagopal_walk")
    result = preprocess_trial(row, settings, base_dir=ROOT)
    trial = result.trial
    assert sum(c.endswith(".x") and not c.startswith("grf_") for c in trial.columns) == 41
    assert result.metadata["applied_to_body"] == {"grf_r": "calcn_r", "grf_l": "calcn_l"}
    # unloaded plates: force exactly zero, COP finite (held), never the junk of the raw file
    unloaded = trial["grf_r.fy"] == 0.0
    assert unloaded.any() and np.isfinite(trial["grf_r.px"]).all()
    assert trial.filter(like="grf_").abs().max().max() < 2000.0
    assert result.metadata["sources"]["grf_file"]["sha256"].startswith("372d59855f80d7de")


def test_writes_are_atomic_and_complete(settings: dict, sheet, tmp_path: Path) -> None:
    row = sheet.row("adaptive_ioc", "subject01")
    result = preprocess_trial(row, settings, base_dir=ROOT)
    paths = [tmp_path / "trial.parquet", tmp_path / "events.parquet", tmp_path / "cycles.parquet"]
    write_preprocessed(result, *paths)
    trial, meta = read_parquet(paths[0])
    pd.testing.assert_frame_equal(trial, result.trial, check_exact=False, rtol=0, atol=0)
    assert meta["units"]["time"] == "s"
    # a failure while writing the last file removes the earlier ones
    bad = result.cycles.copy()
    bad["unitless"] = 1.0  # no unit -> write_parquet refuses
    broken = type(result)(result.trial, result.units, result.events, bad, result.metadata)
    out = [tmp_path / "b" / "trial.parquet", tmp_path / "b" / "events.parquet", tmp_path / "b" / "cycles.parquet"]
    with pytest.raises(ValueError):
        write_preprocessed(broken, *out)
    assert not any(p.exists() for p in out)


def test_no_trial_files_is_a_clear_error(settings: dict, sheet) -> None:
    with pytest.raises(DataError, match="no trial files"):
        preprocess_trial(sheet.row("adaptive_ioc", "p01"), settings, base_dir=ROOT)


def test_window_outside_data_is_a_clear_error(settings: dict, sheet) -> None:
    row = sheet.row("force_sharing", "ceinms_s06")
    row["start_s"], row["end_s"] = 100.0, 120.0
    with pytest.raises(DataError, match=r"do not overlap.*start_s=100"):
        preprocess_trial(row, settings, base_dir=ROOT)
