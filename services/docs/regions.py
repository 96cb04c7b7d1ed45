"""The generated regions of a Markdown file and their comparison, numbers within a tolerance."""

import re
from collections.abc import Mapping
from dataclasses import dataclass

from millsim.errors import MillsimError

_REGION = re.compile(r"<!-- docs:(?P<name>[\w:.\-]+) -->\n(?P<body>.*?)<!-- /docs:(?P=name) -->", re.S)
_NUMBER = re.compile(r"[-+−]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


class DocsError(MillsimError):
    """A README whose generated regions are malformed or do not match the code."""


@dataclass(frozen=True)
class Tolerance:
    """How far a number may move on a rerun and still say the same: ``max(abs, rel * |expected|)``."""

    rel: float = 0.0
    abs: float = 0.0

    def holds(self, written: float, expected: float) -> bool:
        return abs(written - expected) <= max(self.abs, self.rel * abs(expected))


EXACT = Tolerance()


def regions(text: str) -> dict[str, str]:
    """The body of every generated region, by name; a name used twice is an error."""
    found: dict[str, str] = {}
    for match in _REGION.finditer(text):
        name = match["name"]
        if name in found:
            raise DocsError(f"README: region docs:{name} appears twice")
        found[name] = match["body"]
    return found


def replace_regions(text: str, bodies: Mapping[str, str]) -> str:
    """``text`` with the body of each named region replaced; every name must have a region."""
    missing = sorted(set(bodies) - set(regions(text)))
    if missing:
        raise DocsError(f"README: no region for {', '.join(missing)} (add <!-- docs:NAME --> ... <!-- /docs:NAME -->)")

    def body(match: re.Match) -> str:
        name = match["name"]
        new = bodies.get(name, match["body"])
        return f"<!-- docs:{name} -->\n{new.rstrip()}\n<!-- /docs:{name} -->"

    return _REGION.sub(body, text)


def _number(token: str) -> float:
    return float(token.replace("−", "-"))


def _line_drift(written: str, expected: str, tolerance: Tolerance) -> str | None:
    """Why two lines differ, or None: the text between numbers must be equal, the numbers within tolerance."""
    if _NUMBER.split(written) != _NUMBER.split(expected):
        return f"text differs: {written.strip()!r} vs {expected.strip()!r}"
    for a, b in zip(_NUMBER.findall(written), _NUMBER.findall(expected)):
        if not tolerance.holds(_number(a), _number(b)):
            return f"{a} where the code gives {b}: {expected.strip()!r}"
    return None


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def drift(
    written: str, expected: str, tolerance: Tolerance = EXACT, columns: Mapping[str, Tolerance] | None = None
) -> list[str]:
    """Every line of ``written`` that does not say what ``expected`` says, described in one line each.

    In a Markdown table a cell takes the tolerance of its column (by header text) when ``columns`` names it.
    """
    old, new = written.rstrip().splitlines(), expected.rstrip().splitlines()
    if len(old) != len(new):
        return [f"{len(old)} lines where the code gives {len(new)}"]
    problems, header = [], None
    for a, b in zip(old, new):
        if not b.lstrip().startswith("|"):
            header = None
            reason = _line_drift(a, b, tolerance)
        elif header is None:
            header = _cells(b)
            reason = None if a.strip() == b.strip() else f"table header differs: {a.strip()!r}"
        else:
            reason = _table_row_drift(a, b, header, tolerance, columns or {})
        if reason:
            problems.append(reason)
    return problems


def _table_row_drift(written, expected, header, tolerance, columns) -> str | None:
    old, new = _cells(written), _cells(expected)
    if len(old) != len(new):
        return f"table row has {len(old)} cells where the code gives {len(new)}: {expected.strip()!r}"
    for name, a, b in zip(header + [""] * len(new), old, new):
        reason = _line_drift(a, b, columns.get(name, tolerance))
        if reason:
            return f"column {name!r}: {reason}"
    return None
