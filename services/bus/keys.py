"""The Zenoh key space of millsim: format constants, builders and parsers.

Pure string handling, so the live mill, the CLI and the tests can name keys without importing
zenoh. Keys carry no leading slash (Zenoh key expressions never do).

Examples
--------
>>> looper_telemetry(4)
'millsim/hsm/looper/4/telemetry'
>>> parse_setpoint_key("millsim/hsm/looper/3/setpoint")
3
>>> parse_setpoint_key("millsim/hsm/stand/3/setpoint") is None
True
"""

from __future__ import annotations

import re
from dataclasses import dataclass

ROOT = "millsim"
DEFAULT_MILL = "hsm"

LOOPER_TELEMETRY = "millsim/{mill}/looper/{n}/telemetry"
STAND_TELEMETRY = "millsim/{mill}/stand/{n}/telemetry"
EVENTS = "millsim/{mill}/events"
LOOPER_SETPOINT = "millsim/{mill}/looper/{n}/setpoint"
SETPOINT_WILDCARD = "millsim/{mill}/looper/*/setpoint"
STATE = "millsim/{mill}/state"
ALIVE = "millsim/{mill}/alive"
EVERYTHING = "millsim/{mill}/**"

EVENT_KINDS = (
    "schedule_loaded",
    "setpoint_changed",
    "controller_switched",
    "input_refused",
    "fault",
)

# A mill name is one chunk of a key expression: no separators, no wildcards, no Zenoh
# reserved characters (#, ?, $), no whitespace.
_MILL_NAME = re.compile(r"[A-Za-z0-9_\-.]+")
_NUMBER = re.compile(r"0|[1-9][0-9]{0,5}")  # a looper or stand number; a longer chunk is no number


@dataclass(frozen=True)
class TelemetryKey:
    """A parsed telemetry key: which mill, which kind of unit, which unit."""

    mill: str
    unit: str  # "looper" or "stand"
    number: int


def check_mill(mill: str) -> str:
    """Return `mill` if it is usable as one key chunk, else raise ``ValueError``."""
    if not isinstance(mill, str) or not _MILL_NAME.fullmatch(mill):
        raise ValueError(f"mill name {mill!r} is not a key chunk: use letters, digits, '_', '-' or '.'")
    return mill


def _check_number(n: int, what: str) -> int:
    # bool is an int subclass; True as a looper number is always a caller bug.
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ValueError(f"{what} number {n!r} must be an int >= 0")
    return n


def looper_telemetry(n: int, mill: str = DEFAULT_MILL) -> str:
    """Key of looper `n`'s telemetry samples."""
    return LOOPER_TELEMETRY.format(mill=check_mill(mill), n=_check_number(n, "looper"))


def stand_telemetry(n: int, mill: str = DEFAULT_MILL) -> str:
    """Key of stand `n`'s telemetry samples."""
    return STAND_TELEMETRY.format(mill=check_mill(mill), n=_check_number(n, "stand"))


def looper_setpoint(n: int, mill: str = DEFAULT_MILL) -> str:
    """Key on which looper `n` accepts setpoints."""
    return LOOPER_SETPOINT.format(mill=check_mill(mill), n=_check_number(n, "looper"))


def setpoint_wildcard(mill: str = DEFAULT_MILL) -> str:
    """Key expression matching the setpoint key of every looper."""
    return SETPOINT_WILDCARD.format(mill=check_mill(mill))


def events(mill: str = DEFAULT_MILL) -> str:
    """Key of the event stream."""
    return EVENTS.format(mill=check_mill(mill))


def state(mill: str = DEFAULT_MILL) -> str:
    """Key of the state queryable."""
    return STATE.format(mill=check_mill(mill))


def alive(mill: str = DEFAULT_MILL) -> str:
    """Key of the liveliness token."""
    return ALIVE.format(mill=check_mill(mill))


def everything(mill: str = DEFAULT_MILL) -> str:
    """Key expression matching every key of `mill`."""
    return EVERYTHING.format(mill=check_mill(mill))


def _parse_number(chunk: str) -> int | None:
    # Only canonical decimals, so "04" and "4" cannot name the same looper twice.
    return int(chunk) if _NUMBER.fullmatch(chunk) else None


def setpoint_key_looper_chunk(key: str) -> str:
    """The looper chunk of a key the setpoint wildcard matched (``x`` of ``millsim/hsm/looper/x/setpoint``)."""
    return str(key).split("/")[3]


def parse_setpoint_key(key: str, mill: str | None = None) -> int | None:
    """Return the looper number of a setpoint key, or None if `key` is not one.

    Parameters
    ----------
    key : str
        A concrete key, e.g. ``"millsim/hsm/looper/3/setpoint"``.
    mill : str, optional
        If given, keys of other mills are not setpoint keys.
    """
    parts = str(key).split("/")
    if len(parts) != 5 or parts[0] != ROOT or parts[2] != "looper" or parts[4] != "setpoint":
        return None
    if mill is not None and parts[1] != mill:
        return None
    return _parse_number(parts[3])


def parse_telemetry_key(key: str) -> TelemetryKey | None:
    """Return the parts of a looper or stand telemetry key, or None if `key` is not one."""
    parts = str(key).split("/")
    if len(parts) != 5 or parts[0] != ROOT or parts[4] != "telemetry":
        return None
    if parts[2] not in ("looper", "stand") or not _MILL_NAME.fullmatch(parts[1]):
        return None
    number = _parse_number(parts[3])
    if number is None:
        return None
    return TelemetryKey(mill=parts[1], unit=parts[2], number=number)
