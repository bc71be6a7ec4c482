"""The two profiles, without a cluster (part of `make test`; `make test-cluster` runs the real one).

- profiles/slurm gives every rule that runs a script its own memory and run time (set-resources),
  and groups only short per-subject stages;
- profiles/default, which Snakemake loads as the workflow profile of every run (also next to
  ``--profile profiles/slurm``, where each of its keys replaces the slurm profile's), holds no key
  that changes a cluster run: a dry run with ``--profile profiles/slurm`` shows the slurm
  profile's partition, account and cpus on every job and its per-rule memory and run time. With
  the former profiles/default (``default-resources: {mem_mb: 2000, runtime: 30}``) they were lost.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from tests.workflow_copy import ROOT, Workflow

pytestmark = pytest.mark.snakemake

SLURM = ROOT / "profiles/slurm/config.yaml"
DEFAULT = ROOT / "profiles/default/config.yaml"


def script_rules() -> set[str]:
    """Every rule of rules/*.smk that runs a script (a job; the study targets run nothing)."""
    rules = set()
    for smk in (ROOT / "rules").glob("*.smk"):
        for name, body in re.findall(r"^rule (\w+):\n((?:[ \t]+.*\n|\n)*)", smk.read_text(), flags=re.M):
            if re.search(r"^\s+script:", body, flags=re.M):
                rules.add(name)
    return rules


def test_every_job_rule_has_its_own_slurm_resources() -> None:
    cfg = yaml.safe_load(SLURM.read_text())
    rules = script_rules()
    assert len(rules) >= 20 and {"track_3d", "tracking_formulations_solve", "force_sharing_identify",
                                 "adaptive_ioc_ga"} <= rules
    per_rule = cfg["set-resources"]
    assert set(per_rule) == rules, (set(per_rule) ^ rules)
    for rule, res in per_rule.items():
        assert set(res) == {"mem_mb", "runtime"}, rule
        assert 500 <= res["mem_mb"] <= 32000 and 5 <= res["runtime"] <= 24 * 60, (rule, res)
    assert cfg["executor"] == "slurm" and {"slurm_partition", "slurm_account", "cpus_per_task"} <= set(
        cfg["default-resources"])
    # groups: only the short per-subject stages, never a solver rule
    assert set(cfg["groups"].values()) == {"subject"} and set(cfg["group-components"]) == {"subject"}
    assert set(cfg["groups"]) <= {"preprocess_trial", "scale_model", "inverse_kinematics", "inverse_dynamics",
                                  "muscle_geometry", "force_sharing_frames", "force_sharing_reference"}


def test_the_workflow_profile_changes_nothing_of_a_cluster_run() -> None:
    cfg = yaml.safe_load(DEFAULT.read_text())
    assert set(cfg) <= {"cores", "rerun-incomplete", "printshellcmds", "show-failed-logs"}, set(cfg)


def _dry_run_resources(text: str) -> list[tuple[str, dict[str, str]]]:
    jobs, rule = [], None
    for line in text.splitlines():
        m = re.match(r"^\s*(?:local)?rule (\w+):$", line)
        if m:
            rule = m.group(1)
            continue
        m = re.match(r"^\s+resources: (.*)$", line)
        if m and rule is not None:
            jobs.append((rule, dict(part.split("=", 1) for part in m.group(1).split(", "))))
            rule = None
    return jobs


def test_the_slurm_profile_reaches_every_job_of_a_dry_run(workflow_copy: Workflow, tmp_path: Path) -> None:
    profile = workflow_copy.root / "profiles/slurm/config.yaml"
    text = profile.read_text()
    for key, value in (("slurm_partition", "long"), ("slurm_account", "lab42")):
        text, n = re.subn(rf'(?m)^(  {key}: )"[^"]*"', rf'\1"{value}"', text)
        assert n == 1, key
    profile.write_text(text)
    proc = workflow_copy.snakemake("--dry-run", "--profile", "profiles/slurm", "--forceall")
    out = proc.stdout + proc.stderr
    assert "workflow specific profile profiles/default" in out  # the workflow profile is loaded ...
    jobs = _dry_run_resources(out)
    per_rule = yaml.safe_load(profile.read_text())["set-resources"]
    work = [(rule, res) for rule, res in jobs if rule in per_rule]
    assert len(work) > 100
    for rule, res in work:  # ... and the slurm profile's resources are on every job
        got = (res.get("slurm_partition"), res.get("slurm_account"), res.get("cpus_per_task"))
        assert got == ("long", "lab42", "1"), rule
        assert (int(res["mem_mb"]), int(res["runtime"])) == (per_rule[rule]["mem_mb"], per_rule[rule]["runtime"]), rule
