"""The suit's sensor source: three ICM-20948 IMUs over I2C (smbus2), one sample of all three at a time.

Layers:

* :class:`BusHandle` — one opened bus (``/dev/i2c-N``) shared by the sensors on it; it remembers which
  TCA9548A channel is open so that switching costs one ``write_byte`` only when the channel changes.
* :class:`Icm20948` — one chip: register-bank switching (cached), ``WHO_AM_I``, reset and wake, the
  full-scale / DLPF / sample-rate-divider configuration (read back and verified), the data-ready bit
  and the 12-byte data burst, conversion to SI and the axis remap to the segment frame.
* :class:`Icm20948Source` — the :class:`~hipkin_core.stages.SensorSource` of a whole suit (see
  :mod:`hipkin_plugins.sensors.suit`): :meth:`~Icm20948Source.read_sample` reads every sensor once, now,
  retrying I2C errors until the sample's deadline; :meth:`~Icm20948Source.samples` paces itself at
  ``rate_hz`` on absolute deadlines; per-sensor health, lost-sensor reports and re-initialisation;
  gyro-bias calibration at standstill.

Sampling contract (what the real-time loop relies on)
-----------------------------------------------------
``read_sample(deadline)`` never sleeps to pace itself. It returns ``ImuSample(time, values)``: ``time``
is the source's clock (``time.monotonic`` on hardware) when the read began, ``values`` the 18 channels
of :data:`~hipkin_core.conventions.IMU_CHANNELS` in m/s² and rad/s, in each segment's frame. A sensor
whose read failed (I2C error after the retries the deadline allows), whose data-ready bit was clear
(no new sample since the last read) or whose burst repeated the previous one byte for byte
(``health.stuck_after`` times; a frozen chip) gives **NaN in its six channels** — an old value is never
passed on as new. :meth:`~Icm20948Source.health` tells each sensor's record; a sensor bad for
``health.lost_after_s`` is reported (a :class:`SensorLostWarning` and an event) and re-initialised, step by
step over later samples so that no sample waits for a reset, until it delivers again.
"""

from __future__ import annotations

import math
import os
import warnings
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Protocol

import numpy as np

from hipkin_core.containers import ImuRecording, ImuSample, SensorPlacement
from hipkin_core.conventions import IMU_CHANNELS
from hipkin_core.errors import HipkinError, ValidationError
from hipkin_core.stages import SensorSource

from . import icm20948_device as dev
from .clocks import Clock, MonotonicClock
from .suit import MuxChannel, SensorConfig, SuitConfig, as_suit


class SMBusLike(Protocol):
    """The smbus2 ``SMBus`` methods the driver uses (the emulator's :class:`FakeSMBus` has them too)."""

    def read_byte_data(self, i2c_addr: int, register: int) -> int: ...

    def write_byte_data(self, i2c_addr: int, register: int, value: int) -> None: ...

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int) -> list[int]: ...

    def write_byte(self, i2c_addr: int, value: int) -> None: ...

    def close(self) -> None: ...


class SensorError(HipkinError):
    """A sensor of the suit cannot be used (absent, another chip, refused configuration)."""


class CalibrationError(HipkinError):
    """The gyro-bias calibration was refused (the suit moved, or too few valid samples)."""


class SensorLostWarning(UserWarning):
    """A sensor has delivered no fresh sample for ``health.lost_after_s``."""


class SensorRecoveredWarning(UserWarning):
    """A lost sensor delivers again (after re-initialisation)."""


def open_smbus(number: int) -> SMBusLike:
    """``smbus2.SMBus(number)``; smbus2 is imported here, so nothing needs it until hardware is opened."""
    try:
        from smbus2 import SMBus
    except ImportError:
        raise SensorError(
            "the icm20948 sensor source needs the smbus2 package to reach /dev/i2c-*; install the runtime extra "
            "(pip install 'hipkin[runtime]'), or use the sensor 'icm20948-emulated' to run without hardware"
        ) from None
    try:
        return SMBus(number)
    except OSError as error:
        raise SensorError(
            f"cannot open I2C bus {number} (/dev/i2c-{number}): {error}; is I2C enabled (raspi-config) and is the "
            "user in the i2c group?"
        ) from None


