"""`make bench`: every engine benchmark in its own process, merged into results/benchmarks/engine.json.

    python -m tests.benchmarks.engine [--smoke] [--only test_track3d.py,...] [--out results/benchmarks]

``--only`` reruns the named files; engine.json and engine.md keep the other files' last records
(in the order of :data:`BENCHMARKS`).

Each benchmark file writes its records (a JSON list) to ``<out>/<name>.json``; this runner runs the
files one after the other (one process each, BLAS single-threaded, so a record's timing is not
disturbed by the previous benchmark's memory or threads), checks that every record has the fields
below, and writes ``engine.json`` (all records) and ``engine.md`` (a table with the target and
whether it was met). ``--smoke`` runs every benchmark at its tiny size (``GAITFLOW_BENCH_SMOKE=1``)
into a temporary directory: what ``make test`` runs so that no benchmark can rot.

Record fields: problem, n_intervals, build_s, solve_s, wall_s, iterations, status, compiled,
cached_build, load_average (1-minute load when the record started), target_s (the solve-time
target; ``target_build_s`` where the issue sets a build target too).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: benchmark file -> the JSON file it writes (in the output directory)
BENCHMARKS: dict[str, str] = {
    "test_engine.py": "track_2d.json",
    "test_predict2d.py": "predict_2d.json",
    "test_track3d.py": "track_3d.json",
    "test_tracking_formulations.py": "tracking_formulations.json",
    "test_force_sharing_direct.py": "force_sharing_direct.json",
    "test_muscle_geometry.py": "muscle_geometry.json",
    "test_adaptive_ioc.py": "adaptive_ioc.json",
}
FIELDS = ("problem", "n_intervals", "build_s", "solve_s", "wall_s", "iterations", "status", "compiled",
          "cached_build", "load_average", "target_s")
PROBLEMS = ("track_2d", "track_3d", "predict_2d", "predict_2d_warm", "formulation_D1", "formulation_C1",
            "force_sharing_direct", "muscle_geometry", "adaptive_ioc_100")


def run_benchmark(name: str, out: Path, smoke: bool) -> dict:
    """Run one benchmark file in a child process; its outcome (exit code, wall time)."""
    env = dict(os.environ, GAITFLOW_BENCH_OUT=str(out), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1")
    if smoke:
        env["GAITFLOW_BENCH_SMOKE"] = "1"
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider",
                           str(ROOT / "tests/benchmarks" / name)], cwd=ROOT, env=env, capture_output=True, text=True)
    return {"benchmark": name, "returncode": proc.returncode, "wall_s": time.perf_counter() - start,
            "output": (proc.stdout + proc.stderr)[-4000:]}


def check_records(records: list, source: str) -> list[str]:
    """Problems with a record list: missing fields, non-list content."""
    if not isinstance(records, list):
        return [f"{source}: expected a JSON list of records, got {type(records).__name__}"]
    errors = []
    for i, r in enumerate(records):
        missing = [f for f in FIELDS if f not in r]
        if missing:
            errors.append(f"{source}[{i}] ({r.get('problem', '?')}): missing {missing}")
    return errors


def _fmt(v: object, digits: int = 2) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}f}" if abs(v) >= 0.01 or v == 0 else f"{v:.2g}"
    return str(v)


def markdown(records: list[dict]) -> str:
    """The engine table: one row per record, the target and whether it was met."""
    head = ("| problem | intervals | build s | solve s | wall s | iterations | status | compiled | cached build "
            "| load | target s | met |")
    lines = [head, "|" + "---|" * 12]
    for r in records:
        met = []
        if r.get("solve_s") is not None and r.get("target_s") is not None:
            met.append(r["solve_s"] < r["target_s"])
        if r.get("target_build_s") is not None and r.get("build_s") is not None:
            met.append(r["build_s"] < r["target_build_s"])
        target = _fmt(r.get("target_s"))
        if r.get("target_build_s") is not None:
            target += f" (build {_fmt(r['target_build_s'])})"
        lines.append(f"| {r['problem']} | {_fmt(r.get('n_intervals'))} | {_fmt(r.get('build_s'))} | "
                     f"{_fmt(r.get('solve_s'), 3)} | {_fmt(r.get('wall_s'))} | {_fmt(r.get('iterations'))} | "
                     f"{r.get('status')} | {r.get('compiled')} | {r.get('cached_build')} | "
                     f"{_fmt(r.get('load_average'))} | {target} | {('yes' if all(met) else 'no') if met else '-'} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="tiny sizes into a temporary directory")
    parser.add_argument("--only", default="", help="comma-separated benchmark files (default: all)")
    parser.add_argument("--out", type=Path, default=ROOT / "results/benchmarks")
    args = parser.parse_args(argv)
    names = [n for n in BENCHMARKS if not args.only or n in args.only.split(",")]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) if args.smoke else args.out
        out.mkdir(parents=True, exist_ok=True)
        runs, records, errors = [], [], []
        for name in names:
            run = run_benchmark(name, out, args.smoke)
            runs.append(run)
            print(f"{name}: exit {run['returncode']}, {run['wall_s']:.1f} s", flush=True)
            path = out / BENCHMARKS[name]
            if run["returncode"] != 0:
                errors.append(f"{name} failed (exit {run['returncode']}):\n{run['output']}")
            if not path.exists():
                errors.append(f"{name} wrote no {path.name}")
                continue
            got = json.loads(path.read_text())
            errors += check_records(got, path.name)
            records += got if isinstance(got, list) else []
        if args.only and not args.smoke:  # engine.json: every file's last records, these just rerun
            records = []
            for path in (out / BENCHMARKS[name] for name in BENCHMARKS):
                got = json.loads(path.read_text()) if path.exists() else []
                records += got if isinstance(got, list) else []
        if not args.smoke:
            (out / "engine.json").write_text(json.dumps(records, indent=1))
            (out / "engine.md").write_text(markdown(records))
        print(markdown(records))
        missing = sorted(set(PROBLEMS) - {r.get("problem") for r in records}) if not args.only else []
        if missing:
            errors.append(f"no record for {missing}")
    for e in errors:
        print("ERROR:", e, file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
