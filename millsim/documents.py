"""Schedule and scenario documents read from YAML, with one-line errors naming where the text came from.

>>> from millsim.errors import ScheduleError
>>> parse_yaml("a: [1, 2", "body", ScheduleError)
Traceback (most recent call last):
...
millsim.errors.ScheduleError: body: not valid YAML: while parsing a flow sequence
"""

from pathlib import Path
from typing import Any

import yaml

from millsim.errors import MillsimError


def parse_yaml(text: str, where: str, error: type[MillsimError]) -> Any:
    """The document in ``text``, or ``error("<where>: not valid YAML: <first line of the reason>")``."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise error(f"{where}: not valid YAML: {str(exc).splitlines()[0]}") from None


def read_yaml(path: str | Path, what: str, error: type[MillsimError]) -> Any:
    """The document in the file ``path``; a refusal reads ``<what> <path>: cannot read: ...`` or ``... not
    valid YAML: ...``."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise error(f"{what} {path}: cannot read: {exc.strerror}") from None
    return parse_yaml(text, f"{what} {path}", error)
