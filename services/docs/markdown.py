"""What a generated README region is made of: the ``Section`` (what renders it, how far its numbers may move on a
rerun, the figure it draws) and the Markdown helpers every section writes with."""

import textwrap
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from services.docs.regions import EXACT, Tolerance

SOLVER = Tolerance(rel=2e-3)  # interior-point solutions agree to about the solver's tolerance across versions


@dataclass(frozen=True)
class Section:
    """One generated README region."""

    name: str
    render: Callable[[], str]
    tolerance: Tolerance = EXACT
    columns: Mapping[str, Tolerance] = field(default_factory=dict)
    figure: Callable[[Path], None] | None = None


def table(headers: list[str], rows: list[list[str]]) -> str:
    """A Markdown table.

    >>> print(table(["a", "b"], [["1", "2"]]))
    | a | b |
    |---|---|
    | 1 | 2 |
    """
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def number(value: float | None, digits: int = 4, missing: str = "—") -> str:
    """``digits`` significant digits; None (a figure that does not exist) as ``missing``.

    >>> number(0.0413712), number(None, missing="never")
    ('0.04137', 'never')
    """
    return missing if value is None else f"{value:.{digits}g}"


def paragraph(text: str, width: int = 104) -> str:
    """``text`` wrapped into lines of at most ``width`` characters, never inside a word or a number.

    >>> print(paragraph("a b c", width=3))
    a b
    c
    """
    return textwrap.fill(" ".join(text.split()), width=width, break_long_words=False, break_on_hyphens=False)
