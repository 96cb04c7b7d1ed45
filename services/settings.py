"""The settings of ``millsim serve``: embedded defaults, overridden by ``MILLSIM_*`` environment, then by flags.

Every field carries its unit in its name. A bad value is refused with one line naming the field,
the value and the reason (``SettingsError``), before anything is started.

Examples
--------
>>> Settings(port=0, telemetry_rate_hz=250).record_every
4
"""

import json
import os
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, SecretStr, ValidationError, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from millsim.control.base import CONTROLLERS
from millsim.errors import MillsimError
from millsim.sim.slots import MAX_DELAY_PERIODS
from services.bus.zenoh_bus import DEFAULT_LISTEN
from services.shipped import DEFAULT_SCHEDULE

LIVE_CONTROL_PERIOD_S = 1e-3  # the live mill samples its controllers at the paper's 1 kHz
# the live mill's controller unless told otherwise: the best design stable with a period of computation delay at
# every looper of every shipped schedule (README, "Which controller the live mill runs")
LIVE_CONTROLLER = "ismc-h2hinf"


class SettingsError(MillsimError):
    """A setting that cannot be used (bad flag, environment variable or combination)."""


def _split_endpoints(value: Any) -> Any:
    """``a,b`` or a JSON list from the environment; a list from flags."""
    if isinstance(value, str):
        text = value.strip()
        if text.startswith("["):
            return json.loads(text)
        return [part.strip() for part in text.split(",") if part.strip()]
    return value


Endpoints = Annotated[list[str] | None, NoDecode]


def _default_workers() -> int:
    # one core stays with the live mill's pacing and telemetry threads
    return max(1, (os.cpu_count() or 2) - 1)