# ------------------------------------------------------------------------------------------ bus + chip


class BusHandle:
    """One opened bus and the state of the multiplexers on it."""

    def __init__(self, number: int, smbus: SMBusLike) -> None:
        self.number = number
        self.smbus = smbus
        self._mux_state: dict[int, int | None] = {}  # mux address → control byte written (None: unknown)

    def select(self, mux: MuxChannel | None) -> None:
        """Open ``mux``'s channel (closing channels other muxes on this bus left open)."""
        if mux is None:
            return
        wanted = 1 << mux.channel
        for address, state in self._mux_state.items():
            if address != mux.address and state != 0:
                self._write_mux(address, 0)
        if self._mux_state.get(mux.address) != wanted:
            self._write_mux(mux.address, wanted)

    def _write_mux(self, address: int, value: int) -> None:
        self._mux_state[address] = None
        self.smbus.write_byte(address, value)
        self._mux_state[address] = value

    def forget(self) -> None:
        """After an error nobody knows what the muxes hold: the next select writes them again."""
        self._mux_state = dict.fromkeys(self._mux_state)

    def close(self) -> None:
        self.smbus.close()


class Icm20948:
    """One ICM-20948 of the suit, reached through ``bus`` (and its mux channel, if any)."""

    def __init__(self, bus: BusHandle, config: SensorConfig, suit: SuitConfig, clock: Clock) -> None:
        self.bus = bus
        self.config = config
        self.suit = suit
        self.clock = clock
        self._bank: int | None = None
        #: Set-up transactions are retried this many times (data reads are retried by the source, in time).
        self._setup_attempts = suit.health.attempts
        self._ready_unread = False  # data-ready was seen, the burst not yet read
        axes = [a.lstrip("-") for a in config.axis_map]
        self._index = np.array(["xyz".index(a) for a in axes])
        self._sign = np.array([-1.0 if a.startswith("-") else 1.0 for a in config.axis_map])

    def describe(self) -> str:
        return self.config.describe()

    # ------------------------------------------------------------------ transactions
    def _guard(self, action: Callable[[], Any], attempts: int = 1) -> Any:
        """Run one transaction (after opening the mux channel), up to ``attempts`` times on I2C errors;
        an error leaves the bank and mux caches unknown, so the next try sets them again."""
        for attempt in range(1, attempts + 1):
            try:
                self.bus.select(self.config.mux)
                return action()
            except OSError:
                self._bank = None
                self.bus.forget()
                if attempt == attempts:
                    raise
        raise AssertionError("unreachable")  # pragma: no cover

    def _set_bank(self, bank: int) -> None:
        if self._bank != bank:
            self._bank = None
            self.bus.smbus.write_byte_data(self.config.address, dev.REG_BANK_SEL, bank << dev.BANK_SHIFT)
            self._bank = bank

    def read(self, register: dev.Register, attempts: int = 1) -> int:
        def action() -> int:
            self._set_bank(register.bank)
            return int(self.bus.smbus.read_byte_data(self.config.address, register.address))

        return self._guard(action, attempts)

    def write(self, register: dev.Register, value: int, attempts: int = 1) -> None:
        def action() -> None:
            self._set_bank(register.bank)
            self.bus.smbus.write_byte_data(self.config.address, register.address, value)

        self._guard(action, attempts)

    def read_block(self, register: dev.Register, length: int) -> bytes:
        def action() -> bytes:
            self._set_bank(register.bank)
            return bytes(self.bus.smbus.read_i2c_block_data(self.config.address, register.address, length))

        return self._guard(action)

    # ------------------------------------------------------------------ set-up
    def probe(self) -> None:
        """Check ``WHO_AM_I``; raises :class:`SensorError` naming bus, address, mux channel and the value."""
        try:
            found = self.read(dev.WHO_AM_I, self._setup_attempts)
        except OSError as error:
            raise SensorError(
                f"ICM-20948 {self.describe()}: no answer ({error}); expected WHO_AM_I 0x{dev.WHO_AM_I_VALUE:02X}. "
                "Check the wiring, the address (AD0 low: 0x68, high: 0x69) and the mux channel"
            ) from None
        if found != dev.WHO_AM_I_VALUE:
            raise SensorError(
                f"ICM-20948 {self.describe()}: WHO_AM_I read 0x{found:02X}, expected 0x{dev.WHO_AM_I_VALUE:02X}; "
                "another chip answers at that address"
            )

    def reset(self) -> None:
        """Device reset (every register to its default, bank 0, asleep)."""
        self.write(dev.PWR_MGMT_1, dev.PWR_DEVICE_RESET, self._setup_attempts)
        self._bank = None

    def configure(self) -> None:
        """Wake, all axes on, data-ready enabled, full scales, DLPFs and dividers; then read back."""
        config, suit = self.config, self.suit
        accel_div = dev.accel_divider_bytes(suit.accel_divider)
        wanted = [
            (dev.PWR_MGMT_1, dev.PWR_CLKSEL_AUTO),
            (dev.PWR_MGMT_2, dev.PWR_ALL_AXES_ON),
            (dev.INT_ENABLE_1, dev.RAW_DATA_0_RDY),
            (dev.GYRO_SMPLRT_DIV, suit.gyro_divider),
            (dev.GYRO_CONFIG_1, dev.gyro_config_1(config.gyro_range_dps, config.gyro_dlpf_cfg)),
            (dev.ACCEL_SMPLRT_DIV_1, accel_div[0]),
            (dev.ACCEL_SMPLRT_DIV_2, accel_div[1]),
            (dev.ACCEL_CONFIG, dev.accel_config(config.accel_range_g, config.accel_dlpf_cfg)),
        ]
        for register, value in wanted:
            self.write(register, value, self._setup_attempts)
        for register, value in wanted:
            found = self.read(register, self._setup_attempts)
            if found != value:
                raise SensorError(
                    f"ICM-20948 {self.describe()}: {register.name} reads back 0x{found:02X} after writing 0x{value:02X}"
                )
        self.read(dev.INT_STATUS_1, self._setup_attempts)  # clear a stale data-ready flag; leaves bank 0

    # ------------------------------------------------------------------ data
    def read_raw(self, retry: bool = False) -> np.ndarray | None:
        """The (6,) int16 counts of a new sample, or None when data-ready is clear (nothing new).

        Reading ``INT_STATUS_1`` clears the data-ready bit, so a ``retry`` after the status said "ready"
        but the burst failed goes straight to the burst (the latched sample is still there)."""
        if not (retry and self._ready_unread):
            self._ready_unread = False
            if not self.read(dev.INT_STATUS_1) & dev.RAW_DATA_0_RDY:
                return None
            self._ready_unread = True
        counts = dev.decode_burst(self.read_block(dev.ACCEL_XOUT_H, dev.DATA_BURST_LENGTH))
        self._ready_unread = False
        return counts

    def to_segment(self, counts: np.ndarray) -> np.ndarray:
        """(6,) counts → accel (m/s²) and gyro (rad/s) in the segment frame (chip axes remapped)."""
        accel = dev.accel_counts_to_si(counts[:3], self.config.accel_range_g)
        gyro = dev.gyro_counts_to_si(counts[3:], self.config.gyro_range_dps)
        return np.concatenate([self._sign * accel[self._index], self._sign * gyro[self._index]])


