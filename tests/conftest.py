"""Shared fixtures: temporary copies of the workflow for rule-level and end-to-end tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.workflow_copy import SMALL_SHEET_ROWS, Workflow, copy_workflow

try:  # OpenSim (test-only reference) writes opensim.log wherever it loads a model: not into data/
    import opensim

    opensim.Logger.removeFileSink()
    opensim.Logger.setLevelString("warn")
except ImportError:
    pass


@pytest.fixture
def workflow_copy(tmp_path: Path) -> Workflow:
    """A fresh copy of the workflow with the shipped sheet."""
    return copy_workflow(tmp_path)


@pytest.fixture
def small_workflow(tmp_path: Path) -> Workflow:
    """A fresh copy with a small sheet (fast rule runs)."""
    wf = copy_workflow(tmp_path)
    wf.write_sheet(SMALL_SHEET_ROWS)
    return wf
