"""Benchmark: preprocessing wall time per shipped subject -> results/benchmarks/preprocess.csv."""

from __future__ import annotations

import time
from pathlib import Path

import pandas as pd

from gaitflow.config import load_yaml, read_subject_sheet, validate_config
from gaitflow.signal.trial import preprocess_trial

ROOT = Path(__file__).resolve().parents[2]


def test_preprocess_speed() -> None:
    config = validate_config(load_yaml(ROOT / "config/config.yaml"), ROOT / "workflow/schemas/config.schema.yaml")
    sheet = read_subject_sheet(ROOT / "config/subjects.tsv", ROOT / "workflow/schemas/subjects.schema.yaml",
                               base_dir=ROOT)
    rows = []
    for study in ("tracking_formulations", "force_sharing", "adaptive_ioc"):
        for subject in sheet.subjects(study, with_trial=True):
            row = sheet.row(study, subject)
            start = time.perf_counter()
            result = preprocess_trial(row, config["preprocess"], base_dir=ROOT)
            wall = time.perf_counter() - start
            duration = float(result.trial["time"].iloc[-1] - result.trial["time"].iloc[0])
            rows.append({"study": study, "subject": subject, "trial_s": duration, "columns": result.trial.shape[1],
                         "events": len(result.events), "wall_s": round(wall, 4),
                         "realtime_factor": round(duration / wall, 1)})
    out = ROOT / "results/benchmarks"
    out.mkdir(parents=True, exist_ok=True)
    table = pd.DataFrame(rows)
    table.to_csv(out / "preprocess.csv", index=False)
    print(table.to_string(index=False))
    assert (table["wall_s"] > 0).all() and len(table) == 4