# ------------------------------------------------------------------------------------------ health


SensorState = Literal["ok", "lost", "resetting", "configuring"]


@dataclass
class SensorHealth:
    """One sensor's record. ``consecutive_failures``: samples in a row without a fresh value (failed or
    stale); ``total_failures``: samples whose read failed after its retries; ``stale_count``: samples
    with nothing new (data-ready clear, or a frozen, repeated burst); ``retries``: transactions retried."""

    placement: str
    state: SensorState = "ok"
    samples: int = 0
    fresh: int = 0
    consecutive_failures: int = 0
    total_failures: int = 0
    stale_count: int = 0
    retries: int = 0
    late: int = 0
    lost_count: int = 0
    reinitialisations: int = 0
    last_fresh_time: float | None = None
    bad_since: float | None = None
    last_error: str | None = None


@dataclass(frozen=True)
class SensorEvent:
    """Something that happened to a sensor: ``lost``, ``recovered`` or ``reinit_failed``."""

    time: float
    placement: str
    kind: str
    message: str


@dataclass
class _Slot:
    """A chip and what the source keeps about it."""

    chip: Icm20948
    health: SensorHealth
    last_burst: bytes | None = None
    repeats: int = 0
    phase_time: float = -math.inf
    recovering: bool = False
    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))


