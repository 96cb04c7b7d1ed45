"""Shared fixtures: the repository's schedules and scenarios, and a private controller cache."""

import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings

# property tests are derandomized (the same examples every run, so a failure reproduces) and keep no database
settings.register_profile("millsim", derandomize=True, database=None, print_blob=True)
settings.load_profile("millsim")

# a cold, private design cache per test session: tests see what a fresh machine sees
os.environ["MILLSIM_CACHE_DIR"] = tempfile.mkdtemp(prefix="millsim-test-cache-")

ROOT = Path(__file__).resolve().parent.parent
SCHEDULES = ROOT / "schedules"
SCENARIOS = SCHEDULES / "scenarios"


@pytest.fixture(scope="session")
def paper_schedule():
    from millsim.schedule import load_schedule

    return load_schedule(SCHEDULES / "paper-table2.yaml")


@pytest.fixture(scope="session")
def paper_params(paper_schedule):
    from millsim.schedule import to_params

    return to_params(paper_schedule)


@pytest.fixture(scope="session")
def medium_params():
    from millsim.schedule import load_schedule, to_params

    return to_params(load_schedule(SCHEDULES / "medium.yaml"))
