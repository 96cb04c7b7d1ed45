"""Every generated table of the README says what the current code computes (the check `make docs` undoes).

The test session's design cache starts empty (tests/conftest.py), so this is what a fresh clone computes.
"""

from pathlib import Path

import pytest

from services.docs.build import build_docs, report_outcome

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_readme_tables_match_fresh_runs():
    outcome = build_docs(ROOT, check=True)
    assert outcome.drifted == {}, report_outcome(outcome)
