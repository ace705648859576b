"""The suit with no hardware: the driver of :mod:`~hipkin_plugins.sensors.icm20948` reading the
register-level emulator of :mod:`~hipkin_plugins.sensors.icm20948_emulator`, whose chips serve a
simulated walk.

:func:`walk_streams` simulates the suit's walk (``[emulator]`` table: subject, gait, protocol, seed) at
the chips' output rate (``SuitConfig.odr_floor_hz``, default twice ``rate_hz``) with the simulator's
ICM-20948 model set to the suit's full scales and DLPF, and turns each sensor's quantised channels back
into its int16 counts (:meth:`Icm20948Model.to_counts`, exact) in the *chip* frame, through the inverse
of its ``axis_map``. The driver maps them back, so what it delivers equals the simulator's values bit
for bit (the one exception: a count of −32768 on an axis the map negates, which int16 cannot hold
negated, is served as 32767).

:func:`build_emulated_suit` wires the chips onto fake buses as the suit says (bus numbers, addresses,
mux channels) and adds the ``[[emulator.fault]]`` faults; :class:`EmulatedIcm20948Source` is the
``icm20948-emulated`` sensor: a real-time one (``paced=True``) for ``hipkin run``, or — the default —
one on a virtual clock that runs as fast as it is read.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hipkin_core.containers import Session
from hipkin_core.conventions import SEGMENTS
from hipkin_core.errors import ValidationError

from .clocks import Clock, MonotonicClock, VirtualClock
from .icm20948 import Icm20948Source, SensorError, SMBusLike
from .icm20948_emulator import EmulatedBus, FakeSMBus, Icm20948Emulator, Stream
from .suit import EmulatorConfig, SensorConfig, SuitConfig


def _axis_arrays(config: SensorConfig) -> tuple[np.ndarray, np.ndarray]:
    index = np.array(["xyz".index(a.lstrip("-")) for a in config.axis_map])
    sign = np.array([-1 if a.startswith("-") else 1 for a in config.axis_map])
    return index, sign


def to_chip_frame(segment_counts: np.ndarray, config: SensorConfig) -> np.ndarray:
    """(N, 6) counts in the segment frame → the chip frame of a sensor mounted as ``config.axis_map``
    says (``segment[i] = sign[i] · chip[index[i]]``, so ``chip[index[i]] = sign[i] · segment[i]``)."""
    index, sign = _axis_arrays(config)
    segment = np.asarray(segment_counts, dtype=np.int32)
    chip = np.empty_like(segment)
    for part in (0, 3):
        chip[:, part + index] = segment[:, part : part + 3] * sign
    return np.clip(chip, -32768, 32767).astype(np.int16)


def _shared_device_settings(suit: SuitConfig) -> dict[str, Any]:
    keys = ("accel_range_g", "gyro_range_dps", "accel_dlpf_hz", "gyro_dlpf_hz")
    settings = {key: {getattr(s, key) for s in suit.sensors} for key in keys}
    mixed = [key for key, values in settings.items() if len(values) > 1]
    if mixed:
        raise ValidationError(
            f"emulated suit: the simulated walk uses one device setting for the three sensors; found different "
            f"{', '.join(mixed)} across the suit's sensors"
        )
    return {key: values.pop() for key, values in settings.items()}


def walk_streams(suit: SuitConfig, emulator: EmulatorConfig | None = None) -> tuple[dict[str, Stream], Session]:
    """Each sensor's chip-frame :class:`Stream` of the simulated walk, and the walk's session (at the
    stream rate, segment frame: the values the driver must deliver)."""
    from .simulator.protocols import get_protocol
    from .simulator.simulate import GAIT_CODES, default_device, make_subjects, simulate_trial

    emulator = suit.emulator if emulator is None else emulator
    shared = _shared_device_settings(suit)
    device = default_device().model_copy(update=shared)
    person = make_subjects(emulator.subject, emulator.seed, emulator.gait)[emulator.subject - 1]
    trial = simulate_trial(
        person,
        get_protocol(emulator.protocol),
        seed=[emulator.seed, emulator.subject - 1, GAIT_CODES[emulator.gait], 0],
        rate_hz=suit.odr_floor_hz,
        device=device,
    )
    imu = trial.session.imu
    streams = {}
    for number, segment in enumerate(SEGMENTS):
        block = imu.values[:, 6 * number : 6 * number + 6]
        counts = device.to_counts(block[:, :3], block[:, 3:])
        sensor = next(s for s in suit.sensors if s.placement == segment)
        streams[segment] = Stream(
            to_chip_frame(counts, sensor),
            imu.rate_hz,
            shared["accel_range_g"],
            shared["gyro_range_dps"],
            loop=emulator.loop,
        )
    return streams, trial.session


@dataclass
class EmulatedSuit:
    """The fake buses of a suit and the chips on them, sharing ``clock``."""

    clock: Clock
    buses: dict[int, EmulatedBus] = field(default_factory=dict)
    chips: dict[str, Icm20948Emulator] = field(default_factory=dict)
    session: Session | None = None

    def open_bus(self, number: int) -> SMBusLike:
        if number not in self.buses:
            raise SensorError(f"emulated suit: no bus {number}; it has buses {sorted(self.buses)}")
        return FakeSMBus(self.buses[number])


def build_emulated_suit(
    suit: SuitConfig,
    clock: Clock,
    *,
    streams: Mapping[str, Stream] | None = None,
    emulator: EmulatorConfig | None = None,
    seed: int = 0,
) -> EmulatedSuit:
    """Chips (serving ``streams``, default :func:`walk_streams`) on buses and mux channels as ``suit``
    lays them out, with the emulator config's faults."""
    emulator = suit.emulator if emulator is None else emulator
    session = None
    if streams is None:
        streams, session = walk_streams(suit, emulator)
    world = EmulatedSuit(clock, session=session)
    for number, sensor in enumerate(suit.sensors_in_order()):
        chip = Icm20948Emulator(
            streams[sensor.placement],
            clock=clock,
            faults=[f for f in emulator.faults if f.sensor == sensor.placement],
            seed=seed + number,
            name=sensor.placement,
        )
        world.chips[sensor.placement] = chip
        bus = world.buses.setdefault(sensor.bus, EmulatedBus(sensor.bus))
        mux = None if sensor.mux is None else sensor.mux.address
        bus.attach(sensor.address, chip, mux=mux, channel=0 if sensor.mux is None else sensor.mux.channel)
    return world


