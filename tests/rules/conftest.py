"""Fixtures shared by the study rule tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.workflow_copy import Workflow, copy_run, stubbed_run


@pytest.fixture
def stubbed_copy(tmp_path_factory: pytest.TempPathFactory, tmp_path: Path) -> Workflow:
    """A copy of the default target's stubbed run (made once per test process) to edit and dry-run."""
    return copy_run(stubbed_run(tmp_path_factory.getbasetemp() / "stubbed_all"), tmp_path / "wf")
