"""`snakemake --lint` on the workflow: rules only in the rule files, helpers in rules/common.smk,
every job rule with a log. The one lint left is the software-environment lint of each rule that
runs a script: gaitflow offers no conda environment or container (none could be shown to build
here: no conda, and the conda channels are out of reach), so rules run in the environment
snakemake runs in (envs/requirements.txt, `make setup`). Any other lint fails this test."""

from __future__ import annotations

import re

import pytest

from tests.workflow_copy import Workflow

pytestmark = pytest.mark.snakemake

SOFTWARE_LINT = "Specify a conda environment or container for each rule."


def test_lint_reports_nothing_but_the_software_environment(workflow_copy: Workflow) -> None:
    proc = workflow_copy.snakemake("--lint", check=False)
    text = proc.stdout + proc.stderr
    assert "Traceback" not in text and "Error" not in text, text
    titles = re.findall(r"^    \* (.+?):$", text, flags=re.MULTILINE)
    rules = re.findall(r"^Lints for rule (\w+) ", text, flags=re.MULTILINE)
    assert not re.search(r"^Lints for snakefile", text, flags=re.MULTILINE), text
    assert set(titles) <= {SOFTWARE_LINT}, text
    assert len(titles) == len(rules)  # one lint per script rule, that one
    assert "subject_stages" not in rules and "all" not in rules  # target rules run nothing
