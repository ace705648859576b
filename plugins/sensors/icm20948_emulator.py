"""A register-level emulator of the suit's I2C side: ICM-20948 chips and TCA9548A multiplexers on fake
buses that answer the smbus2 ``SMBus`` methods the driver uses, with fault injection.

* :class:`Icm20948Emulator` — one chip: four register banks behind ``REG_BANK_SEL``, ``WHO_AM_I``
  = 0xEA, reset and sleep in ``PWR_MGMT_1``, the full-scale / DLPF / divider registers of bank 2, the
  ``RAW_DATA_0_RDY`` bit of ``INT_STATUS_1`` (set when a new sample is latched and ``INT_ENABLE_1``
  enables it, cleared when read) and the data registers ``ACCEL_XOUT_H…GYRO_ZOUT_L``, shadowed so that
  a burst read returns one sample. Its samples are a stream of int16 counts (typically the simulator's
  quantised output, see :class:`Stream`) latched at the stream's rate from wake-up on, on a shared
  clock. The emulator does not filter or resample: the stream already carries the simulator's DLPF and
  rate; a full scale other than the stream's is served rescaled (rounded, clipped), like a chip set to
  another range.
* :class:`Tca9548aEmulator` — the mux: one control byte (``write_byte``/``read_byte``) whose bit ``c``
  connects channel ``c``.
* :class:`EmulatedBus` — one bus with devices on it and behind mux channels; :class:`FakeSMBus` is the
  smbus2-like handle on it. No device at an address → ``OSError(EREMOTEIO)``, the error smbus2 raises
  for a NACK on Linux; two devices answering → ``OSError(EIO)``.

Faults (:class:`~hipkin_plugins.sensors.suit.FaultSpec`, per chip, each over a window of emulator time):
``nack`` (a transaction raises like a NACK, with a probability), ``no_ready`` (stuck: no new sample is
latched, data-ready never set), ``same_counts`` (stuck: data-ready keeps coming, the counts are frozen),
``disconnect`` (every transaction NACKs; when it ends the chip comes back power-cycled — registers at
their reset values, asleep — unless ``reset_on_reconnect`` is false) and ``slow`` (each transaction takes
``delay_s`` longer, spent on the clock).
"""

from __future__ import annotations

import errno
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from . import icm20948_device as dev
from .clocks import Clock, MonotonicClock
from .suit import FaultKind, FaultSpec


def nack(address: int) -> OSError:
    """What smbus2 raises when nobody acknowledges ``address`` (Linux: EREMOTEIO, "Remote I/O error")."""
    return OSError(errno.EREMOTEIO, f"{os.strerror(errno.EREMOTEIO)} (no ACK from 0x{address:02X})")


@dataclass(frozen=True, eq=False)
class Stream:
    """The samples a chip serves: ``counts`` (N, 6) int16 in the *chip* frame (accel x, y, z, gyro x,
    y, z) at ``rate_hz``, digitised at ``accel_range_g`` / ``gyro_range_dps``."""

    counts: np.ndarray
    rate_hz: float
    accel_range_g: int = 8
    gyro_range_dps: int = 500
    loop: bool = True

    def __post_init__(self) -> None:
        counts = np.asarray(self.counts)
        if counts.ndim != 2 or counts.shape[1] != 6 or counts.shape[0] == 0:
            raise ValueError(f"Stream.counts: expected shape (N >= 1, 6), found {counts.shape}")
        if not np.issubdtype(counts.dtype, np.integer) or counts.min() < dev.INT16_MIN or counts.max() > dev.INT16_MAX:
            raise ValueError("Stream.counts: expected int16 counts")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"Stream.rate_hz: expected a positive rate, found {self.rate_hz!r}")
        counts = counts.astype(np.int16)
        counts.setflags(write=False)
        object.__setattr__(self, "counts", counts)

    @classmethod
    def still(
        cls,
        accel_g: Sequence[float],
        gyro_dps: Sequence[float],
        n: int,
        rate_hz: float,
        *,
        noise_lsb: float = 0.0,
        seed: int = 0,
        accel_range_g: int = 8,
        gyro_range_dps: int = 500,
    ) -> Stream:
        """A sensor lying still: the given accel (g) and gyro (dps) in every sample, plus white noise of
        ``noise_lsb`` counts SD (a real chip's readings at rest differ from sample to sample)."""
        row = np.concatenate(
            [
                np.asarray(accel_g, dtype=float) / dev.accel_lsb_g(accel_range_g),
                np.asarray(gyro_dps, dtype=float) / dev.gyro_lsb_dps(gyro_range_dps),
            ]
        )
        noise = np.random.default_rng(seed).normal(0.0, noise_lsb, size=(n, 6))
        counts = np.clip(np.rint(row + noise), dev.INT16_MIN, dev.INT16_MAX).astype(np.int16)
        return cls(counts, rate_hz, accel_range_g, gyro_range_dps)


