"""Rule preprocess_trial run through Snakemake in a temporary copy: schema, units, events.

Also: a bad config or sheet stops the workflow before any job, and a failing job leaves no
output behind.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from gaitflow.io import read_parquet
from tests.workflow_copy import SMALL_SHEET_ROWS, Workflow

pytestmark = pytest.mark.snakemake

TRIAL = "results/preprocess/adaptive_ioc/subject01/trial.parquet"


def test_preprocess_subject01(small_workflow: Workflow) -> None:
    small_workflow.snakemake(TRIAL)
    root = small_workflow.root
    trial, meta = read_parquet(root / TRIAL)
    # 41 markers x 3 + 2 feet x 9 GRF components + 10 coordinates + time
    assert trial.shape[1] == 1 + 41 * 3 + 18 + 10
    assert meta["units"]["R.ASIS.x"] == "m"
    assert meta["units"]["grf_r.fy"] == "N" and meta["units"]["grf_l.py"] == "m" and meta["units"]["grf_r.my"] == "N m"
    assert meta["units"]["knee_angle_r"] == "rad" and meta["units"]["pelvis_tx"] == "m"
    assert meta["stage"] == "preprocess" and meta["subject"] == "subject01"
    assert meta["sources"]["markers_file"]["path"].endswith("subject01_walk1.trc")
    assert meta["config"]["preprocess"]["markers"]["lowpass_hz"] == 6.0
    # 100 Hz common base over the overlap of TRC (0-2.5 s), GRF (0-2.5 s), IK (0-2.5 s)
    dt = np.diff(trial["time"].to_numpy())
    assert np.allclose(dt, 0.01, atol=1e-12)
    assert trial["time"].iloc[0] == pytest.approx(0.0) and trial["time"].iloc[-1] == pytest.approx(2.5)
    # SI: the IK file is in degrees; the knee stays within [-120, 10] deg as radians
    assert trial["knee_angle_r"].abs().max() < np.deg2rad(120)
    # markers in metres (R.ASIS ~1 m high)
    assert 0.9 < trial["R.ASIS.y"].mean() < 1.1
    # body weight check: mean total vertical GRF over the trial is of the order of m g = 712 N
    total = trial["grf_r.fy"] + trial["grf_l.fy"]
    assert 500 < total.mean() < 900
    assert (trial["grf_r.fy"] >= 0).all()

    events, _ = read_parquet(root / "results/preprocess/adaptive_ioc/subject01/events.parquet")
    assert set(events["event"]) <= {"heel_strike", "toe_off"}
    right_hs = events[(events.side == "r") & (events.event == "heel_strike")]["time"].to_numpy()
    assert right_hs.size >= 1
    # at every right heel strike the right foot starts loading
    for t in right_hs:
        i = int(np.searchsorted(trial["time"], t))
        assert trial["grf_r.fy"].iloc[min(i + 5, len(trial) - 1)] > 20.0

    cycles, cmeta = read_parquet(root / "results/preprocess/adaptive_ioc/subject01/cycles.parquet")
    if len(cycles):
        assert cycles.groupby("cycle")["percent"].agg(["min", "max", "count"]).eq([0.0, 100.0, 101]).all().all()
    assert (root / "logs/preprocess_trial/adaptive_ioc/subject01.log").is_file()
    assert (root / "benchmarks/preprocess_trial/adaptive_ioc/subject01.tsv").is_file()


def test_bad_sheet_stops_before_any_job(small_workflow: Workflow) -> None:
    rows = list(SMALL_SHEET_ROWS)
    rows[1] = rows[1].replace("\t75.165\t", "\t-75\t")
    small_workflow.write_sheet(rows)
    proc = small_workflow.snakemake("all", check=False)
    assert proc.returncode != 0
    output = proc.stdout + proc.stderr
    assert "subjects.tsv:3" in output and "body_mass_kg" in output and "exclusiveMinimum" in output
    assert not (small_workflow.root / "results").exists()


def test_bad_config_stops_before_any_job(small_workflow: Workflow) -> None:
    path = small_workflow.root / "config/config.yaml"
    config = yaml.safe_load(path.read_text())
    config["preprocess"]["events"]["threshold_n"] = -1
    path.write_text(yaml.safe_dump(config))
    proc = small_workflow.snakemake("all", check=False)
    assert proc.returncode != 0
    output = proc.stdout + proc.stderr
    assert "preprocess.events.threshold_n" in output and "exclusiveMinimum" in output
    assert not (small_workflow.root / "results").exists()


def test_failing_job_leaves_no_output(small_workflow: Workflow) -> None:
    # corrupt the GRF file of subject01: a non-numeric cell deep in the data
    grf = small_workflow.root / "data/opensim_subject01_walk/subject01_walk1_grf.mot"
    lines = grf.read_text().splitlines(keepends=True)
    fields = lines[500].split("\t")
    fields[3] = "abc"
    lines[500] = "\t".join(fields)
    grf.write_text("".join(lines))
    proc = small_workflow.snakemake(TRIAL, check=False)
    assert proc.returncode != 0
    output = proc.stdout + proc.stderr
    assert "subject01_walk1_grf.mot:501" in output
    out_dir = small_workflow.root / "results/preprocess/adaptive_ioc/subject01"
    assert not list(out_dir.glob("*.parquet")) if out_dir.exists() else True
