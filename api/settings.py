"""Service settings (pydantic-settings, environment variables prefixed ``PLANAR_``).

Settings are never built at import time: :func:`load_settings` builds them when
the app is created (``create_app()`` without arguments), and tests pass their
own :class:`Settings` to :func:`api.main.create_app`.

Precedence, highest first: keyword arguments, environment variables
(``PLANAR_DATABASE_URL``, ``PLANAR_API_TOKEN``, ``PLANAR_TOKENS`` as JSON, ...),
then the settings file named by ``PLANAR_SETTINGS_FILE`` (TOML or JSON).
"""

from __future__ import annotations

import os
from enum import StrEnum
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field, SecretStr, field_validator
from pydantic_settings import (
    BaseSettings,
    JsonConfigSettingsSource,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    TomlConfigSettingsSource,
)

from hw_adapter.addresses import parse_controller_url

__all__ = ["Scope", "Settings", "TokenConfig", "load_settings"]

MIB = 1024 * 1024


class Scope(StrEnum):
    """What a token may do."""

    READ = "read"
    """Read the robot, plans and trajectories; kinematics; validate uploaded plans."""
    PLAN = "plan"
    """Create and delete plans."""
    EXECUTE = "execute"
    """Send plans to the controller (through the hardware adapter)."""


class TokenConfig(BaseModel):
    """One API token and what it may do."""

    name: str = Field(description="Who holds the token (appears in logs, never the token).")
    token: SecretStr = Field(description="The bearer token; at least 16 characters.")
    scopes: list[Scope] = Field(default_factory=lambda: [Scope.READ])

    @field_validator("token")
    @classmethod
    def _long_enough(cls, v: SecretStr) -> SecretStr:
        return _long_enough_token(v)


TOKEN_MIN_CHARS = 16
"""The shortest token accepted (``PLANAR_API_TOKEN`` and every ``PLANAR_TOKENS`` entry)."""


def _long_enough_token(v: SecretStr) -> SecretStr:
    if len(v.get_secret_value()) < TOKEN_MIN_CHARS:
        raise ValueError(f"a token needs at least {TOKEN_MIN_CHARS} characters")
    return v


