"""The suit layout: which ICM-20948 sits where, on which bus, address and mux channel, with which
settings — read from a TOML file (see ``examples/suit.toml`` and ``docs/suit.md``).

::

    rate_hz = 50.0                  # samples per second the source delivers
    [[sensor]]
    placement = "pelvis"            # a segment of hipkin_core.conventions.SEGMENTS
    bus = 1                         # /dev/i2c-1
    address = 0x68                  # 0x68 (AD0 low) or 0x69 (AD0 high)
    mux = { address = 0x70, channel = 0 }   # optional TCA9548A channel
    axis_map = ["x", "y", "z"]      # chip axis giving segment x, y, z (signed)

Every error names the file and the field (``suit.toml: sensor[2].address: ...``), what was found and
what was expected.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from pydantic import ValidationError as PydanticValidationError

from hipkin_core.containers import SensorPlacement
from hipkin_core.conventions import SEGMENTS
from hipkin_core.errors import ValidationError
from hipkin_core.tomlfile import load_model, parse_model

from . import icm20948_device as dev

_STRICT = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)


class MuxChannel(BaseModel):
    """A TCA9548A channel in front of a sensor."""

    model_config = _STRICT

    address: int = Field(description="the mux's I2C address, 0x70…0x77")
    channel: int = Field(ge=0, lt=dev.MUX_CHANNELS, description="channel 0…7")

    @field_validator("address")
    @classmethod
    def _mux_address(cls, value: int) -> int:
        if value not in dev.MUX_ADDRESSES:
            raise ValueError(f"expected a TCA9548A address 0x70…0x77, found {_hex(value)}")
        return value


class SensorConfig(BaseModel):
    """One sensor of the suit: where it is strapped, how to reach it and how to set it up."""

    model_config = _STRICT

    placement: str = Field(description="segment the sensor is strapped to")
    bus: int = Field(ge=0, description="I2C bus number (/dev/i2c-N)")
    address: int = Field(description="0x68 or 0x69")
    mux: MuxChannel | None = None
    axis_map: tuple[str, str, str] = ("x", "y", "z")
    location: str = ""
    accel_range_g: int = 8
    gyro_range_dps: int = 500
    accel_dlpf_hz: float = dev.ACCEL_DLPF_3DB_HZ[dev.DEFAULT_DLPF_CFG]
    gyro_dlpf_hz: float = dev.GYRO_DLPF_3DB_HZ[dev.DEFAULT_DLPF_CFG]

    @field_validator("placement")
    @classmethod
    def _segment(cls, value: str) -> str:
        if value not in SEGMENTS:
            raise ValueError(f"expected one of {list(SEGMENTS)}, found {value!r}")
        return value

    @field_validator("address")
    @classmethod
    def _address(cls, value: int) -> int:
        if value not in dev.I2C_ADDRESSES:
            raise ValueError(f"expected 0x68 or 0x69 (the ICM-20948's two addresses), found {_hex(value)}")
        return value

    @field_validator("axis_map")
    @classmethod
    def _axis_map(cls, value: tuple[str, str, str]) -> tuple[str, str, str]:
        try:  # the core's one rule for a signed permutation
            SensorPlacement(segment="pelvis", axis_map=value)
        except PydanticValidationError as error:
            raise ValueError(str(error.errors()[0]["msg"]).removeprefix("Value error, ")) from None
        return value

    @field_validator("accel_range_g")
    @classmethod
    def _accel_range(cls, value: int) -> int:
        if value not in dev.ACCEL_FS_SEL:
            raise ValueError(f"expected one of {sorted(dev.ACCEL_FS_SEL)} (±g), found {value!r}")
        return value

    @field_validator("gyro_range_dps")
    @classmethod
    def _gyro_range(cls, value: int) -> int:
        if value not in dev.GYRO_FS_SEL:
            raise ValueError(f"expected one of {sorted(dev.GYRO_FS_SEL)} (±dps), found {value!r}")
        return value

    @field_validator("accel_dlpf_hz")
    @classmethod
    def _accel_dlpf(cls, value: float) -> float:
        dev.dlpf_cfg_for(value, dev.ACCEL_DLPF_3DB_HZ)
        return value

    @field_validator("gyro_dlpf_hz")
    @classmethod
    def _gyro_dlpf(cls, value: float) -> float:
        dev.dlpf_cfg_for(value, dev.GYRO_DLPF_3DB_HZ, dev.GYRO_DIVIDER_DLPF_CFGS)
        return value

    @property
    def accel_dlpf_cfg(self) -> int:
        return dev.dlpf_cfg_for(self.accel_dlpf_hz, dev.ACCEL_DLPF_3DB_HZ)

    @property
    def gyro_dlpf_cfg(self) -> int:
        return dev.dlpf_cfg_for(self.gyro_dlpf_hz, dev.GYRO_DLPF_3DB_HZ, dev.GYRO_DIVIDER_DLPF_CFGS)

    def describe(self) -> str:
        """``'left_thigh' (bus 1, address 0x69, mux 0x70 channel 1)``, for messages."""
        where = f"bus {self.bus}, address {_hex(self.address)}"
        if self.mux is not None:
            where += f", mux {_hex(self.mux.address)} channel {self.mux.channel}"
        return f"{self.placement!r} ({where})"

    def placement_record(self) -> SensorPlacement:
        """The :class:`~hipkin_core.containers.SensorPlacement` of this sensor."""
        return SensorPlacement(
            segment=self.placement,
            location=self.location,
            axis_map=self.axis_map,
            accel_range_g=float(self.accel_range_g),
            gyro_range_dps=float(self.gyro_range_dps),
        )


class CalibrationConfig(BaseModel):
    """Gyro-bias calibration at standstill."""

    model_config = _STRICT

    seconds: float = Field(default=5.0, gt=0, description="how long to stand still")
    on_start: bool = Field(default=False, description="calibrate when the source opens")
    max_gyro_sd_dps: float = Field(default=0.5, gt=0, description="refuse above this gyro SD (any axis)")
    max_accel_sd_mg: float = Field(default=20.0, gt=0, description="refuse above this accel SD (any axis)")
    min_valid_fraction: float = Field(default=0.8, gt=0, le=1)


class HealthConfig(BaseModel):
    """What the source does about failing sensors."""

    model_config = _STRICT

    attempts: int = Field(default=3, ge=1, description="tries per transaction within a sample's deadline")
    lost_after_s: float = Field(default=1.0, gt=0, description="bad reads for this long: the sensor is lost")
    reinit_interval_s: float = Field(default=0.5, gt=0, description="time between re-initialisation tries")
    stuck_after: int = Field(default=1, ge=1, description="this many repeated identical bursts: stale")
    startup_s: float = Field(default=0.05, ge=0, description="wait after wake-up before data are trusted")


FaultKind = Literal["nack", "no_ready", "same_counts", "disconnect", "slow"]


class FaultSpec(BaseModel):
    """A fault the emulator injects into one sensor between ``start_s`` and ``end_s`` (emulator clock,
    seconds since it started; ``end_s`` None: never ends)."""

    model_config = _STRICT

    sensor: str | None = Field(default=None, description="the placement of the faulty sensor")
    kind: FaultKind
    start_s: float = Field(default=0.0, ge=0)
    end_s: float | None = None
    probability: float = Field(default=1.0, gt=0, le=1, description="nack: chance per transaction")
    delay_s: float = Field(default=0.005, ge=0, description="slow: added to each transaction")
    reset_on_reconnect: bool = Field(default=True, description="disconnect: the chip comes back power-cycled")

    @field_validator("sensor")
    @classmethod
    def _segment(cls, value: str | None) -> str | None:
        if value is not None and value not in SEGMENTS:
            raise ValueError(f"expected one of {list(SEGMENTS)}, found {value!r}")
        return value

    @model_validator(mode="after")
    def _window(self) -> FaultSpec:
        if self.end_s is not None and self.end_s <= self.start_s:
            raise ValueError(f"end_s ({self.end_s}) must be after start_s ({self.start_s})")
        return self

    def active(self, elapsed: float) -> bool:
        return elapsed >= self.start_s and (self.end_s is None or elapsed < self.end_s)


class EmulatorConfig(BaseModel):
    """The walk the emulated suit serves (a simulated subject) and the faults it injects."""

    model_config = _STRICT

    subject: int = Field(default=1, ge=1)
    gait: Literal["AB", "SK"] = "AB"
    protocol: str = "validation"
    seed: int = 0
    loop: bool = Field(default=True, description="start the walk over at its end")
    faults: tuple[FaultSpec, ...] = Field(default=(), alias="fault")

    @field_validator("faults")
    @classmethod
    def _named(cls, faults: tuple[FaultSpec, ...]) -> tuple[FaultSpec, ...]:
        for index, fault in enumerate(faults):
            if fault.sensor is None:
                raise ValueError(f"fault[{index}]: expected sensor = one of {list(SEGMENTS)}, found none")
        return faults


class SuitConfig(BaseModel):
    """The whole suit: the delivered rate, the chip's own output data rate and the sensors."""

    model_config = _STRICT

    rate_hz: float = Field(default=50.0, gt=0, description="samples per second the source delivers")
    chip_rate_hz: float | None = Field(
        default=None, gt=0, description="the chips' minimum output data rate (default: twice rate_hz)"
    )
    backend: Literal["smbus2", "emulator"] = "smbus2"
    sensors: tuple[SensorConfig, ...] = Field(alias="sensor")
    calibration: CalibrationConfig = CalibrationConfig()
    health: HealthConfig = HealthConfig()
    emulator: EmulatorConfig = EmulatorConfig()

    @model_validator(mode="after")
    def _layout(self) -> SuitConfig:
        placements = [s.placement for s in self.sensors]
        if sorted(placements) != sorted(SEGMENTS):
            raise ValueError(f"expected one sensor for each of {list(SEGMENTS)}, found placements {placements}")
        odr = self.odr_floor_hz
        if odr < self.rate_hz or odr > dev.GYRO_BASE_RATE_HZ:
            raise ValueError(
                f"chip_rate_hz: expected between rate_hz ({self.rate_hz:g}) and {dev.GYRO_BASE_RATE_HZ:g} Hz, "
                f"found {odr:g} Hz"
            )
        for index, sensor in enumerate(self.sensors):
            for name in ("accel_dlpf_hz", "gyro_dlpf_hz"):
                if getattr(sensor, name) >= self.rate_hz / 2:
                    raise ValueError(
                        f"sensor[{index}].{name}: {getattr(sensor, name):g} Hz is not below the Nyquist frequency "
                        f"{self.rate_hz / 2:g} Hz of rate_hz {self.rate_hz:g}: the samples would alias"
                    )
        _check_paths(self.sensors)
        return self

    @property
    def odr_floor_hz(self) -> float:
        return 2.0 * self.rate_hz if self.chip_rate_hz is None else self.chip_rate_hz

    @property
    def gyro_divider(self) -> int:
        return dev.gyro_divider_for(self.odr_floor_hz)

    @property
    def accel_divider(self) -> int:
        return dev.accel_divider_for(self.odr_floor_hz)

    def sensors_in_order(self) -> tuple[SensorConfig, ...]:
        """The sensors in :data:`~hipkin_core.conventions.SEGMENTS` order (the channel order)."""
        by_placement = {s.placement: s for s in self.sensors}
        return tuple(by_placement[segment] for segment in SEGMENTS)


