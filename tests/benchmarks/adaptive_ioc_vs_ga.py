"""Adaptive IOC against the genetic algorithm at the study's settings, for chosen participants:
100 IOC updates from w = 1 and the GA with population 40 (generation cap optional), both on the
participant's SYNTHETIC reference of `snakemake adaptive_ioc` (run that first: this reads
results/model/adaptive_ioc/<p>/ and results/adaptive_ioc/<p>/reference.parquet).

    python -m tests.benchmarks.adaptive_ioc_vs_ga --participants p04 [--generations 10] [--method both]

Writes results/benchmarks/adaptive_ioc_vs_ga.json (one record per participant and method:
weights, weight error, sum of RMSEs, DC solves, wall time, solves/s), rewritten after every run.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from gaitflow.config import load_yaml, read_subject_sheet, validate_config
from gaitflow.studies.adaptive_ioc.stages import run_ga, run_ioc

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "results/benchmarks/adaptive_ioc_vs_ga.json"


def _settings(cfg: dict, generations: int | None, eta: float) -> dict:
    study = cfg["studies"]["adaptive_ioc"]
    settings = {k: study[k] for k in ("n_intervals", "max_iter", "surrogates", "tracking")}
    settings["ioc"] = {**study["ioc"], "eta": eta}
    settings["ga"] = {**study["ga"], "population": 40, "generations": generations}
    settings["synthetic"] = study["synthetic"]
    return settings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", nargs="+", default=["p04"])
    parser.add_argument("--generations", type=int, default=None, help="GA generation cap (default: to convergence)")
    parser.add_argument("--iterations", type=int, default=100)
    parser.add_argument("--method", choices=["both", "ioc", "ga"], default="both")
    parser.add_argument("--eta", type=float, default=None, help="default: the eta grid's choice")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    cfg = validate_config(load_yaml(ROOT / "config/config.yaml"), ROOT / "workflow/schemas/config.schema.yaml")
    sheet = read_subject_sheet(ROOT / cfg["subjects"], ROOT / "workflow/schemas/subjects.schema.yaml", base_dir=ROOT)
    eta = args.eta
    if eta is None:
        from gaitflow.io import read_parquet

        eta = float(read_parquet(ROOT / "results/adaptive_ioc/synthetic/eta_grid.parquet")[1]["eta"])
    settings = _settings(cfg, args.generations, eta)
    for p in args.participants:
        row = sheet.row("adaptive_ioc", p)
        subject = {k: row[k] for k in ("body_mass_kg", "leg_length_m", "walking_speed_m_s", "stride_time_s")}
        base = ROOT / f"results/model/adaptive_ioc/{p}"
        inputs = {"generic": str(ROOT / row["model_file"]), "model": str(base / "model.json"),
                  "muscles": str(base / "muscles.json"), "parameters": str(base / "muscles.parquet"),
                  "reference": str(ROOT / f"results/adaptive_ioc/{p}/reference.parquet")}
        truth = np.asarray(cfg["studies"]["adaptive_ioc"]["true_weights"][p], dtype=float)
        runs = {"ioc": lambda inputs=inputs, subject=subject, truth=truth: run_ioc(
                    "cohort", inputs, subject, settings, settings["ioc"]["initial_weights"], args.iterations, truth,
                    eta=eta),
                "ga": lambda inputs=inputs, subject=subject: run_ga("cohort", inputs, subject, settings)}
        for method in (["ioc", "ga"] if args.method == "both" else [args.method]):
            begin = time.perf_counter()
            out = runs[method]()
            meta = out.solution.metadata
            w = np.asarray(meta["weights"], dtype=float)
            record = {"participant": p, "method": method.upper(), "synthetic": True, "weights": w.tolist(),
                      "true_weights": truth.tolist(),
                      "weight_error": float(np.linalg.norm(w - truth) / np.linalg.norm(truth)),
                      "rmse_sum": meta["errors"]["rmse_sum"], "dc_solves": int(meta["dc_solves"]),
                      "wall_s": time.perf_counter() - begin, "solves_per_s": meta["solves_per_s"],
                      "settings": {"iterations": args.iterations, "eta": eta} if method == "ioc" else
                      {"population": 40, "generations": meta.get("generations"), "cap": args.generations},
                      "status": meta.get("ioc_status", "ga")}
            records = json.loads(args.out.read_text()) if args.out.exists() else []  # re-read: parallel runs
            records = [r for r in records if (r["participant"], r["method"]) != (p, record["method"])] + [record]
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(records, indent=1))
            print(json.dumps(record), flush=True)


if __name__ == "__main__":
    main()
