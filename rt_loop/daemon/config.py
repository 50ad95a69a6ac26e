"""The loop's configuration: ``LoopConfig`` (the ``[loop]`` section) and how it is loaded.

Priority (CONVENTIONS.md section 4): command-line flags > ``LGPC_LOOP__*`` environment
variables > the TOML file's ``[loop]`` table > defaults. Unknown keys are errors; other
top-level tables of a shared TOML file (``[learner]``, ...) belong to other processes.
docs/loop.md lists every key.
"""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Any, Literal
from urllib.parse import urlsplit

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from pydantic_settings import (
    BaseSettings,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    TomlConfigSettingsSource,
)

from protocol.constants import N_FEEDBACK_SENSORS, N_SENSORS
from rt_loop.daemon.miss_policy import MissPolicy

DEFAULT_ENDPOINT = "tcp://127.0.0.1:5560"
REST_S_HARDWARE = 6.0
REST_S_SIM = 1.0


class LoopConfig(BaseModel):
    """Every setting of ``lgpc loop``; durations in seconds, limits checked before the DAQ opens."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    endpoint: str = Field(
        default=DEFAULT_ENDPOINT, description="ZeroMQ ROUTER bind address; port * picks a free one"
    )
    curve_secret_key_file: Path | None = Field(
        default=None, description="zmq certificate (zmq.auth) enabling CURVE"
    )
    curve_allowed_clients_dir: Path | None = Field(
        default=None,
        description="folder of client public keys (NAME.key from lgpc keys): only they get answers",
    )
    daq: Literal["sim", "nidaqmx"] = "sim"
    rig_file: Path | None = Field(default=None, description="RigConfig TOML; None uses the default rig")
    paced: bool = Field(
        default=True, description="False: the simulated plant runs as fast as it can (--unpaced)"
    )
    realtime: bool = Field(default=True, description="try SCHED_FIFO, affinity, mlockall, timer slack")
    rt_priority: int = Field(default=80, ge=1, le=99)
    cpu: int | None = Field(default=None, ge=0, description="CPU to pin the loop to; None: the last one")
    mlock: bool = True
    freeze_gc: bool = Field(default=True, description="freeze and disable gc after warm-up (paced clocks)")
    timer_slack_ns: int = Field(default=1, ge=1, le=50_000_000)
    sleep_margin_us: float = Field(default=100.0, ge=0, le=10_000)
    handle_slack_us: float = Field(
        default=250.0,
        ge=0,
        le=10_000,
        description="handle a message only with this much time left before the next deadline",
    )
    rest_s: float | None = Field(
        default=None, ge=0, le=600, description="valves-OFF rest before each evaluation (maximum)"
    )
    rest_p0_recovered: float | None = Field(
        default=None,
        description="end the rest early once the reservoir_pressure auxiliary reads at least this (its unit)",
    )
    settle_s: float = Field(default=0.5, ge=0, le=3600)
    window_s: float = Field(default=10.0, gt=0, le=86_400)
    min_baseline_window_s: float = Field(default=10.0, gt=0, le=86_400)
    max_window_s: float = Field(default=600.0, gt=0, le=86_400)
    queue_depth: int = Field(default=4, ge=2, le=64)
    max_instructions: int = Field(default=256, ge=1, le=4096)
    max_message_bytes: int = Field(default=1 << 20, ge=4096, le=1 << 28)
    feedback_sensors: list[int] = Field(
        default_factory=lambda: list(range(1, N_FEEDBACK_SENSORS + 1)),
        description="1-based taps a law may read (the others count in J only)",
    )
    heartbeat_interval_s: float = Field(default=0.5, gt=0, le=60)
    lease_timeout_s: float = Field(default=5.0, gt=0, le=3600)
    resend_interval_s: float = Field(default=2.0, gt=0, le=3600)
    spool_dir: Path = Field(
        default=Path("~/.local/state/lgpc/spool"), validate_default=True, description="unacknowledged results"
    )
    trace_dir: Path = Field(default=Path("~/.local/state/lgpc/traces"), validate_default=True)
    max_missed_per_1e4_ticks: float = Field(
        default=50.0,
        ge=0,
        le=10_000,
        description="more missed deadlines than this per 10^4 window ticks: result invalid",
    )
    max_late_run_ticks: int = Field(
        default=40,
        ge=0,
        description="a run of more consecutive missed deadlines than this in the window: result invalid",
    )
    max_missed_per_window: int | None = Field(
        default=None,
        ge=0,
        description="set: more missed deadlines than this voids a window; the two keys above are then unused",
    )
    fault_missed_per_window: int = Field(default=200, ge=0, description="more than this in one window: FAULT")
    fault_invalid_in_row: int = Field(
        default=3,
        ge=1,
        description="results in a row with a bad sensor (non-finite, saturated), late samples or DAQ errors",
    )
    fault_daq_errors: int = Field(
        default=10, ge=0, description="more DAQ read errors than this in one job: FAULT"
    )
    watchdog_missed_per_s: int = Field(
        default=20, ge=0, description="WATCHDOG=1 only while the last second missed at most this"
    )
    sim_seed: int = Field(default=0, ge=0, description="seed of the simulated plant's noise")
    sim_plant_file: Path | None = Field(
        default=None, description="TOML with a [plant] table (sim_plant configuration)"
    )
    sim_variant: str = Field(default="default", description="named plant variant from sim_plant_file")
    sim_multi_input: bool = Field(default=True, description="simulated plant with 4 independent edges")
    companion_keep_warm_ms: float = Field(
        default=5.0,
        ge=0,
        le=10_000,
        description="idle companion re-runs the evaluate path this often (0: never) so requests run warm",
    )
    fused_sim: bool = Field(
        default=True, description="plant step and kernel as one numba call (simulated DAQ)"
    )
    shutdown_timeout_s: float = Field(
        default=5.0,
        gt=0,
        le=300,
        description="graceful shutdown deadline, then a hard kill (keep below TimeoutStopSec)",
    )
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    ready_file: Path | None = Field(
        default=None, description="written with the bound endpoint once the loop is ready"
    )

    @field_validator("feedback_sensors")
    @classmethod
    def _taps_exist(cls, value: list[int]) -> list[int]:
        bad = [t for t in value if not 1 <= t <= N_SENSORS]
        if bad:
            raise ValueError(f"feedback_sensors {bad} are not taps; use numbers 1..{N_SENSORS}")
        return sorted(set(value))

    @field_validator("spool_dir", "trace_dir")
    @classmethod
    def _expand(cls, value: Path) -> Path:
        return value.expanduser()

    @model_validator(mode="after")
    def _consistent(self) -> LoopConfig:
        if self.min_baseline_window_s > self.max_window_s:
            raise ValueError(
                f"min_baseline_window_s ({self.min_baseline_window_s}) exceeds "
                f"max_window_s ({self.max_window_s})"
            )
        if self.window_s > self.max_window_s:
            raise ValueError(f"window_s ({self.window_s}) exceeds max_window_s ({self.max_window_s})")
        if not self.paced and self.daq != "sim":
            raise ValueError(
                "paced = false (--unpaced) needs daq = 'sim'; the hardware clock cannot run faster"
            )
        if self.curve_secret_key_file is None and not endpoint_is_loopback(self.endpoint):
            raise ValueError(
                f"endpoint {self.endpoint!r} is not loopback; binding elsewhere needs CURVE: "
                "set curve_secret_key_file to a zmq certificate (zmq.auth.create_certificates)"
            )
        if self.curve_allowed_clients_dir is not None:
            if self.curve_secret_key_file is None:
                raise ValueError(
                    "curve_allowed_clients_dir needs curve_secret_key_file (the loop's own CURVE key)"
                )
            from rt_loop.daemon.curve_auth import allowed_client_keys

            allowed_client_keys(self.curve_allowed_clients_dir)
        return self

    @property
    def miss_policy(self) -> MissPolicy:
        """The missed-deadline rule of these keys (``max_missed_per_window`` overrides the other two)."""
        return MissPolicy(self.max_missed_per_1e4_ticks, self.max_late_run_ticks, self.max_missed_per_window)

    @property
    def effective_rest_s(self) -> float:
        """The configured rest, or 6 s on the rig and 1 s in simulation."""
        if self.rest_s is not None:
            return self.rest_s
        return REST_S_SIM if self.daq == "sim" else REST_S_HARDWARE


def endpoint_is_loopback(endpoint: str) -> bool:
    """True for ipc://, inproc:// and tcp:// on 127.0.0.0/8, ::1 or localhost."""
    parts = urlsplit(endpoint)
    if parts.scheme in ("ipc", "inproc"):
        return True
    if parts.scheme != "tcp":
        return False
    host = (parts.netloc.rsplit(":", 1)[0] if ":" in parts.netloc else parts.netloc).strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class LoopSettings(BaseSettings):
    """The loop process's settings: the ``[loop]`` section from flags, environment and TOML."""

    model_config = SettingsConfigDict(env_prefix="LGPC_", env_nested_delimiter="__", extra="ignore")

    loop: LoopConfig = Field(default_factory=lambda: LoopConfig.model_validate({}))