@dataclass
class TransactionLog:
    """What crossed a fake bus: transactions by kind and the bytes read."""

    counts: dict[str, int] = field(default_factory=dict)
    bytes_read: int = 0

    def add(self, kind: str, nbytes: int = 0) -> None:
        self.counts[kind] = self.counts.get(kind, 0) + 1
        self.bytes_read += nbytes

    @property
    def total(self) -> int:
        return sum(self.counts.values())


class Icm20948Emulator:
    """One ICM-20948 serving ``stream`` on ``clock``; ``faults`` apply from the moment it is made."""

    #: Gyro start-up after wake (datasheet: 35 ms typical); no sample is latched before.
    STARTUP_S = 0.035

    def __init__(
        self,
        stream: Stream,
        *,
        clock: Clock | None = None,
        faults: Iterable[FaultSpec] = (),
        seed: int = 0,
        name: str = "icm20948",
        who_am_i: int = dev.WHO_AM_I_VALUE,
    ) -> None:
        self.stream = stream
        self.clock: Clock = clock or MonotonicClock()
        self.faults: list[FaultSpec] = list(faults)
        self.name = name
        self.who_am_i = who_am_i
        self._rng = np.random.default_rng(seed)
        self._origin = self.clock.now()
        self._reconnects_done: set[int] = set()
        #: Stream indices of the samples served by data bursts, in order (for bit-exact checks).
        self.served: list[int] = []
        self.resets = 0
        self._power_on()

    # ------------------------------------------------------------------ state
    def _power_on(self) -> None:
        self._regs = [dict.fromkeys(range(0x80), 0) for _ in dev.BANKS]
        for register in dev.REGISTERS.values():
            self._regs[register.bank][register.address] = register.reset
        self._regs[0][dev.WHO_AM_I.address] = self.who_am_i
        self._bank = 0
        self._awake_since: float | None = None
        self._latched = -1  # stream index of the latest latched sample (before wrapping)
        self._data = np.zeros(6, dtype=np.int16)
        self._data_index = -1

    @property
    def elapsed(self) -> float:
        return self.clock.now() - self._origin

    def _active(self, kind: FaultKind) -> FaultSpec | None:
        elapsed = self.elapsed
        return next((f for f in self.faults if f.kind == kind and f.active(elapsed)), None)

    def inject(self, kind: FaultKind, *, duration_s: float | None = None, **settings: object) -> FaultSpec:
        """Start a fault now (for ``duration_s``, or until :meth:`clear`)."""
        start = self.elapsed
        fault = FaultSpec(
            kind=kind,
            start_s=start,
            end_s=None if duration_s is None else start + duration_s,
            **settings,  # type: ignore[arg-type]
        )
        self.faults.append(fault)
        return fault

    def clear(self, kind: FaultKind | None = None) -> None:
        """End the faults of ``kind`` (all kinds when None) now."""
        now = self.elapsed
        self.faults = [
            f.model_copy(update={"end_s": max(now, f.start_s + 1e-9)})
            if (kind is None or f.kind == kind) and f.active(now)
            else f
            for f in self.faults
        ]

    def _check_reconnects(self) -> None:
        elapsed = self.elapsed
        for number, fault in enumerate(self.faults):
            if (
                fault.kind == "disconnect"
                and fault.reset_on_reconnect
                and fault.end_s is not None
                and elapsed >= fault.end_s
                and number not in self._reconnects_done
            ):
                self._reconnects_done.add(number)
                self._power_on()

    def begin(self, address: int) -> None:
        """Every transaction starts here: power cycles, faults, then the latching of new samples."""
        self._check_reconnects()
        if self._active("disconnect") is not None:
            raise nack(address)
        slow = self._active("slow")
        if slow is not None:
            self.clock.sleep(slow.delay_s)
        failing = self._active("nack")
        if failing is not None and self._rng.random() < failing.probability:
            raise nack(address)
        self._latch()

    def _latch(self) -> None:
        """Latch the stream's sample of the current time (the wearer keeps walking whatever the chip does:
        the stream runs on the emulator's time since it was made), once the chip is awake and started."""
        if self._awake_since is None or self._regs[0][dev.PWR_MGMT_2.address] & 0x3F == 0x3F:
            return
        now = self.clock.now()
        if now < self._awake_since + self.STARTUP_S:
            return
        index = int(math.floor((now - self._origin) * self.stream.rate_hz + 1e-9))
        if (not self.stream.loop and index >= len(self.stream.counts)) or index <= self._latched:
            return
        if self._active("no_ready") is not None:
            return
        self._latched = index
        if self._active("same_counts") is None or self._data_index < 0:
            self._data_index = index % len(self.stream.counts)
            self._data = self._scaled(self.stream.counts[self._data_index])
        if self._regs[0][dev.INT_ENABLE_1.address] & dev.RAW_DATA_0_RDY:
            self._regs[0][dev.INT_STATUS_1.address] |= dev.RAW_DATA_0_RDY

    def _scaled(self, counts: np.ndarray) -> np.ndarray:
        """The counts at the configured full scales (identical when they are the stream's)."""
        accel = dev.decode_config(self._regs[2][dev.ACCEL_CONFIG.address], dev.ACCEL_SENSITIVITY_LSB_PER_G)
        gyro = dev.decode_config(self._regs[2][dev.GYRO_CONFIG_1.address], dev.GYRO_SENSITIVITY_LSB_PER_DPS)
        out = counts.astype(np.float64)
        factors = (
            dev.accel_lsb_g(self.stream.accel_range_g) / dev.accel_lsb_g(accel.full_scale),
            dev.gyro_lsb_dps(self.stream.gyro_range_dps) / dev.gyro_lsb_dps(gyro.full_scale),
        )
        for part, factor in zip((slice(0, 3), slice(3, 6)), factors):
            if factor != 1.0:
                out[part] = np.clip(np.rint(out[part] * factor), dev.INT16_MIN, dev.INT16_MAX)
        return out.astype(np.int16)

    # ------------------------------------------------------------------ registers
    def read_register(self, register: int) -> int:
        if register == dev.REG_BANK_SEL:
            return self._bank << dev.BANK_SHIFT
        value = self._regs[self._bank][register]
        if self._bank == 0 and register == dev.INT_STATUS_1.address:
            self._regs[0][register] = 0  # read-to-clear
        return value

    def write_register(self, register: int, value: int) -> None:
        value &= 0xFF
        if register == dev.REG_BANK_SEL:
            self._bank = (value >> dev.BANK_SHIFT) & 0x03
            return
        if self._bank == 0 and register == dev.WHO_AM_I.address:
            return  # read-only
        if self._bank == 0 and register == dev.PWR_MGMT_1.address:
            if value & dev.PWR_DEVICE_RESET:
                self.resets += 1
                self._power_on()
                return
            if value & dev.PWR_SLEEP:
                self._awake_since = None
            elif self._awake_since is None:
                self._awake_since = self.clock.now()
        self._regs[self._bank][register] = value

    def read_block(self, register: int, length: int) -> list[int]:
        out = []
        shadow = dev.encode_burst(self._data) if self._bank == 0 else b""
        data_span = range(dev.DATA_BURST_START, dev.DATA_BURST_START + dev.DATA_BURST_LENGTH)
        if self._bank == 0 and register in data_span:
            self.served.append(self._data_index)
        for offset in range(length):
            address = register + offset
            if self._bank == 0 and address in data_span:
                out.append(shadow[address - dev.DATA_BURST_START])
            else:
                out.append(self.read_register(address) if address < 0x80 else 0)
        return out

    # ------------------------------------------------------------------ what the driver set up
    def configuration(self) -> dict[str, object]:
        """The settings as the registers hold them (full scales, DLPF settings, ODRs, power, interrupts)."""
        bank2 = self._regs[2]
        accel = dev.decode_config(bank2[dev.ACCEL_CONFIG.address], dev.ACCEL_SENSITIVITY_LSB_PER_G)
        gyro = dev.decode_config(bank2[dev.GYRO_CONFIG_1.address], dev.GYRO_SENSITIVITY_LSB_PER_DPS)
        accel_div = (bank2[dev.ACCEL_SMPLRT_DIV_1.address] & 0x0F) << 8 | bank2[dev.ACCEL_SMPLRT_DIV_2.address]
        return {
            "awake": self._awake_since is not None,
            "accel_range_g": accel.full_scale,
            "gyro_range_dps": gyro.full_scale,
            "accel_dlpf_cfg": accel.dlpf_cfg,
            "gyro_dlpf_cfg": gyro.dlpf_cfg,
            "accel_odr_hz": dev.accel_odr_hz(accel_div),
            "gyro_odr_hz": dev.gyro_odr_hz(bank2[dev.GYRO_SMPLRT_DIV.address]),
            "data_ready_enabled": bool(self._regs[0][dev.INT_ENABLE_1.address] & dev.RAW_DATA_0_RDY),
        }


