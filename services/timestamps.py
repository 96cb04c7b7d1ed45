r"""Wall-clock timestamps for records and events: UTC, ISO 8601, ending in ``Z``.

>>> import re
>>> bool(re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{6}Z", utc_now()))
True
>>> bool(re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", utc_now("seconds")))
True
"""

from datetime import UTC, datetime


def utc_now(timespec: str = "microseconds") -> str:
    """Now, e.g. ``2026-12-13T18:42:07.123456Z``; ``timespec="seconds"`` (file names, coil starts) drops the
    fraction, as in ``datetime.isoformat``."""
    return datetime.now(UTC).isoformat(timespec=timespec).removesuffix("+00:00") + "Z"