def _check_paths(sensors: tuple[SensorConfig, ...]) -> None:
    """No two sensors answer the same transaction: on one bus, a sensor outside any mux is seen whatever
    channel is open, and two sensors behind the same mux channel share that channel's wire."""
    for index, sensor in enumerate(sensors):
        for earlier, other in enumerate(sensors[:index]):
            if (sensor.bus, sensor.address) != (other.bus, other.address):
                continue
            if sensor.mux is None or other.mux is None or sensor.mux == other.mux:
                raise ValueError(
                    f"sensor[{index}] {sensor.describe()} and sensor[{earlier}] {other.describe()} would both answer "
                    f"at address {_hex(sensor.address)}: put them on different buses, addresses or mux channels"
                )


def _hex(value: object) -> str:
    return f"0x{value:02X}" if isinstance(value, int) and not isinstance(value, bool) else repr(value)


def parse_suit(document: Mapping[str, Any], *, origin: str = "suit") -> SuitConfig:
    """A :class:`SuitConfig` from a parsed document; errors start with ``origin`` (a file name)."""
    return parse_model(SuitConfig, document, origin=origin, root="suit")


def load_suit(path: str | os.PathLike) -> SuitConfig:
    """Read and validate a suit TOML file; every error names the file and the field."""
    return load_model(SuitConfig, path, what="suit file", root="suit")


def as_suit(suit: SuitConfig | Mapping[str, Any] | str | os.PathLike) -> SuitConfig:
    """A suit from a :class:`SuitConfig`, a mapping (the TOML's content) or a TOML file path."""
    if isinstance(suit, SuitConfig):
        return suit
    if isinstance(suit, Mapping):
        return parse_suit(suit)
    if isinstance(suit, (str, os.PathLike)):
        return load_suit(suit)
    raise ValidationError(f"suit: expected a TOML file path, a mapping or a SuitConfig, found {type(suit).__name__}")


__all__ = [
    "CalibrationConfig",
    "EmulatorConfig",
    "FaultSpec",
    "HealthConfig",
    "MuxChannel",
    "SensorConfig",
    "SuitConfig",
    "as_suit",
    "load_suit",
    "parse_suit",
]