class Tca9548aEmulator:
    """A TCA9548A: writing byte ``b`` connects the channels whose bits are set in ``b``."""

    def __init__(self) -> None:
        self.control = 0
        self.writes = 0

    def begin(self, address: int) -> None:
        return None

    def write_byte(self, value: int) -> None:
        self.control = value & 0xFF
        self.writes += 1

    def read_byte(self) -> int:
        return self.control


class EmulatedBus:
    """One I2C bus: chips wired to it directly and behind mux channels."""

    def __init__(self, number: int = 1) -> None:
        self.number = number
        self.devices: dict[int, Icm20948Emulator] = {}
        self.muxes: dict[int, Tca9548aEmulator] = {}
        self.behind: dict[tuple[int, int], dict[int, Icm20948Emulator]] = {}
        self.log = TransactionLog()

    def attach(self, address: int, device: Icm20948Emulator, *, mux: int | None = None, channel: int = 0) -> None:
        if mux is None:
            self.devices[address] = device
            return
        self.muxes.setdefault(mux, Tca9548aEmulator())
        self.behind.setdefault((mux, channel), {})[address] = device

    def responders(self, address: int) -> list[Icm20948Emulator | Tca9548aEmulator]:
        found: list[Icm20948Emulator | Tca9548aEmulator] = []
        if address in self.devices:
            found.append(self.devices[address])
        if address in self.muxes:
            found.append(self.muxes[address])
        for (mux, channel), devices in self.behind.items():
            if self.muxes[mux].control >> channel & 1 and address in devices:
                found.append(devices[address])
        return found

    def route(self, address: int) -> Icm20948Emulator | Tca9548aEmulator:
        found = self.responders(address)
        if not found:
            raise nack(address)
        if len(found) > 1:
            raise OSError(errno.EIO, f"{len(found)} devices answered at 0x{address:02X} on emulated bus {self.number}")
        found[0].begin(address)
        return found[0]


