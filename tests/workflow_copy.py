"""Helpers for rule-level and end-to-end tests: a temporary copy of the workflow and a snakemake runner.

Each test gets its own copy (Snakefile, rules, workflow, config, data), so runs and edits never
touch the repository. Snakemake is run through its CLI with the interpreter running the tests.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

SHEET_HEADER = (
    "subject\tstudy\tbody_mass_kg\theight_m\tleg_length_m\twalking_speed_m_s\tstride_time_s\tmodel_file\t"
    "markers_file\tgrf_file\texternal_loads_file\temg_file\tcoordinates_file\tstatic_file\tstart_s\tend_s\t"
    "synthetic\tnotes"
)

#: A small sheet for rule tests: two recorded subjects in two studies plus one synthetic one.
SMALL_SHEET_ROWS = [
    "subject01\tadaptive_ioc\t72.6\t\t\t\t\tdata/opensim_gait10dof18musc/moco/walk_gait1018_subject01.osim\t"
    "data/opensim_subject01_walk/subject01_walk1.trc\tdata/opensim_subject01_walk/subject01_walk1_grf.mot\t"
    "data/opensim_subject01_walk/subject01_walk1_grf.xml\t\t"
    "data/opensim_gait10dof18musc/reference/subject01_walk_IK.mot\t\t\t\tno\tsubject01",
    "ceinms_s06\tforce_sharing\t75.165\t\t\t1.25\t\tdata/ceinms_rt_subject06_walk45/gait2392.osim\t\t"
    "data/ceinms_rt_subject06_walk45/walk45/XLD.mot\tdata/ceinms_rt_subject06_walk45/walk45/XLD_external_loads.xml\t"
    "data/ceinms_rt_subject06_walk45/walk45/emgFilt.sto\tdata/ceinms_rt_subject06_walk45/walk45/ik.sto\t\t0\t4\tno\tshort",
    "p01\tadaptive_ioc\t64.9\t1.71\t0.87\t1.31\t1.08\tdata/opensim_moco_2d_walking/2D_gait.osim\t\t\t\t\t\t\t\t\tyes\tsynthetic",
]


@dataclass
class Workflow:
    """A temporary copy of the workflow."""

    root: Path

    def snakemake(self, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
        cmd = [sys.executable, "-m", "snakemake", "--directory", str(self.root), "--snakefile",
               str(self.root / "Snakefile"), "--cores", "2", *args]
        proc = subprocess.run(cmd, cwd=self.root, env=env, capture_output=True, text=True, timeout=900)
        if check and proc.returncode != 0:
            raise AssertionError(f"snakemake {' '.join(args)} failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
        return proc

    def scheduled(self, *targets: str) -> list[tuple[str, dict[str, str]]]:
        """(rule, wildcards) of every job a dry run would run."""
        proc = self.snakemake("--dry-run", *targets)
        jobs: list[tuple[str, dict[str, str]]] = []
        rule = None
        wildcards: dict[str, str] = {}
        for line in (proc.stdout + "\n" + proc.stderr).splitlines():
            m = re.match(r"^(?:local)?rule (\w+):$", line.strip())
            if m:
                if rule is not None:
                    jobs.append((rule, wildcards))
                rule, wildcards = m.group(1), {}
                continue
            m = re.match(r"^wildcards: (.*)$", line.strip())
            if m and rule is not None:
                wildcards = dict(part.split("=", 1) for part in m.group(1).split(", "))
        if rule is not None:
            jobs.append((rule, wildcards))
        return [(r, w) for r, w in jobs if r != "all"]

    def write_sheet(self, rows: list[str]) -> None:
        (self.root / "config/subjects.tsv").write_text("\n".join([SHEET_HEADER, *rows]) + "\n")


def copy_workflow(dest: Path) -> Workflow:
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    shutil.copy2(ROOT / "Snakefile", dest / "Snakefile")
    for name in ("rules", "workflow", "config", "profiles", "data"):
        shutil.copytree(ROOT / name, dest / name, ignore=ignore)
    return Workflow(dest)
