"""Fixtures shared by the integration tests."""

from __future__ import annotations

import pytest

from tests.helpers.demo_runs import DemoRuns, run_demos


@pytest.fixture(scope="session")
def demo_runs(tmp_path_factory) -> DemoRuns:
    """One finished `trackcal demo` and the demos killed beside it (tests/helpers/demo_runs.py), once a session."""
    return run_demos(tmp_path_factory.mktemp("demo-runs"))
