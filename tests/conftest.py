"""Shared fixtures: temporary copies of the workflow for rule-level and end-to-end tests."""

from __future__ import annotations

import importlib.util
import json
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from tests.workflow_copy import SMALL_SHEET_ROWS, Workflow, copy_workflow

ROOT = Path(__file__).resolve().parents[1]
_OPENSIM_CACHE: dict[str, object] = {}


@pytest.fixture(scope="session")
def opensim_ref(tmp_path_factory: pytest.TempPathFactory):
    """Call a function of tests/opensim_ref.py in a child process (OpenSim's bundled libcasadi
    cannot share a process with the casadi gaitflow uses); results are cached per session.
    Skips the test where OpenSim is not installed."""
    if importlib.util.find_spec("opensim") is None:
        pytest.skip("OpenSim 4.6 (pip install opensim) is the test-only reference and is not installed")
    workdir = tmp_path_factory.mktemp("opensim_ref")

    def call(name: str, **kwargs):
        key = json.dumps([name, kwargs], sort_keys=True, default=str)
        if key not in _OPENSIM_CACHE:
            n = len(_OPENSIM_CACHE)
            args, out = workdir / f"{n}.json", workdir / f"{n}.pkl"
            args.write_text(json.dumps(kwargs, default=str))
            proc = subprocess.run([sys.executable, "-m", "tests.opensim_ref", name, str(args), str(out)],
                                  cwd=ROOT, capture_output=True, text=True, timeout=600)
            if proc.returncode != 0:
                raise AssertionError(f"OpenSim reference {name} failed:\n{proc.stdout}\n{proc.stderr}")
            _OPENSIM_CACHE[key] = pickle.loads(out.read_bytes())
        return _OPENSIM_CACHE[key]

    return call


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
