"""The one error family of millsim.

Every refusal inside the library is a ``MillsimError`` whose message is a single line that names
the field, the value and the limit, so the CLI, REST and Zenoh edges can pass it on verbatim.
A value is echoed through ``shown``, never whole: a hostile document may carry megabytes in one field.

>>> shown("F" * 100)
"'FFFFFFFFFFFFFFFFFFFFFFFF...' (100 characters)"
>>> shown(21.5)
'21.5'
"""

SHOWN_CHARS = 24  # the most of any value a message repeats


def shown(value: object, limit: int = SHOWN_CHARS) -> str:
    """``repr(value)`` in one line, cut to ``limit`` characters, saying how long it was when cut."""
    if isinstance(value, str):
        if len(value) <= limit:
            return repr(value)
        return f"{value[:limit]!r}"[:-1] + f"...' ({len(value)} characters)"
    if isinstance(value, (dict, list, tuple)):
        return f"a {type(value).__name__} of {len(value)} entries"
    if isinstance(value, int) and value.bit_length() > 64:  # repr of a huge int is slow, and refused past 4300 digits
        return f"an integer of about {int(value.bit_length() * 0.30103) + 1} digits"
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


class MillsimError(Exception):
    """Base of every error millsim raises on purpose."""


class DocumentError(MillsimError):
    """A YAML or JSON document that cannot be read (syntax, nesting, aliases, duplicate keys, huge numbers)."""


class ScheduleError(MillsimError):
    """A rolling schedule that cannot be rolled (bad field, impossible geometry, no mass-flow balance)."""


class ScenarioError(MillsimError):
    """A scenario file or inline scenario that cannot be run."""


class SynthesisError(MillsimError):
    """A controller synthesis that failed (infeasible LMI, unstable closed loop)."""


class SetpointError(MillsimError):
    """A looper setpoint outside its admissible range."""


class UnknownLooper(MillsimError):
    """A looper number the mill (or segment) does not have."""