def load_loop_config(toml_file: Path | None = None, overrides: dict[str, Any] | None = None) -> LoopConfig:
    """Merge flags (``overrides``), ``LGPC_LOOP__*`` variables and ``toml_file``'s ``[loop]`` table."""
    if toml_file is not None and not Path(toml_file).is_file():
        raise FileNotFoundError(f"configuration file {toml_file} does not exist")

    class _Settings(LoopSettings):
        model_config = SettingsConfigDict(toml_file=toml_file)

        @classmethod
        def settings_customise_sources(
            cls,
            settings_cls: type[BaseSettings],
            init_settings: PydanticBaseSettingsSource,
            env_settings: PydanticBaseSettingsSource,
            dotenv_settings: PydanticBaseSettingsSource,
            file_secret_settings: PydanticBaseSettingsSource,
        ) -> tuple[PydanticBaseSettingsSource, ...]:
            sources: tuple[PydanticBaseSettingsSource, ...] = (init_settings, env_settings)
            if toml_file is not None:
                sources += (TomlConfigSettingsSource(settings_cls),)
            return sources

    init: dict[str, Any] = {"loop": overrides} if overrides else {}
    return _Settings(**init).loop


__all__ = ["DEFAULT_ENDPOINT", "LoopConfig", "LoopSettings", "endpoint_is_loopback", "load_loop_config"]
