"""Documents read from YAML or JSON, with one-line errors naming where the text came from.

Every door (schedule and scenario files, REST bodies, Zenoh payloads) reads its documents here, so the same
bounds hold at each: nesting at most ``MAX_DEPTH`` levels, number literals at most ``MAX_NUMBER_CHARS``
characters, no duplicate keys, no ``NaN`` or ``Infinity`` in JSON, and no YAML aliases (ten nested aliases
of ten make a 2.9 KB text expand to 92 MB). Whether a number is finite and in range is the models' to say
(``millsim.fields``), so that the refusal names the stand or looper. YAML floats may be written as YAML 1.2
allows (``2.1e5``, not only ``2.1e+5``).

>>> from millsim.errors import ScheduleError
>>> parse_yaml("a: [1, 2", "body", ScheduleError)
Traceback (most recent call last):
...
millsim.errors.ScheduleError: body: not valid YAML: while parsing a flow sequence
>>> parse_json('{"theta_deg": NaN}', "payload", ScheduleError)
Traceback (most recent call last):
...
millsim.errors.ScheduleError: payload: theta_deg: NaN is not a JSON number
>>> parse_yaml("a: 1\\na: 2", "body", ScheduleError)
Traceback (most recent call last):
...
millsim.errors.ScheduleError: body: a: duplicate key
>>> parse_yaml("x: 2.1e5", "body", ScheduleError)
{'x': 210000.0}
"""

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from millsim.errors import DocumentError, MillsimError, shown

MAX_DEPTH = 32  # a schedule or run request nests 6 levels at most
MAX_NUMBER_CHARS = 40  # a double has 17 significant digits; a seed 10


class _Refused:
    """Put in a document where a value cannot be accepted; ``_check_tree`` reports it with its path."""

    __slots__ = ("reason",)

    def __init__(self, reason: str):
        self.reason = reason


class _LimitExceeded(Exception):
    """Raised inside the YAML loader, where the path is not known but the line is."""


def _number(literal: str, convert) -> Any:
    if len(literal) > MAX_NUMBER_CHARS:
        return _Refused(f"a number of {len(literal)} characters (at most {MAX_NUMBER_CHARS})")
    return convert(literal)


def _json_object(pairs: list[tuple[str, Any]]) -> dict:
    out: dict = {}
    for key, value in pairs:
        out[key] = _Refused("duplicate key") if key in out else value
    return out


def _json_constant(name: str) -> _Refused:
    return _Refused(f"{name} is not a JSON number")