class FakeSMBus:
    """The smbus2 ``SMBus`` methods the driver uses, on an :class:`EmulatedBus`."""

    def __init__(self, bus: EmulatedBus) -> None:
        self.bus = bus
        self.closed = False

    def _chip(self, address: int) -> Icm20948Emulator:
        self._check_open()
        device = self.bus.route(address)
        if not isinstance(device, Icm20948Emulator):
            raise OSError(errno.EIO, f"0x{address:02X} is a mux: it has no registers")
        return device

    def _mux(self, address: int) -> Tca9548aEmulator:
        self._check_open()
        device = self.bus.route(address)
        if not isinstance(device, Tca9548aEmulator):
            raise OSError(errno.EIO, f"0x{address:02X} takes register transactions, not a bare byte")
        return device

    def _check_open(self) -> None:
        if self.closed:
            raise OSError(errno.EBADF, f"emulated bus {self.bus.number} is closed")

    def read_byte_data(self, i2c_addr: int, register: int, force: bool | None = None) -> int:
        value = self._chip(i2c_addr).read_register(register)
        self.bus.log.add("read_byte_data", 1)
        return value

    def write_byte_data(self, i2c_addr: int, register: int, value: int, force: bool | None = None) -> None:
        self._chip(i2c_addr).write_register(register, value)
        self.bus.log.add("write_byte_data")

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int, force: bool | None = None) -> list[int]:
        if not 1 <= length <= 32:
            raise ValueError(f"read_i2c_block_data: length must be 1…32, found {length}")
        out = self._chip(i2c_addr).read_block(register, length)
        self.bus.log.add("read_i2c_block_data", length)
        return out

    def write_byte(self, i2c_addr: int, value: int, force: bool | None = None) -> None:
        self._mux(i2c_addr).write_byte(value)
        self.bus.log.add("write_byte")

    def read_byte(self, i2c_addr: int, force: bool | None = None) -> int:
        value = self._mux(i2c_addr).read_byte()
        self.bus.log.add("read_byte", 1)
        return value

    def close(self) -> None:
        self.closed = True

    def __enter__(self) -> FakeSMBus:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()


__all__ = [
    "EmulatedBus",
    "FakeSMBus",
    "Icm20948Emulator",
    "Stream",
    "Tca9548aEmulator",
    "TransactionLog",
    "nack",
]
