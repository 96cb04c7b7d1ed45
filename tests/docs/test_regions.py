"""The README's generated regions: replaced in place, and compared number by number within a tolerance."""

import pytest

from services.docs.regions import DocsError, Tolerance, drift, regions, replace_regions

README = """intro 1.5
<!-- docs:kpis -->
| controller | θ rms (deg) |
|---|---|
| pid | 0.0414 |
<!-- /docs:kpis -->
after
"""


def test_regions_are_found_and_replaced_in_place():
    assert regions(README) == {"kpis": "| controller | θ rms (deg) |\n|---|---|\n| pid | 0.0414 |\n"}
    out = replace_regions(README, {"kpis": "| controller | θ rms (deg) |\n|---|---|\n| pid | 0.05 |"})
    assert out.startswith("intro 1.5\n<!-- docs:kpis -->\n") and out.endswith("<!-- /docs:kpis -->\nafter\n")
    assert "| pid | 0.05 |" in out and "0.0414" not in out


def test_a_region_named_twice_or_missing_is_an_error():
    with pytest.raises(DocsError, match="appears twice"):
        regions(README + README)
    with pytest.raises(DocsError, match="no region for other"):
        replace_regions(README, {"other": "x"})


def test_numbers_within_the_column_tolerance_hold_and_beyond_it_drift():
    body = regions(README)["kpis"]
    columns = {"θ rms (deg)": Tolerance(rel=0.05, abs=0.001)}
    assert drift(body, body.replace("0.0414", "0.0420"), columns=columns) == []
    problems = drift(body, body.replace("0.0414", "0.331"), columns=columns)
    assert problems == ["column 'θ rms (deg)': 0.0414 where the code gives 0.331: '0.331'"]


def test_changed_words_and_lines_drift_whatever_the_numbers():
    assert drift("pid wins by 2", "hinf wins by 2") == ["text differs: 'pid wins by 2' vs 'hinf wins by 2'"]
    assert drift("a\nb", "a") == ["2 lines where the code gives 1"]
    assert drift("0 % and never", "0 % and 8.5") != []


def test_unicode_minus_reads_as_a_number():
    assert drift("−97.087", "-97.087") == []
