"""The one input contract of the library: the document reader's bounds, strict numbers within physical ranges,
and property tests that the schedule, scenario and setpoint models answer any document with either a model
or one clear line, never another exception."""

import copy
import json
import time

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from millsim.documents import MAX_DEPTH, parse_json, parse_yaml
from millsim.errors import DocumentError, MillsimError, ScenarioError, ScheduleError, SetpointError, shown
from millsim.scenario import parse_scenario
from millsim.schedule import parse_schedule
from millsim.setpoint import parse_setpoint
from tests.conftest import SCENARIOS, SCHEDULES

PAPER = yaml.safe_load((SCHEDULES / "paper-table2.yaml").read_text())
MATCHED = yaml.safe_load((SCENARIOS / "matched-bias.yaml").read_text())
PROPERTY = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def alias_bomb(levels: int = 7, fan_out: int = 10) -> str:
    """Reproduction 2 of issue 12: a stand name of nested aliases, ``fan_out`` ** ``levels`` strings once
    expanded (a 2.9 KB text, 92 MB as a message)."""
    lines = ["a0: &a0 " + "F" * 8]
    for level in range(1, levels + 1):
        lines.append(f"a{level}: &a{level} [" + ", ".join([f"*a{level - 1}"] * fan_out) + "]")
    lines.append(f"name: *a{levels}")
    return "\n".join(lines)


def _one_line(exc: BaseException) -> str:
    text = str(exc)
    assert "\n" not in text and 0 < len(text) < 400, text
    return text


@pytest.mark.parametrize(
    "text, reader, line",
    [
        ('{"name": ' + "9" * 5000 + "}", parse_json, "body: name: a number of 5000 characters (at most 40)"),
        ("[" * 100_000 + "]" * 100_000, parse_json, f"body: nested deeper than {MAX_DEPTH} levels"),
        ("[" * 100_000 + "]" * 100_000, parse_yaml, f"body: nested deeper than {MAX_DEPTH} levels"),
        ("[" * 40 + "]" * 40, parse_json, "body: " + ".".join(["0"] * 32) + f": nested deeper than {MAX_DEPTH} levels"),
        ('{"a": 1, "a": 2}', parse_json, "body: a: duplicate key"),
        ("strip:\n  width_mm: 1\n  width_mm: 2\n", parse_yaml, "body: strip.width_mm: duplicate key"),
        ('{"x": NaN}', parse_json, "body: x: NaN is not a JSON number"),
        (alias_bomb(), parse_yaml, "body: line 2: YAML aliases (*a0) are not accepted"),
        ("n: " + "9" * 5000, parse_yaml, "body: n: a number of 5000 characters (at most 40)"),
        ('{"a": ', parse_json, "body: not valid JSON: Expecting value at line 1 column 7"),
    ],
)
def test_the_document_reader_refuses_what_no_document_needs_in_one_line_at_once(text, reader, line):
    started = time.perf_counter()
    with pytest.raises(DocumentError) as exc:
        reader(text, "body")
    assert _one_line(exc.value) == line
    assert time.perf_counter() - started < 0.1


def test_yaml_takes_the_floats_yaml_1_2_writes_and_anchors_without_aliases():
    assert parse_yaml("e: 2.1e5\nf: -3E-2\ng: &g 1", "x") == {"e": 210000.0, "f": -0.03, "g": 1}


@pytest.mark.parametrize(
    "edit, line",
    [
        (lambda d: d.update(exit_speed_m_s=1e-300), "exit_speed_m_s: Input should be greater than or equal to 0.1"),
        (lambda d: d.update(exit_speed_m_s=True), "exit_speed_m_s: Input should be a valid number"),
        (lambda d: d.update(exit_speed_m_s="13.0"), "exit_speed_m_s: Input should be a valid number"),
        (lambda d: d["strip"].update(width_mm=1e300), "strip.width_mm: Input should be less than or equal to 2500"),
        (
            lambda d: d["loopers"].__setitem__(2, {"inertia_kg_m2": 1e300}),
            "looper 3 inertia_kg_m2: Input should be less than or equal to 100000",
        ),
        (
            lambda d: d.update(stands=[{"name": f"S{i}", "exit_thickness_mm": 3.8} for i in range(1000)]),
            "stands: List should have at most 12 items after validation, not 1000",
        ),
        (lambda d: d["stands"][1].update(name="F1"), "stand F1: name is used by another stand; stand names are unique"),
        (lambda d: d["stands"][0].update(name="F" * 10_000), "stand #1 name: String should have at most 16 characters"),
        (lambda d: d.update(name="x" * 10_000), "name: String should have at most 64 characters"),
    ],
)
def test_a_schedule_that_cannot_roll_is_refused_before_it_is_accepted(edit, line):
    doc = copy.deepcopy(PAPER)
    edit(doc)
    with pytest.raises(ScheduleError) as exc:
        parse_schedule(doc)
    assert _one_line(exc.value).startswith(line), str(exc.value)