def parse_json(text: str | bytes, where: str, error: type[MillsimError] = DocumentError) -> Any:
    """The document in the JSON ``text``, or ``error("<where>: <path>: <reason>")`` in one line."""
    try:
        document = json.loads(
            text,
            parse_int=lambda s: _number(s, int),
            parse_float=lambda s: _number(s, float),
            parse_constant=_json_constant,
            object_pairs_hook=_json_object,
        )
    except UnicodeDecodeError:
        raise error(f"{where}: not UTF-8 text") from None
    except RecursionError:
        raise error(f"{where}: nested deeper than {MAX_DEPTH} levels") from None
    except json.JSONDecodeError as exc:
        raise error(f"{where}: not valid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    _check_tree(document, where, error)
    return document


# quoted scalars and comments, whose brackets do not nest
_NOT_FLOW = re.compile(r"'(?:[^']|'')*'|\"(?:[^\"\\]|\\.)*\"|#[^\n]*")
_FLOW_STEP = np.zeros(256, dtype=np.int8)
_FLOW_STEP[[ord("["), ord("{")]] = 1
_FLOW_STEP[[ord("]"), ord("}")]] = -1


def _flow_depth(text: str) -> int:
    """How deep the flow collections (``[...]``, ``{...}``) of a YAML text nest, counted before PyYAML reads
    it: its scanner spends a quarter of a second on a deep ``[[[`` before the composer can refuse it."""
    data = np.frombuffer(_NOT_FLOW.sub("", text).encode("utf-8", "replace"), dtype=np.uint8)
    return int(np.cumsum(_FLOW_STEP[data], dtype=np.int32).max(initial=0))


_YAML12_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$")


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with the bounds of this module."""

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise _LimitExceeded(
                f"line {event.start_mark.line + 1}: YAML aliases (*{shown(event.anchor)[1:-1]}) are not accepted"
            )
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                line = self.peek_event().start_mark.line + 1
                raise _LimitExceeded(f"line {line}: nested deeper than {MAX_DEPTH} levels")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        mapping = super().construct_mapping(node, deep=deep)
        if len(mapping) < len(node.value):
            seen = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=True)
                if key in seen:
                    mapping[key] = _Refused("duplicate key")
                seen.add(key)
        return mapping

    def construct_yaml_int(self, node):
        return _number(node.value, lambda _: super(_Loader, self).construct_yaml_int(node))

    def construct_yaml_float(self, node):
        return _number(node.value, lambda _: super(_Loader, self).construct_yaml_float(node))


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _YAML12_FLOAT, list("-+0123456789"))
_Loader.add_constructor("tag:yaml.org,2002:int", _Loader.construct_yaml_int)
_Loader.add_constructor("tag:yaml.org,2002:float", _Loader.construct_yaml_float)


def parse_yaml(text: str, where: str, error: type[MillsimError] = DocumentError) -> Any:
    """The document in ``text``, or ``error("<where>: not valid YAML: <first line of the reason>")`` or
    ``error("<where>: <path or line>: <reason>")`` for a bound it exceeds."""
    if _flow_depth(text) > MAX_DEPTH:
        raise error(f"{where}: nested deeper than {MAX_DEPTH} levels")
    loader = None
    try:
        loader = _Loader(text)  # its reader refuses control characters at once
        document = loader.get_single_data()
    except _LimitExceeded as exc:
        raise error(f"{where}: {exc}") from None
    except yaml.YAMLError as exc:
        raise error(f"{where}: not valid YAML: {str(exc).splitlines()[0]}") from None
    finally:
        if loader is not None:
            loader.dispose()
    _check_tree(document, where, error)
    return document


def parse_body(body: bytes, content_type: str, where: str, error: type[MillsimError] = DocumentError) -> Any:
    """A request body: YAML when ``content_type`` says so, JSON otherwise."""
    if "yaml" not in content_type:
        return parse_json(body, where, error)
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        raise error(f"{where}: not UTF-8 text") from None
    return parse_yaml(text, where, error)


def read_yaml(path: str | Path, what: str, error: type[MillsimError]) -> Any:
    """The document in the file ``path``; a refusal reads ``<what> <path>: cannot read: ...`` or ``... not
    valid YAML: ...``."""
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else "not UTF-8 text"
        raise error(f"{what} {path}: cannot read: {reason}") from None
    return parse_yaml(text, f"{what} {path}", error)


def _check_tree(document: Any, where: str, error: type[MillsimError]) -> None:
    """Raise for the first refused value (in document order) or the first container nested too deep."""
    stack: list[tuple[Any, tuple, int]] = [(document, (), 1)]
    while stack:
        node, path, depth = stack.pop()
        if isinstance(node, _Refused):
            raise error(f"{where}: {_path_text(path)}: {node.reason}")
        if isinstance(node, dict):
            children = list(node.items())
        elif isinstance(node, list):
            children = list(enumerate(node))
        else:
            continue
        if depth > MAX_DEPTH:
            raise error(f"{where}: {_path_text(path)}: nested deeper than {MAX_DEPTH} levels")
        stack.extend((value, (*path, key), depth + 1) for key, value in reversed(children))


def _path_text(path: tuple) -> str:
    plain = lambda k: isinstance(k, str) and len(k) <= 40 and k.isprintable() and "." not in k
    return ".".join(k if plain(k) else shown(k) for k in path) or "document"