_FRESH, _STALE, _FAILED = "fresh", "stale", "failed"


# ------------------------------------------------------------------------------------------ source


class Icm20948Source(SensorSource):
    """The suit of :mod:`~hipkin_plugins.sensors.suit` (a TOML path, a mapping or a SuitConfig) over I2C.

    ``calibrate`` (None: the suit's ``calibration.on_start``) runs :meth:`calibrate` when the source opens.
    Opening — at the first :meth:`read_sample` / :meth:`samples`, or :meth:`open` — probes every sensor
    (``WHO_AM_I``), resets and configures it; a sensor that does not answer is a :class:`SensorError`.
    A suit with ``backend = "emulator"`` runs on the register-level emulator in real time (see
    :class:`~hipkin_plugins.sensors.icm20948_emulated.EmulatedIcm20948Source`).
    """

    #: What the chips' reset needs before the next transaction.
    RESET_S = 0.01

    def __init__(
        self, suit: SuitConfig | Mapping[str, Any] | str | os.PathLike, *, calibrate: bool | None = None
    ) -> None:
        self.suit = suit if not isinstance(suit, os.PathLike) else os.fspath(suit)
        self.calibrate_on_open = calibrate
        self.config: SuitConfig = as_suit(suit)
        self._opener, self.clock = self._backend()
        self._slots: list[_Slot] = []
        self._buses: dict[int, BusHandle] = {}
        self._events: deque[SensorEvent] = deque(maxlen=1000)
        self._opened = False
        self._closed = False
        self._last_read = -math.inf

    @classmethod
    def on_buses(
        cls,
        suit: SuitConfig | Mapping[str, Any] | str | os.PathLike,
        open_bus: Callable[[int], SMBusLike],
        clock: Clock,
        **params: Any,
    ) -> Icm20948Source:
        """A source whose buses come from ``open_bus(number)`` and whose time from ``clock`` (tests, the
        emulator, a bus other than smbus2's)."""
        source = cls.__new__(cls)
        source._injected = (open_bus, clock)
        source.__init__(suit, **params)  # type: ignore[misc]
        return source

    def _backend(self) -> tuple[Callable[[int], SMBusLike], Clock]:
        injected = getattr(self, "_injected", None)
        if injected is not None:
            return injected
        if self.config.backend == "emulator":
            from .icm20948_emulated import build_emulated_suit

            self.world = build_emulated_suit(self.config, MonotonicClock())
            return self.world.open_bus, self.world.clock
        return open_smbus, MonotonicClock()

    def get_params(self) -> dict[str, Any]:
        return {"suit": self.suit, "calibrate": self.calibrate_on_open}

    def kit_tags(self) -> dict[str, Any]:
        """The contract kit checks the 18 suit channels at the suit's rate."""
        return {"channels": IMU_CHANNELS, "rate_hz": self.rate_hz}

    # ------------------------------------------------------------------ SensorSource interface
    @property
    def channels(self) -> tuple[str, ...]:
        return IMU_CHANNELS

    @property
    def rate_hz(self) -> float:
        return self.config.rate_hz

    @property
    def placements(self) -> dict[str, SensorPlacement]:
        return {s.placement: s.placement_record() for s in self.config.sensors_in_order()}

    def open(self) -> None:
        """Open the buses, probe, reset and configure every sensor (blocking: ~0.1 s), calibrate if asked."""
        if self._closed:
            raise ValidationError("Icm20948Source: open() after close()")
        if self._opened:
            return
        try:
            for sensor in self.config.sensors_in_order():
                if sensor.bus not in self._buses:
                    self._buses[sensor.bus] = BusHandle(sensor.bus, self._opener(sensor.bus))
                chip = Icm20948(self._buses[sensor.bus], sensor, self.config, self.clock)
                self._slots.append(_Slot(chip, SensorHealth(sensor.placement)))
            for slot in self._slots:
                slot.chip.probe()
                slot.chip.reset()
            self.clock.sleep(self.RESET_S)
            for slot in self._slots:
                self._configure(slot.chip)
            self.clock.sleep(self.config.health.startup_s)
        except BaseException:
            self._release()
            raise
        self._opened = True
        on_open = self.config.calibration.on_start if self.calibrate_on_open is None else self.calibrate_on_open
        if on_open:
            self.calibrate()

    def _configure(self, chip: Icm20948) -> None:
        try:
            chip.configure()
        except OSError as error:
            raise SensorError(f"ICM-20948 {chip.describe()}: configuration failed ({error})") from None

    def read_sample(self, deadline: float | None = None) -> ImuSample:
        """Read every sensor once, now; retry I2C errors while the clock is before ``deadline`` (None:
        ``health.attempts`` tries each). Bad sensors give NaN channels (see the module docstring)."""
        self.open()
        start = self._last_read = self.clock.now()
        values = np.full(len(IMU_CHANNELS), np.nan)
        outcomes: dict[int, str] = {}
        pending = []
        for number, slot in enumerate(self._slots):
            if slot.health.state == "ok":
                pending.append(number)
            else:
                self._recover_step(slot, start)
                outcomes[number] = _STALE
        tries = 0
        while pending:
            tries += 1
            retry = []
            for number in pending:
                slot = self._slots[number]
                try:
                    counts = slot.chip.read_raw(retry=tries > 1)
                except OSError as error:
                    slot.health.last_error = f"{type(error).__name__}: {error}"
                    in_time = deadline is None or self.clock.now() < deadline
                    if tries < self.config.health.attempts and in_time:
                        slot.health.retries += 1
                        retry.append(number)
                    else:
                        outcomes[number] = _FAILED
                    continue
                outcomes[number] = self._take(slot, counts, values, number)
            pending = retry
        late = deadline is not None and self.clock.now() > deadline
        for number, slot in enumerate(self._slots):
            self._account(slot, outcomes[number], start, late)
        return ImuSample(start, values)

    def _take(self, slot: _Slot, counts: np.ndarray | None, values: np.ndarray, number: int) -> str:
        if counts is None:
            return _STALE
        burst = counts.tobytes()
        slot.repeats = slot.repeats + 1 if burst == slot.last_burst else 0
        slot.last_burst = burst
        if slot.repeats >= self.config.health.stuck_after:
            return _STALE
        converted = slot.chip.to_segment(counts)
        converted[3:] -= slot.bias
        values[6 * number : 6 * number + 6] = converted
        return _FRESH

    def _account(self, slot: _Slot, outcome: str, now: float, late: bool) -> None:
        health = slot.health
        health.samples += 1
        health.late += int(late)
        if outcome == _FRESH:
            health.fresh += 1
            health.consecutive_failures = 0
            health.bad_since = None
            health.last_fresh_time = now
            if slot.recovering:
                slot.recovering = False
                self._report(
                    SensorRecoveredWarning,
                    SensorEvent(
                        now, health.placement, "recovered", f"ICM-20948 {slot.chip.describe()}: delivers again"
                    ),
                )
            return
        health.consecutive_failures += 1
        health.bad_since = now if health.bad_since is None else health.bad_since
        if outcome == _FAILED:
            health.total_failures += 1
        else:
            health.stale_count += 1
        if health.state == "ok" and now - health.bad_since >= self.config.health.lost_after_s:
            health.state = "lost"
            slot.phase_time = -math.inf
            if slot.recovering:  # re-initialised, yet still nothing: try again, reported once already
                self._events.append(SensorEvent(now, health.placement, "reinit_failed", "no fresh sample after it"))
                return
            health.lost_count += 1
            slot.recovering = True
            self._report(
                SensorLostWarning,
                SensorEvent(
                    now,
                    health.placement,
                    "lost",
                    f"ICM-20948 {slot.chip.describe()}: no fresh sample for {now - health.bad_since:.2f} s "
                    f"({health.consecutive_failures} samples; last error: {health.last_error}); re-initialising",
                ),
            )

    def _recover_step(self, slot: _Slot, now: float) -> None:
        """One step of bringing a lost sensor back; each step is a few transactions, no waiting."""
        health, chip, timing = slot.health, slot.chip, self.config.health
        try:
            if health.state == "lost" and now - slot.phase_time >= timing.reinit_interval_s:
                slot.phase_time = now
                chip.probe()
                chip.reset()
                health.reinitialisations += 1
                health.state = "resetting"
            elif health.state == "resetting" and now - slot.phase_time >= self.RESET_S:
                chip.configure()
                slot.phase_time = now
                health.state = "configuring"
            elif health.state == "configuring" and now - slot.phase_time >= timing.startup_s:
                slot.last_burst, slot.repeats = None, 0
                health.state = "ok"  # reported recovered at its first fresh sample
                health.bad_since = now  # it has lost_after_s to deliver before the next try
        except (OSError, SensorError) as error:
            health.last_error = f"{type(error).__name__}: {error}"
            health.state = "lost"
            slot.phase_time = now
            self._events.append(SensorEvent(now, health.placement, "reinit_failed", str(error)))

    def _report(self, category: type[Warning], event: SensorEvent) -> None:
        self._events.append(event)
        warnings.warn(event.message, category, stacklevel=4)

    def health(self) -> dict[str, SensorHealth]:
        """A copy of each sensor's :class:`SensorHealth`, by placement."""
        return {slot.health.placement: replace(slot.health) for slot in self._slots}

    @property
    def events(self) -> list[SensorEvent]:
        """Lost / recovered / failed re-initialisation events, oldest first (the last 1000)."""
        return list(self._events)

    def samples(self) -> Iterator[ImuSample]:
        """Free-running samples at ``rate_hz`` on absolute deadlines (a late read skips the ticks it
        missed instead of drifting); each read's deadline is the next tick. The first read waits until
        a period after the source's last read, if that was less than a period ago."""
        self.open()
        period = 1.0 / self.rate_hz
        tick = max(self.clock.now(), self._last_read + period)
        self.clock.sleep(tick - self.clock.now())
        while not self._closed:
            sample = self.read_sample(deadline=tick + period)
            yield sample
            tick += period
            now = self.clock.now()
            if now > tick:
                tick += math.ceil((now - tick) / period) * period
            self.clock.sleep(tick - self.clock.now())

    def record(self, max_samples: int) -> ImuRecording:
        """Up to ``max_samples`` samples as a recording with the suit's placements. Samples with a bad
        sensor are left out (a gap in ``times``, the container's way of marking a fault)."""
        times, rows = [], []
        for count, sample in enumerate(self.samples(), start=1):
            if np.isfinite(sample.values).all():
                times.append(sample.time)
                rows.append(sample.values)
            if count >= max_samples:
                break
        values = np.array(rows).reshape(len(rows), len(IMU_CHANNELS))
        return ImuRecording(values, np.array(times), self.rate_hz, IMU_CHANNELS, placements=self.placements)

    # ------------------------------------------------------------------ calibration
    def calibrate(self, seconds: float | None = None) -> dict[str, np.ndarray]:
        """Gyro bias (rad/s, segment frame) of each sensor from ``seconds`` (default: the suit's
        ``calibration.seconds``) of standing still; then subtracted from every later sample.

        Refuses (:class:`CalibrationError`, the biases unchanged) when a sensor moved — a gyro SD above
        ``calibration.max_gyro_sd_dps`` or an accel SD above ``calibration.max_accel_sd_mg`` on any axis —
        or delivered fewer than ``calibration.min_valid_fraction`` of the samples."""
        settings = self.config.calibration
        seconds = settings.seconds if seconds is None else float(seconds)
        if not (math.isfinite(seconds) and seconds > 0):
            raise ValidationError(f"Icm20948Source.calibrate: seconds must be positive, found {seconds!r}")
        self.open()
        wanted = max(2, int(round(seconds * self.rate_hz)))
        saved = [slot.bias for slot in self._slots]
        for slot in self._slots:
            slot.bias = np.zeros(3)
        try:
            rows = np.array([s.values for _, s in zip(range(wanted), self.samples())])
        finally:
            for slot, bias in zip(self._slots, saved):
                slot.bias = bias
        biases = {}
        for number, slot in enumerate(self._slots):
            block = rows[:, 6 * number : 6 * number + 6]
            block = block[np.isfinite(block).all(axis=1)]
            name = slot.health.placement
            if len(block) < max(2, settings.min_valid_fraction * wanted):
                raise CalibrationError(
                    f"calibration: {name!r} gave {len(block)} valid samples of {wanted}, expected at least "
                    f"{settings.min_valid_fraction:.0%}"
                )
            gyro_sd = float(np.degrees(block[:, 3:].std(axis=0)).max())
            accel_sd = float((block[:, :3].std(axis=0) / dev.STANDARD_GRAVITY * 1e3).max())
            if gyro_sd > settings.max_gyro_sd_dps or accel_sd > settings.max_accel_sd_mg:
                raise CalibrationError(
                    f"calibration: {name!r} moved (gyro SD {gyro_sd:.3f} dps, limit {settings.max_gyro_sd_dps:g}; "
                    f"accel SD {accel_sd:.2f} mg, limit {settings.max_accel_sd_mg:g}); stand still and try again"
                )
            biases[name] = block[:, 3:].mean(axis=0)
        for slot in self._slots:
            slot.bias = biases[slot.health.placement]
        return {name: bias.copy() for name, bias in biases.items()}

    @property
    def gyro_bias(self) -> dict[str, np.ndarray]:
        """The gyro biases being subtracted (rad/s), by placement (zeros before calibration)."""
        if not self._slots:
            return {s.placement: np.zeros(3) for s in self.config.sensors}
        return {slot.health.placement: slot.bias.copy() for slot in self._slots}

    # ------------------------------------------------------------------ closing
    def _release(self) -> None:
        for bus in self._buses.values():
            try:
                bus.close()
            except OSError:
                pass
        self._buses.clear()
        self._slots.clear()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._release()


__all__ = [
    "BusHandle",
    "CalibrationError",
    "Icm20948",
    "Icm20948Source",
    "SMBusLike",
    "SensorError",
    "SensorEvent",
    "SensorHealth",
    "SensorLostWarning",
    "SensorRecoveredWarning",
    "open_smbus",
]