def test_a_huge_stand_name_is_never_echoed_whole():
    doc = copy.deepcopy(PAPER)
    doc["stands"][3]["name"] = "F" * 1_000_000
    doc["stands"][3]["exit_thickness_mm"] = 99.0  # a second error, whose message would name the stand
    started = time.perf_counter()
    with pytest.raises(ScheduleError) as exc:
        parse_schedule(doc)
    assert len(_one_line(exc.value)) < 200 and time.perf_counter() - started < 0.1


@pytest.mark.parametrize(
    "edit, line",
    [
        (lambda d: d.update(seeds=[-1]), "seeds.0: Input should be greater than or equal to 0"),
        (lambda d: d.update(seeds=[2**32]), "seeds.0: Input should be less than or equal to 4294967295"),
        (lambda d: d.update(duration_s=True), "duration_s: Input should be a valid number"),
        (lambda d: d.update(control_period_s=1e-300), "control_period_s: Input should be greater than or equal to"),
        (lambda d: d.update(controllers=["lqr"]), "controllers.0: unknown name 'lqr'; expected one of"),
        (lambda d: d.update(speed_cascade="yes"), "speed_cascade: Input should be a valid boolean"),
    ],
)
def test_scenario_fields_are_strict_and_bounded(edit, line):
    doc = copy.deepcopy(MATCHED)
    edit(doc)
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(doc)
    assert _one_line(exc.value).startswith(line), str(exc.value)


@pytest.mark.parametrize(
    "doc, line",
    [
        ({"theta_deg": "21.0"}, "theta_deg: Input should be a valid number"),
        ({"theta_deg": True}, "theta_deg: Input should be a valid number"),
        ({"theta_deg": float("inf")}, "theta_deg: Input should be a finite number"),
        ({"sigma_mpa": 0}, "sigma_mpa: Input should be greater than 0"),
        ({}, "give theta_deg, sigma_mpa or both"),
        ([21.0], "setpoint: expected a JSON object"),
    ],
)
def test_setpoints_are_strict_numbers(doc, line):
    with pytest.raises(SetpointError) as exc:
        parse_setpoint(doc)
    assert _one_line(exc.value) == line
    assert parse_setpoint({"theta_deg": 21}).theta_deg == 21.0  # an integer is a number


def test_shown_values_are_short_prefixes():
    assert shown("x" * 10**6).endswith("(1000000 characters)") and len(shown("x" * 10**6)) < 60
    assert shown(10**5000) == "an integer of about 5001 digits"


# --- properties: any document gets a model or one clear line ----------------------------------------------------

json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**30), max_value=10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=30),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=12), children, max_size=4),
    max_leaves=12,
)


def _paths(doc, prefix=()):
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, (*prefix, i))


@st.composite
def mutated(draw, base):
    """``base`` with one to three values replaced (or keys added) anywhere in it."""
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(list(_paths(doc))))
        value = draw(json_values)
        if not path:
            continue
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        if isinstance(parent, dict) and draw(st.booleans()):
            parent[draw(st.text(max_size=12))] = value
        else:
            parent[path[-1]] = value
    return doc


def _answers_cleanly(parse, doc, error):
    try:
        parse(doc)
    except error as exc:
        _one_line(exc)


@PROPERTY
@given(mutated(PAPER))
def test_any_schedule_document_is_a_schedule_or_one_line(doc):
    _answers_cleanly(parse_schedule, doc, ScheduleError)


@PROPERTY
@given(mutated(MATCHED))
def test_any_scenario_document_is_a_scenario_or_one_line(doc):
    _answers_cleanly(parse_scenario, doc, ScenarioError)


@PROPERTY
@given(st.dictionaries(st.sampled_from(["theta_deg", "sigma_mpa", "x"]), json_values, max_size=3) | json_values)
def test_any_setpoint_document_is_a_setpoint_or_one_line(doc):
    _answers_cleanly(parse_setpoint, doc, SetpointError)


@PROPERTY
@given(st.text(max_size=200) | json_values.map(json.dumps))
def test_any_text_is_a_document_or_one_line(text):
    for reader in (parse_json, parse_yaml):
        try:
            reader(text, "body")
        except MillsimError as exc:
            _one_line(exc)