class Settings(BaseSettings):
    """Everything the service can be told; every field is ``PLANAR_<NAME>`` in the environment."""

    model_config = SettingsConfigDict(env_prefix="PLANAR_", extra="forbid")

    database_url: str = Field(
        "sqlite:///planar-robot.sqlite3",
        description="SQLAlchemy URL of the plan store: sqlite:///FILE or "
        "postgresql+psycopg://user:password@host/db.",
    )
    run_migrations: bool = Field(True, description="Apply Alembic migrations at start.")
    api_token: SecretStr | None = Field(
        None, description="One token with every scope (PLANAR_API_TOKEN); at least 16 characters."
    )
    tokens: list[TokenConfig] = Field(
        default_factory=list, description="Scoped tokens (PLANAR_TOKENS as a JSON list)."
    )
    planning_processes: int = Field(2, ge=1, le=64, description="Worker processes that plan.")
    queue_size: int = Field(
        16, ge=0, le=10_000, description="Plans that may wait for a worker; beyond: 429."
    )
    plan_time_budget_s: float = Field(
        30.0, gt=0, le=3600, description="Longest a plan may take before it fails, s."
    )
    retry_after_s: int = Field(2, ge=1, le=3600, description="Retry-After sent with a 429, s.")
    lease_s: float = Field(
        15.0,
        gt=0,
        description="A queued or running plan whose instance has not renewed its lease "
        "for this long (the instance died) is taken over by another instance, s.",
    )
    max_body_bytes: int = Field(MIB, ge=1024, description="Largest request body, bytes.")
    max_plan_upload_bytes: int = Field(
        128 * MIB,
        ge=1024,
        description="Largest body of POST /v1/plans/validate, bytes: a plan document takes "
        "about 0.9 kB per sample, so the default holds about 140,000 samples (a plan of over "
        "two minutes at 1 kHz); a stored plan is validated by id without an upload.",
    )
    max_waypoints: int = Field(10_000, ge=2, description="Most waypoints in one plan request.")
    max_trajectory_samples: int = Field(
        2_000_000, ge=2, description="Most samples one trajectory response may hold."
    )
    max_trajectory_bytes: int = Field(
        64 * MIB,
        ge=65536,
        description="Largest trajectory response, bytes (by the encoding's bound per row: "
        "1140 for JSON, 1100 for CSV, 352 for NumPy).",
    )
    plan_cache_ttl_s: float = Field(
        1.0,
        ge=0,
        le=3600,
        description="A finished plan's summary is answered from memory for this long, s; "
        "a plan deleted through another server process may be answered until then "
        "(0: always read the store).",
    )
    plan_cache_entries: int = Field(
        4096, ge=0, description="Most finished plans whose summary is kept in memory."
    )
    robot_variant: str = Field("revolute_at_motor", description="Joint order of the robot.")
    planner: str = Field(
        "api.planning.jobs:run_plan",
        description="Import path module:function of the planning job run in the workers "
        "(tests substitute a fast fake).",
    )
    controller: str = Field(
        "mock",
        description="Where executions run, a controller URL (docs/hw_adapter.md): 'mock' "
        "(the simulator, in a child process of the adapter; 'sim' is the same); three "
        "line-protocol controllers as comma-separated tcp://host:port or serial:///dev/ttyX "
        "addresses (one per "
        "motor, in motor order); or CiA 402 drives on a CAN bus, "
        "canopen://<python-can interface>/<channel>?nodes=1,2,3[&bitrate=1000000]"
        "[&mode=ip|csp][&rate_hz=250][&counts_per_m=1e7][&simulate=1] (ip, buffered, by default).",
    )
    execution_mode: Literal["buffered", "live"] = Field(
        "buffered",
        description="How set-points reach the controllers: 'buffered' (time-stamped, queued "
        "lookahead_s ahead on the controllers' clocks: host stalls up to buffered_watchdog_s "
        "change nothing) or 'live' (one per 1 ms cycle, for controllers without a queue).",
    )
    lookahead_s: float = Field(
        0.35, gt=0, le=5.0, description="Buffered mode: how far ahead set-points are queued, s."
    )
    buffered_watchdog_s: float = Field(
        0.3,
        gt=0,
        le=5.0,
        description="Controller watchdog in buffered mode, s: the longest host stall ridden "
        "through; shorter than lookahead_s, so that a motion whose host died stops before "
        "the queues run dry.",
    )
    controller_watchdog_s: float = Field(
        0.02, gt=0, le=1.0, description="Controller watchdog in live mode, s."
    )
    feedback_timeout_s: float = Field(
        0.05, gt=0, le=5.0, description="Host watchdog: longest wait for feedback, s."
    )
    realtime_priority: int = Field(
        50,
        ge=0,
        le=99,
        description="SCHED_FIFO priority of the adapter's real-time loop (its other threads "
        "run one below); 0: ordinary scheduling. Where the process may not "
        "have it (not root, no CAP_SYS_NICE) the adapter logs so once and runs without.",
    )
    adapter_socket: str | None = Field(
        None,
        description="Unix socket of the adapter process (the real-time loop); by default one "
        "per controller, store and robot, in a folder only this user may enter.",
    )
    adapter_linger_s: float | None = Field(
        30.0,
        ge=0,
        description="An adapter process no service process is connected to exits after this "
        "long with nothing moving, s (None: never). 'planar-robot serve' stops its own at exit.",
    )
    execution_sample_rate_hz: float = Field(
        100.0, gt=0, le=1000.0, description="Set-points and feedback are stored at most this often."
    )
    start_method: str = Field(
        "spawn", pattern="^(spawn|forkserver|fork)$", description="multiprocessing start method."
    )

    @field_validator("api_token")
    @classmethod
    def _api_token_long_enough(cls, v: SecretStr | None) -> SecretStr | None:
        return None if v is None else _long_enough_token(v)

    @field_validator("controller")
    @classmethod
    def _controller(cls, v: str) -> str:
        parse_controller_url(v)  # the grammar of hw_adapter.addresses, bus load included
        return v


def load_settings(path: str | os.PathLike[str] | None = None, **overrides: Any) -> Settings:
    """Settings from keyword overrides, the environment, and a TOML or JSON file.

    Parameters
    ----------
    path : path-like, optional
        Settings file; ``PLANAR_SETTINGS_FILE`` when omitted; none when neither is set.
    **overrides
        Values that win over everything else.
    """
    path = path or os.environ.get("PLANAR_SETTINGS_FILE") or None
    if path is None:
        return Settings(**overrides)
    file = Path(path)
    if not file.is_file():
        raise FileNotFoundError(f"settings file {file} does not exist")

    class _FromFile(Settings):
        @classmethod
        def settings_customise_sources(
            cls,
            settings_cls: type[BaseSettings],
            init_settings: PydanticBaseSettingsSource,
            env_settings: PydanticBaseSettingsSource,
            dotenv_settings: PydanticBaseSettingsSource,
            file_secret_settings: PydanticBaseSettingsSource,
        ) -> tuple[PydanticBaseSettingsSource, ...]:
            source: PydanticBaseSettingsSource
            if file.suffix == ".json":
                source = JsonConfigSettingsSource(settings_cls, json_file=file)
            else:
                source = TomlConfigSettingsSource(settings_cls, toml_file=file)
            return (init_settings, env_settings, source)

    loaded = _FromFile(**overrides)
    return Settings.model_construct(**{k: getattr(loaded, k) for k in Settings.model_fields})