class Settings(BaseSettings):
    """Everything ``millsim serve`` needs; ``MILLSIM_<FIELD>`` in the environment sets a field."""

    model_config = SettingsConfigDict(env_prefix="MILLSIM_", extra="ignore", frozen=True)

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    zenoh_mode: Literal["peer", "client", "router"] | None = None  # default: client with connect, else peer
    zenoh_listen: Endpoints = None  # default: the bus's DEFAULT_LISTEN for a peer, none for a client
    zenoh_connect: Endpoints = None
    zenoh_config: Path | None = None
    mill: str = Field("hsm", pattern=r"^[A-Za-z0-9_\-]+$")
    schedule: Path = DEFAULT_SCHEDULE
    controller: str = LIVE_CONTROLLER
    archive_dir: Path = Path("runs")
    live_archive: bool = True
    live_archive_rate_hz: float = Field(100.0, gt=0, le=1000)
    live_archive_segment_s: float = Field(900.0, ge=1.0)  # one live archive file per this much rolling
    live_archive_keep_mb: float = Field(10240.0, gt=0)  # the oldest live archives go beyond this total
    telemetry_rate_hz: float = Field(100.0, gt=0, le=1000)
    telemetry_queue_size: int = Field(20000, ge=100)
    block_s: float = Field(0.005, ge=LIVE_CONTROL_PERIOD_S, le=0.1)
    # the command computed from the sample at period k acts on the actuators from k + this
    control_delay_periods: int = Field(0, ge=0, le=MAX_DELAY_PERIODS)
    workers: int = Field(default_factory=_default_workers, ge=1, le=64)
    max_queued_runs: int = Field(64, ge=1, le=4000)
    max_run_sim_s: float = Field(3600.0, gt=0)
    max_sweep_sim_s: float = Field(1e6, gt=0)  # members x controllers x duration of one sweep, simulated seconds
    max_body_bytes: int = Field(1024 * 1024, ge=1024)
    coil_design_timeout_s: float = Field(120.0, gt=0, le=3600)  # a coil change synthesizing longer is cancelled
    api_token: SecretStr | None = None
    console_rate_hz: float = Field(50.0, gt=0, le=1000)  # frames a second to each browser of the console
    console_queue_frames: int = Field(64, ge=1, le=10000)  # per browser; a stalled one loses its oldest frames
    foxglove_listen: str | None = Field(None, pattern=r"^[^\s:]+:\d{1,5}$")  # HOST:PORT; None: no Foxglove server
    reports_dir: Path = Path("reports")  # GET /reports/latest serves the newest regression report under it

    @field_validator("zenoh_listen", "zenoh_connect", mode="before")
    @classmethod
    def _endpoints(cls, value):
        return _split_endpoints(value)

    @field_validator("controller")
    @classmethod
    def _controller(cls, value: str) -> str:
        if value not in CONTROLLERS:
            raise ValueError(f"unknown controller '{value}'; expected one of {', '.join(CONTROLLERS)}")
        return value

    @field_validator("foxglove_listen")
    @classmethod
    def _foxglove_port(cls, value: str | None) -> str | None:
        if value is not None and not 0 <= int(value.rpartition(":")[2]) <= 65535:
            raise ValueError("the port must be in 0..65535 (HOST:PORT, e.g. 127.0.0.1:8765)")
        return value

    @field_validator("api_token")
    @classmethod
    def _token(cls, value: SecretStr | None) -> SecretStr | None:
        return None if value is None or not value.get_secret_value() else value

    @model_validator(mode="after")
    def _rates(self):
        for name in ("telemetry_rate_hz", "live_archive_rate_hz"):
            _periods_per_sample(getattr(self, name), name)
        if self.zenoh_resolved_mode == "client" and not self.zenoh_connect and self.zenoh_config is None:
            raise ValueError("zenoh_mode=client needs zenoh_connect (the router to talk to)")
        return self

    @property
    def record_every(self) -> int:
        """Control periods per telemetry sample."""
        return _periods_per_sample(self.telemetry_rate_hz, "telemetry_rate_hz")

    @property
    def block_periods(self) -> int:
        """Control periods the live mill advances per block, between commands."""
        return max(1, round(self.block_s / LIVE_CONTROL_PERIOD_S))

    @property
    def zenoh_resolved_mode(self) -> str:
        if self.zenoh_mode is not None:
            return self.zenoh_mode
        return "client" if self.zenoh_connect else "peer"

    @property
    def zenoh_resolved_listen(self) -> list[str] | None:
        """Listen endpoints to ask for; None leaves them to the config file."""
        if self.zenoh_listen is not None:
            return list(self.zenoh_listen)
        if self.zenoh_config is not None:
            return None
        return [] if self.zenoh_resolved_mode == "client" else list(DEFAULT_LISTEN)

    @property
    def foxglove_address(self) -> tuple[str, int] | None:
        """``(host, port)`` of the Foxglove WebSocket server, or None when it is off."""
        if self.foxglove_listen is None:
            return None
        host, _, port = self.foxglove_listen.rpartition(":")
        return host, int(port)

    def token(self) -> str | None:
        return None if self.api_token is None else self.api_token.get_secret_value()


def _periods_per_sample(rate_hz: float, name: str) -> int:
    periods = 1.0 / (rate_hz * LIVE_CONTROL_PERIOD_S)
    whole = round(periods)
    if whole < 1 or abs(periods - whole) > 1e-6 * periods:
        raise ValueError(f"{name}={rate_hz:g} is not 1 kHz divided by a whole number (1000, 500, 250, 200, 100, ...)")
    return whole


SERVE_FLAGS = (
    "host",
    "port",
    "zenoh_listen",
    "zenoh_connect",
    "zenoh_config",
    "mill",
    "schedule",
    "archive_dir",
    "telemetry_rate_hz",
    "foxglove_listen",
    "reports_dir",
    "control_delay_periods",
)


def load_settings(**overrides) -> Settings:
    """Settings from the environment with ``overrides`` (flags) on top; one-line SettingsError if refused."""
    given = {k: v for k, v in overrides.items() if v is not None}
    try:
        return Settings(**given)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(x) for x in err["loc"]) or "settings"
        value = err.get("input")
        shown = f"={value!r}" if field != "settings" and not isinstance(value, dict) else ""
        raise SettingsError(f"setting {field}{shown}: {err['msg'].removeprefix('Value error, ')}") from None


def settings_from_args(args) -> Settings:
    """Settings for the ``serve`` subcommand's parsed flags (absent flags are None)."""
    return load_settings(**{name: getattr(args, name, None) for name in SERVE_FLAGS})
