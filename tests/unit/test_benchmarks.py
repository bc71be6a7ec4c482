"""`make bench`'s runner: the record check, the table, and the track_2d benchmark in smoke mode
(the other benchmarks' smoke runs sit beside their packages' tests), so that none can rot."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from tests.benchmarks.engine import FIELDS, check_records, markdown

ROOT = Path(__file__).resolve().parents[2]


def _record(**kw: object) -> dict:
    r = dict.fromkeys(FIELDS)
    r.update(problem="track_2d", status="Solve_Succeeded", **kw)
    return r


def test_missing_fields_are_named() -> None:
    good = _record(solve_s=1.0, target_s=3.0)
    bad = {"problem": "track_3d", "solve_s": 1.0}
    errors = check_records([good, bad], "x.json")
    assert len(errors) == 1 and "track_3d" in errors[0] and "build_s" in errors[0]
    assert check_records({"problem": "a"}, "y.json") == ["y.json: expected a JSON list of records, got dict"]


def test_table_says_whether_the_target_was_met() -> None:
    rows = markdown([_record(solve_s=2.0, target_s=3.0, build_s=6.0, target_build_s=5.0),
                     _record(solve_s=2.0, target_s=3.0, build_s=1.0, target_build_s=5.0)]).splitlines()
    assert rows[2].endswith("| no |") and rows[3].endswith("| yes |")
    # a record without a target (e.g. a warm re-solve, the fallback method) is neither met nor missed
    assert markdown([_record(solve_s=2.0)]).splitlines()[2].endswith("| - | - |")


def test_track_2d_benchmark_smoke() -> None:
    proc = subprocess.run([sys.executable, "-m", "tests.benchmarks.engine", "--smoke", "--only", "test_engine.py"],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "| track_2d | 4 |" in proc.stdout and "| track_2d_warm | 4 |" in proc.stdout
