"""One description of the TDK InvenSense ICM-20948, shared by the I2C driver, the register-level emulator
and the simulator's device model (:class:`~hipkin_plugins.sensors.simulator.imu.Icm20948Model`).

Nothing here talks to a bus: it is the register map, the bit layouts, the full-scale and sensitivity
tables, the digital low-pass filter (DLPF) tables, the output-data-rate (ODR) formulas and the
conversions between the chip's int16 counts and SI units.

Sources
-------
TDK InvenSense *ICM-20948 datasheet* DS-000189 rev. 1.3 (register map, section 7-8; sensitivity
tables 1 and 2; DLPF tables 16 and 18), cross-checked against public drivers (Pimoroni's
``icm20948-python``, Adafruit's CircuitPython ``adafruit_icm20x`` and SparkFun's ICM-20948 libraries);
see ``upstream-facts.md`` §4. Facts only; no driver code is reused.

Where public drivers disagree
-----------------------------
* **Gyro base rate.** The datasheet's ``GYRO_SMPLRT_DIV`` description reads "ODR is computed as
  follows: 1.1 kHz/(1+GYRO_SMPLRT_DIV[7:0])", and ``ACCEL_SMPLRT_DIV_2`` "1.125 kHz/(1+
  ACCEL_SMPLRT_DIV[11:0])". Adafruit and SparkFun (which quotes the datasheet sentence) use 1100 Hz for
  the gyro; Pimoroni's ``set_gyro_sample_rate`` uses 1125 Hz for both. **We follow the datasheet:**
  :data:`GYRO_BASE_RATE_HZ` = 1100 Hz, :data:`ACCEL_BASE_RATE_HZ` = 1125 Hz.
* **Divider effective only with the DLPF on.** The datasheet notes that ``GYRO_SMPLRT_DIV`` is only
  effective when ``GYRO_FCHOICE = 1`` and ``0 < GYRO_DLPFCFG < 7``; with the filter bypassed the gyro runs
  at its internal 9 kHz. :func:`gyro_config_1` therefore refuses a gyro DLPF setting outside 1…6 (an
  accelerometer setting of 0…7 is accepted; 0 and 1 are both 246 Hz).
* **Default address.** Pimoroni's board defaults to 0x68 (AD0 low); Adafruit's and SparkFun's to 0x69
  (AD0 high). The chip answers at one of :data:`I2C_ADDRESSES`, so one bus carries at most two.

DLPF bandwidths are the datasheet's 3 dB figures as transcribed by public drivers (*secondary*, see
the simulator's docstring); the noise bandwidths are listed for the gyro only because that is all the
transcriptions give.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

# --------------------------------------------------------------------------------------- register map

WHO_AM_I_VALUE = 0xEA
#: The two addresses the chip answers at (AD0 low / high).
I2C_ADDRESSES: tuple[int, int] = (0x68, 0x69)
#: TCA9548A I2C multiplexer addresses (A2…A0 strapped).
MUX_ADDRESSES: tuple[int, ...] = tuple(range(0x70, 0x78))
MUX_CHANNELS = 8

#: ``REG_BANK_SEL`` sits at 0x7F in every bank; the bank number goes in bits 5:4.
REG_BANK_SEL = 0x7F
BANK_SHIFT = 4
BANKS = (0, 1, 2, 3)


@dataclass(frozen=True)
class Register:
    """A register: its user bank and address, the name the datasheet gives it and its reset value."""

    name: str
    bank: int
    address: int
    reset: int = 0x00


# Bank 0
WHO_AM_I = Register("WHO_AM_I", 0, 0x00, WHO_AM_I_VALUE)
USER_CTRL = Register("USER_CTRL", 0, 0x03)
LP_CONFIG = Register("LP_CONFIG", 0, 0x05, 0x40)
PWR_MGMT_1 = Register("PWR_MGMT_1", 0, 0x06, 0x41)  # reset: asleep, clock auto-select
PWR_MGMT_2 = Register("PWR_MGMT_2", 0, 0x07)
INT_PIN_CFG = Register("INT_PIN_CFG", 0, 0x0F)
INT_ENABLE = Register("INT_ENABLE", 0, 0x10)
INT_ENABLE_1 = Register("INT_ENABLE_1", 0, 0x11)
INT_STATUS = Register("INT_STATUS", 0, 0x19)
INT_STATUS_1 = Register("INT_STATUS_1", 0, 0x1A)  # read-to-clear
ACCEL_XOUT_H = Register("ACCEL_XOUT_H", 0, 0x2D)
GYRO_XOUT_H = Register("GYRO_XOUT_H", 0, 0x33)
TEMP_OUT_H = Register("TEMP_OUT_H", 0, 0x39)
# Bank 2
GYRO_SMPLRT_DIV = Register("GYRO_SMPLRT_DIV", 2, 0x00)
GYRO_CONFIG_1 = Register("GYRO_CONFIG_1", 2, 0x01, 0x01)
GYRO_CONFIG_2 = Register("GYRO_CONFIG_2", 2, 0x02)
ODR_ALIGN_EN = Register("ODR_ALIGN_EN", 2, 0x09)
ACCEL_SMPLRT_DIV_1 = Register("ACCEL_SMPLRT_DIV_1", 2, 0x10)  # bits 11:8 of the divider
ACCEL_SMPLRT_DIV_2 = Register("ACCEL_SMPLRT_DIV_2", 2, 0x11)  # bits 7:0
ACCEL_CONFIG = Register("ACCEL_CONFIG", 2, 0x14, 0x01)
ACCEL_CONFIG_2 = Register("ACCEL_CONFIG_2", 2, 0x15)

#: Every register the driver or the emulator knows, by name.
REGISTERS: dict[str, Register] = {
    r.name: r
    for r in (
        WHO_AM_I,
        USER_CTRL,
        LP_CONFIG,
        PWR_MGMT_1,
        PWR_MGMT_2,
        INT_PIN_CFG,
        INT_ENABLE,
        INT_ENABLE_1,
        INT_STATUS,
        INT_STATUS_1,
        GYRO_SMPLRT_DIV,
        GYRO_CONFIG_1,
        GYRO_CONFIG_2,
        ODR_ALIGN_EN,
        ACCEL_SMPLRT_DIV_1,
        ACCEL_SMPLRT_DIV_2,
        ACCEL_CONFIG,
        ACCEL_CONFIG_2,
    )
}

# PWR_MGMT_1 bits
PWR_DEVICE_RESET = 0x80
PWR_SLEEP = 0x40
PWR_LP_EN = 0x20
PWR_CLKSEL_AUTO = 0x01
#: PWR_MGMT_2 = 0: every accelerometer and gyroscope axis on.
PWR_ALL_AXES_ON = 0x00
#: INT_ENABLE_1 / INT_STATUS_1 bit 0: RAW_DATA_0_RDY ("raw data from all sensors updated").
RAW_DATA_0_RDY = 0x01

#: ACCEL_XOUT_H … GYRO_ZOUT_L: accel x, y, z then gyro x, y, z, big-endian int16, one burst.
DATA_BURST_START = ACCEL_XOUT_H.address
DATA_BURST_LENGTH = 12

# --------------------------------------------------------------------------------------- scales

#: Standard gravity, the "g" of the LSB/g scale factors (m/s²).
STANDARD_GRAVITY = 9.80665

#: Datasheet table 2: accelerometer full scale (±g) → sensitivity (LSB/g), by ``ACCEL_FS_SEL`` order.
ACCEL_SENSITIVITY_LSB_PER_G: dict[int, float] = {2: 16384.0, 4: 8192.0, 8: 4096.0, 16: 2048.0}
#: Datasheet table 1: gyroscope full scale (±dps) → sensitivity (LSB/dps), by ``GYRO_FS_SEL`` order.
GYRO_SENSITIVITY_LSB_PER_DPS: dict[int, float] = {250: 131.0, 500: 65.5, 1000: 32.8, 2000: 16.4}
ACCEL_FS_SEL: dict[int, int] = {g: code for code, g in enumerate(ACCEL_SENSITIVITY_LSB_PER_G)}
GYRO_FS_SEL: dict[int, int] = {dps: code for code, dps in enumerate(GYRO_SENSITIVITY_LSB_PER_DPS)}

INT16_MIN, INT16_MAX = -32768, 32767

# --------------------------------------------------------------------------------------- DLPF

#: 3 dB bandwidths (Hz) of the gyro DLPF by ``GYRO_DLPFCFG`` (with ``GYRO_FCHOICE = 1``).
GYRO_DLPF_3DB_HZ: dict[int, float] = {0: 196.6, 1: 151.8, 2: 119.5, 3: 51.2, 4: 23.9, 5: 11.6, 6: 5.7, 7: 361.4}
#: Noise bandwidths (Hz) of the gyro DLPF by ``GYRO_DLPFCFG``.
GYRO_DLPF_NBW_HZ: dict[int, float] = {0: 229.8, 1: 187.6, 2: 154.3, 3: 73.3, 4: 35.9, 5: 17.8, 6: 8.9, 7: 376.5}
#: 3 dB bandwidths (Hz) of the accel DLPF by ``ACCEL_DLPFCFG`` (0 and 1 are both 246 Hz).
ACCEL_DLPF_3DB_HZ: dict[int, float] = {0: 246.0, 1: 246.0, 2: 111.4, 3: 50.4, 4: 23.9, 5: 11.5, 6: 5.7, 7: 473.0}
#: DLPFCFG settings for which the gyro sample-rate divider is effective (see the module docstring).
GYRO_DIVIDER_DLPF_CFGS: tuple[int, ...] = (1, 2, 3, 4, 5, 6)
#: The default for 50 Hz output: the widest setting whose 3 dB point is below the 25 Hz Nyquist.
DEFAULT_DLPF_CFG = 4

# --------------------------------------------------------------------------------------- rates

GYRO_BASE_RATE_HZ = 1100.0  # datasheet; Pimoroni uses 1125 (see the module docstring)
ACCEL_BASE_RATE_HZ = 1125.0
GYRO_DIV_MAX = 0xFF  # 8 bits
ACCEL_DIV_MAX = 0xFFF  # 12 bits


def gyro_odr_hz(divider: int) -> float:
    """Gyro output data rate for ``GYRO_SMPLRT_DIV = divider``: 1100 / (1 + divider) Hz."""
    return GYRO_BASE_RATE_HZ / (1 + _in_range("GYRO_SMPLRT_DIV", divider, GYRO_DIV_MAX))


def accel_odr_hz(divider: int) -> float:
    """Accel output data rate for ``ACCEL_SMPLRT_DIV = divider`` (12 bits): 1125 / (1 + divider) Hz."""
    return ACCEL_BASE_RATE_HZ / (1 + _in_range("ACCEL_SMPLRT_DIV", divider, ACCEL_DIV_MAX))


def divider_for(base_hz: float, at_least_hz: float, maximum: int) -> int:
    """The largest divider whose ODR ``base / (1 + div)`` is still at least ``at_least_hz``."""
    if not (math.isfinite(at_least_hz) and 0 < at_least_hz <= base_hz):
        raise ValueError(f"output data rate: expected a rate in (0, {base_hz:g}] Hz, found {at_least_hz!r}")
    return min(maximum, int(math.floor(base_hz / at_least_hz + 1e-9)) - 1)


def gyro_divider_for(at_least_hz: float) -> int:
    return divider_for(GYRO_BASE_RATE_HZ, at_least_hz, GYRO_DIV_MAX)


def accel_divider_for(at_least_hz: float) -> int:
    return divider_for(ACCEL_BASE_RATE_HZ, at_least_hz, ACCEL_DIV_MAX)


def accel_divider_bytes(divider: int) -> tuple[int, int]:
    """``(ACCEL_SMPLRT_DIV_1, ACCEL_SMPLRT_DIV_2)``: the 12-bit divider, big-endian."""
    divider = _in_range("ACCEL_SMPLRT_DIV", divider, ACCEL_DIV_MAX)
    return (divider >> 8) & 0x0F, divider & 0xFF


# --------------------------------------------------------------------------------------- config bytes


def _in_range(name: str, value: int, maximum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value <= maximum:
        raise ValueError(f"{name}: expected an integer in 0…{maximum}, found {value!r}")
    return int(value)


def _config_byte(dlpf_cfg: int | None, fs_code: int) -> int:
    """``[5:3] DLPFCFG, [2:1] FS_SEL, [0] FCHOICE`` (FCHOICE = 1 enables the DLPF; None bypasses it)."""
    if dlpf_cfg is None:
        return fs_code << 1
    return (_in_range("DLPFCFG", dlpf_cfg, 7) << 3) | (fs_code << 1) | 0x01


def gyro_config_1(range_dps: int, dlpf_cfg: int) -> int:
    """The ``GYRO_CONFIG_1`` byte for a full scale and a DLPF setting (1…6, so the divider applies)."""
    if range_dps not in GYRO_FS_SEL:
        raise ValueError(f"gyro full scale: expected one of {sorted(GYRO_FS_SEL)} dps, found {range_dps!r}")
    if dlpf_cfg not in GYRO_DIVIDER_DLPF_CFGS:
        raise ValueError(
            f"GYRO_DLPFCFG: expected one of {list(GYRO_DIVIDER_DLPF_CFGS)} (the sample-rate divider is only "
            f"effective with the DLPF on and 0 < DLPFCFG < 7), found {dlpf_cfg!r}"
        )
    return _config_byte(dlpf_cfg, GYRO_FS_SEL[range_dps])


def accel_config(range_g: int, dlpf_cfg: int) -> int:
    """The ``ACCEL_CONFIG`` byte for a full scale and a DLPF setting (0…7, FCHOICE = 1)."""
    if range_g not in ACCEL_FS_SEL:
        raise ValueError(f"accel full scale: expected one of {sorted(ACCEL_FS_SEL)} g, found {range_g!r}")
    return _config_byte(dlpf_cfg, ACCEL_FS_SEL[range_g])


@dataclass(frozen=True)
class DecodedConfig:
    """What a ``GYRO_CONFIG_1`` / ``ACCEL_CONFIG`` byte says: full scale, DLPF setting (None: bypassed)."""

    full_scale: int
    dlpf_cfg: int | None


def decode_config(value: int, table: Mapping[int, float]) -> DecodedConfig:
    """Decode a config byte against a sensitivity table (its keys in FS_SEL order)."""
    scales = list(table)
    fs_code = (value >> 1) & 0x03
    dlpf = (value >> 3) & 0x07 if value & 0x01 else None
    return DecodedConfig(scales[fs_code], dlpf)


def dlpf_cfg_for(bandwidth_hz: float, table: Mapping[int, float], allowed: tuple[int, ...] | None = None) -> int:
    """The DLPFCFG setting whose 3 dB bandwidth is ``bandwidth_hz`` (exactly a value of ``table``)."""
    options = {cfg: hz for cfg, hz in table.items() if allowed is None or cfg in allowed}
    for cfg, hz in options.items():
        if math.isclose(hz, float(bandwidth_hz), rel_tol=0, abs_tol=1e-6):
            return cfg
    raise ValueError(f"DLPF bandwidth: expected one of {sorted(set(options.values()))} Hz, found {bandwidth_hz!r}")


# --------------------------------------------------------------------------------------- conversions


def accel_lsb_g(range_g: int) -> float:
    """One accelerometer LSB in g."""
    return 1.0 / ACCEL_SENSITIVITY_LSB_PER_G[range_g]


def gyro_lsb_dps(range_dps: int) -> float:
    """One gyroscope LSB in dps."""
    return 1.0 / GYRO_SENSITIVITY_LSB_PER_DPS[range_dps]


def accel_counts_to_si(counts: np.ndarray, range_g: int) -> np.ndarray:
    """Accelerometer counts → m/s² (``counts · LSB_g · g``, the simulator's exact order of operations)."""
    return (np.asarray(counts, dtype=np.float64) * accel_lsb_g(range_g)) * STANDARD_GRAVITY


def gyro_counts_to_si(counts: np.ndarray, range_dps: int) -> np.ndarray:
    """Gyroscope counts → rad/s (``radians(counts · LSB_dps)``, the simulator's exact order of operations)."""
    return np.radians(np.asarray(counts, dtype=np.float64) * gyro_lsb_dps(range_dps))


def _exact_counts(values: np.ndarray, what: str) -> np.ndarray:
    counts = np.rint(values)
    off_grid = np.abs(values - counts)
    if off_grid.size and float(off_grid.max()) > 1e-6:
        raise ValueError(
            f"{what}: values are not on the chip's LSB grid (up to {float(off_grid.max()):.3g} LSB off); "
            "expected quantised output (Icm20948Model with quantize=True)"
        )
    if counts.size and (counts.min() < INT16_MIN or counts.max() > INT16_MAX):
        raise ValueError(f"{what}: counts outside int16 ({counts.min():.0f}…{counts.max():.0f})")
    return counts.astype(np.int16)


def accel_si_to_counts(values: np.ndarray, range_g: int) -> np.ndarray:
    """The int16 counts behind quantised accelerometer values in m/s² (exact inverse of the above)."""
    return _exact_counts(np.asarray(values, dtype=np.float64) / STANDARD_GRAVITY / accel_lsb_g(range_g), "accel")


def gyro_si_to_counts(values: np.ndarray, range_dps: int) -> np.ndarray:
    """The int16 counts behind quantised gyroscope values in rad/s (exact inverse of the above)."""
    return _exact_counts(np.degrees(np.asarray(values, dtype=np.float64)) / gyro_lsb_dps(range_dps), "gyro")


def digitise(values: np.ndarray, full_scale: float, lsb: float, *, clip: bool, quantize: bool) -> np.ndarray:
    """What the chip's ADC makes of ``values`` (units of ``full_scale``): clip at ± full scale, round to
    the LSB, clamp to int16. Returns values (not counts) in the same units."""
    if clip:
        values = np.clip(values, -full_scale, full_scale)
    if quantize:
        values = np.clip(np.rint(values / lsb), INT16_MIN, INT16_MAX) * lsb
    return values


def decode_burst(data: bytes | bytearray | list[int]) -> np.ndarray:
    """The 12-byte data burst → (6,) int16 counts: accel x, y, z, gyro x, y, z."""
    raw = bytes(data)
    if len(raw) != DATA_BURST_LENGTH:
        raise ValueError(f"data burst: expected {DATA_BURST_LENGTH} bytes, found {len(raw)}")
    return np.frombuffer(raw, dtype=">i2").astype(np.int16)


def encode_burst(counts: np.ndarray) -> bytes:
    """(6,) int16 counts → the 12 bytes the chip serves from ``ACCEL_XOUT_H`` (big-endian)."""
    counts = np.asarray(counts)
    if counts.shape != (6,):
        raise ValueError(f"data burst: expected 6 counts, found shape {counts.shape}")
    return counts.astype(">i2").tobytes()


__all__ = [
    "ACCEL_BASE_RATE_HZ",
    "ACCEL_DLPF_3DB_HZ",
    "ACCEL_SENSITIVITY_LSB_PER_G",
    "DATA_BURST_LENGTH",
    "DATA_BURST_START",
    "DEFAULT_DLPF_CFG",
    "GYRO_BASE_RATE_HZ",
    "GYRO_DLPF_3DB_HZ",
    "GYRO_SENSITIVITY_LSB_PER_DPS",
    "I2C_ADDRESSES",
    "MUX_ADDRESSES",
    "REGISTERS",
    "STANDARD_GRAVITY",
    "WHO_AM_I_VALUE",
    "Register",
    "accel_config",
    "accel_counts_to_si",
    "accel_odr_hz",
    "accel_si_to_counts",
    "decode_burst",
    "decode_config",
    "digitise",
    "encode_burst",
    "gyro_config_1",
    "gyro_counts_to_si",
    "gyro_odr_hz",
    "gyro_si_to_counts",
]