class EmulatedIcm20948Source(Icm20948Source):
    """The ``icm20948`` driver on the emulated suit (the suit file's ``[emulator]`` walk and faults).

    ``paced=False`` (default) runs on a virtual clock: :meth:`samples` delivers as fast as it is read, with
    the time stamps and timing (slow transactions, deadlines, lost-sensor delays) of the real rate;
    ``paced=True`` runs in real time (``time.monotonic``), for ``hipkin run``. ``subject``, ``gait``,
    ``protocol`` and ``seed`` override the suit's ``[emulator]`` table. :attr:`world` holds the chips
    (fault injection, served sample indices) and the simulated session behind them.
    """

    def __init__(
        self,
        suit: SuitConfig | Mapping[str, Any] | str | os.PathLike,
        *,
        paced: bool = False,
        subject: int | None = None,
        gait: str | None = None,
        protocol: str | None = None,
        seed: int | None = None,
        calibrate: bool | None = None,
    ) -> None:
        self.paced = bool(paced)
        self.overrides = {"subject": subject, "gait": gait, "protocol": protocol, "seed": seed}
        super().__init__(suit, calibrate=calibrate)

    def _backend(self) -> tuple[Any, Clock]:
        given = {key: value for key, value in self.overrides.items() if value is not None}
        try:
            emulator = EmulatorConfig.model_validate({**self.config.emulator.model_dump(by_alias=True), **given})
        except ValueError as error:
            raise ValidationError(f"EmulatedIcm20948Source: {error}") from None
        clock: Clock = MonotonicClock() if self.paced else VirtualClock()
        self.world = build_emulated_suit(self.config, clock, emulator=emulator)
        return self.world.open_bus, clock

    def get_params(self) -> dict[str, Any]:
        return {**super().get_params(), "paced": self.paced, **self.overrides}


__all__ = ["EmulatedIcm20948Source", "EmulatedSuit", "build_emulated_suit", "to_chip_frame", "walk_streams"]
