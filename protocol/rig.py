"""Rig configuration: channels, calibration, q source, valve lines (one file per rig)."""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from protocol.constants import N_SENSORS, N_VALVE_LINES, SAMPLE_RATE_HZ

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SensorChannel(_Section):
    """One differential pressure channel: p_rel = gain_pa_per_v (v - offset_v - wind_off_zero_v)."""

    physical_channel: str = Field(min_length=1, description="e.g. Dev1/ai0")
    gain_pa_per_v: FiniteFloat
    offset_v: FiniteFloat = 0.0
    wind_off_zero_v: FiniteFloat = Field(0.0, description="voltage read wind-off, taken before a campaign")
    min_v: FiniteFloat = -10.0
    max_v: FiniteFloat = 10.0

    @field_validator("gain_pa_per_v")
    @classmethod
    def _gain_nonzero(cls, value: float) -> float:
        if value == 0.0:
            raise ValueError("gain_pa_per_v is 0; give the sensor's sensitivity in Pa per volt")
        return value

    @model_validator(mode="after")
    def _range_ordered(self) -> SensorChannel:
        if not self.min_v < self.max_v:
            raise ValueError(f"min_v ({self.min_v}) must be below max_v ({self.max_v})")
        return self


class QSource(_Section):
    """Dynamic pressure: a configured value, or a Pitot channel averaged per evaluation."""

    kind: Literal["constant", "pitot"] = "constant"
    q_pa: FiniteFloat | None = Field(137.8, gt=0, description="q for kind=constant (0.5 rho U^2)")
    pitot: SensorChannel | None = None

    @model_validator(mode="after")
    def _consistent(self) -> QSource:
        if self.kind == "constant" and self.q_pa is None:
            raise ValueError("q.kind = 'constant' needs q.q_pa (Pa); or set q.kind = 'pitot' with q.pitot")
        if self.kind == "pitot" and self.pitot is None:
            raise ValueError("q.kind = 'pitot' needs a q.pitot channel; or set q.kind = 'constant'")
        return self


class AuxiliaryChannel(_Section):
    """A channel recorded with the traces (reservoir pressure P0, balance, temperature)."""

    name: str = Field(min_length=1, pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")
    physical_channel: str = Field(min_length=1)
    role: Literal["reservoir_pressure", "balance", "temperature", "other"] = "other"
    gain_per_v: FiniteFloat = 1.0
    offset_v: FiniteFloat = 0.0
    unit: str = "V"
    min_v: FiniteFloat = -10.0
    max_v: FiniteFloat = 10.0


def _default_sensors() -> list[SensorChannel]:
    return [SensorChannel(physical_channel=f"Dev1/ai{i}", gain_pa_per_v=100.0) for i in range(N_SENSORS)]


def _default_lines() -> list[str]:
    return [f"Dev1/port0/line{i}" for i in range(N_VALVE_LINES)]


class RigConfig(_Section):
    """One rig: what the loop reads and drives, and how volts become Cp."""

    name: str = "ahmed-body"
    device: str = "Dev1"
    sample_rate_hz: int = Field(SAMPLE_RATE_HZ, gt=0, le=100_000)
    sensors: list[SensorChannel] = Field(default_factory=_default_sensors)
    q: QSource = Field(default_factory=QSource)
    p_a_pa: FiniteFloat = Field(101325.0, gt=0, description="ambient (reference) pressure")
    sensor_reference: Literal["ambient", "absolute"] = Field(
        "ambient", description="ambient: sensors read p - p_a; absolute: sensors read p"
    )
    auxiliary: list[AuxiliaryChannel] = Field(default_factory=list)
    valve_lines: list[str] = Field(default_factory=_default_lines)

    @field_validator("sensors")
    @classmethod
    def _sixteen_sensors(cls, value: list[SensorChannel]) -> list[SensorChannel]:
        if len(value) != N_SENSORS:
            raise ValueError(
                f"{len(value)} sensors configured; the rig has {N_SENSORS} base-pressure taps, "
                f"list all {N_SENSORS} in tap order"
            )
        return value

    @field_validator("valve_lines")
    @classmethod
    def _four_lines(cls, value: list[str]) -> list[str]:
        if len(value) != N_VALVE_LINES:
            raise ValueError(
                f"{len(value)} valve lines configured; give {N_VALVE_LINES} "
                "(top, bottom, left, right), e.g. Dev1/port0/line0..3"
            )
        if len(set(value)) != len(value):
            raise ValueError("valve_lines repeats a line; each edge needs its own digital line")
        return value

    @model_validator(mode="after")
    def _unique_channels(self) -> RigConfig:
        names = [s.physical_channel for s in self.sensors] + [a.physical_channel for a in self.auxiliary]
        if self.q.pitot is not None:
            names.append(self.q.pitot.physical_channel)
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"physical channels used twice: {duplicates}; each signal needs its own channel")
        aux_names = [a.name for a in self.auxiliary]
        if len(set(aux_names)) != len(aux_names):
            raise ValueError("auxiliary channel names repeat; give each a unique name")
        return self

    @property
    def n_analog(self) -> int:
        """Analog channels read per sample: sensors, then Pitot (if any), then auxiliaries."""
        return len(self.sensors) + (1 if self.q.pitot is not None else 0) + len(self.auxiliary)

    def auxiliary_index(self, role: str) -> int | None:
        """Index in the analog read buffer of the first auxiliary channel with ``role``."""
        base = len(self.sensors) + (1 if self.q.pitot is not None else 0)
        for i, aux in enumerate(self.auxiliary):
            if aux.role == role:
                return base + i
        return None

    def cp_calibration(self, q_pa: float) -> tuple[list[float], list[float]]:
        """Per-sensor (scale, bias) so that Cp_i = scale_i * v_i + bias_i at dynamic pressure q."""
        if not (math.isfinite(q_pa) and q_pa > 0):
            raise ValueError(f"dynamic pressure q = {q_pa!r} Pa; it must be a positive number")
        reference = self.p_a_pa if self.sensor_reference == "absolute" else 0.0
        scale = [s.gain_pa_per_v / q_pa for s in self.sensors]
        bias = [
            (-s.gain_pa_per_v * (s.offset_v + s.wind_off_zero_v) - reference) / q_pa for s in self.sensors
        ]
        return scale, bias

    def volts_for_cp(self, cp: float, sensor: int, q_pa: float) -> float:
        """Inverse calibration: the voltage sensor ``sensor`` reads for ``cp`` (simulated DAQ)."""
        scale, bias = self.cp_calibration(q_pa)
        return (cp - bias[sensor]) / scale[sensor]

    def calibration_hash(self) -> str:
        """Hash of everything that maps volts to Cp; stored with every result."""
        payload = {
            "sensors": [s.model_dump() for s in self.sensors],
            "q": self.q.model_dump(),
            "p_a_pa": self.p_a_pa,
            "sensor_reference": self.sensor_reference,
        }
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]

    @classmethod
    def from_toml(cls, path: str | Path) -> RigConfig:
        """Load and validate a rig file; errors name the key and what to change."""
        with open(path, "rb") as handle:
            data = tomllib.load(handle)
        return cls.model_validate(data)
