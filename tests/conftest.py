"""Shared fixtures: temporary copies of the workflow for rule-level and end-to-end tests; the
OpenSim reference in a child process; and, in CI (``CI=true``), OpenSim as a hard requirement.

OpenSim 4.6 is the independent reference of about 36 cross-checks, which skip where it is not
installed (a developer machine without it). In CI such a skip would turn a broken OpenSim wheel
into a green run, so with ``CI=true``:

- the session starts by importing OpenSim in a child interpreter (never in this process, whose
  casadi clashes with OpenSim's bundled libcasadi) and stops with a failure when that fails;
- any test or collection skipped for a reason that names OpenSim is reported as failed.
"""

from __future__ import annotations

import importlib.util
import json
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

from tests.workflow_copy import SMALL_SHEET_ROWS, Workflow, copy_workflow

ROOT = Path(__file__).resolve().parents[1]
_OPENSIM_CACHE: dict[str, object] = {}


def in_ci() -> bool:
    """True where the environment says CI (``CI=true``, as .ci/run and most CI services set)."""
    return os.environ.get("CI", "").strip().lower() in {"1", "true", "yes"}


def opensim_import_error() -> str | None:
    """None when ``import opensim`` (and a model construction) works in a child interpreter of
    this Python, else what went wrong."""
    code = "import opensim; opensim.Model(); print(opensim.__version__)"
    try:
        proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    except subprocess.TimeoutExpired:
        return "importing opensim timed out"
    if proc.returncode != 0:
        return (proc.stderr.strip() or proc.stdout.strip() or f"exit status {proc.returncode}").splitlines()[-1]
    return None


def pytest_sessionstart(session: pytest.Session) -> None:
    # once, in the controlling process (xdist workers have `workerinput`), before workers start
    if in_ci() and not hasattr(session.config, "workerinput"):
        error = opensim_import_error()
        if error is not None:
            pytest.exit(f"CI=true: OpenSim 4.6 (envs/requirements-test.txt) is the reference of the "
                        f"OpenSim cross-checks and must import, but it does not: {error}",
                        returncode=pytest.ExitCode.TESTS_FAILED)


def _opensim_skip(report: pytest.TestReport | pytest.CollectReport) -> str | None:
    """The reason of a skip that names OpenSim (None for any other outcome or reason)."""
    if not report.skipped or hasattr(report, "wasxfail"):
        return None
    longrepr = report.longrepr
    reason = longrepr[2] if isinstance(longrepr, tuple) else str(longrepr)
    return reason if "opensim" in reason.lower() else None


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo):
    report = yield
    if in_ci() and (reason := _opensim_skip(report)) is not None:
        report.outcome = "failed"
        report.longrepr = f"CI=true: an OpenSim cross-check must not skip in CI ({reason})"
    return report


@pytest.hookimpl(wrapper=True)
def pytest_make_collect_report(collector: pytest.Collector):
    report = yield
    if in_ci() and (reason := _opensim_skip(report)) is not None:
        report.outcome = "failed"
        report.longrepr = f"CI=true: an OpenSim cross-check must not skip in CI ({reason})"
    return report


@pytest.fixture(scope="session")
def opensim_ref(tmp_path_factory: pytest.TempPathFactory):
    """Call a function of tests/opensim_ref.py in a child process (OpenSim's bundled libcasadi
    cannot share a process with the casadi gaitflow uses); results are cached per session.
    Skips the test where OpenSim is not installed (a failure in CI, see the module docstring)."""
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
