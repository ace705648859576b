"""The emulated suit (issue 16 A): the simulator's counts read back bit-exactly through the driver, every
injected fault survived without a crash or a fabricated sample, lost sensors reported and brought back,
deadlines, the contract kit and the registry."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import hipkin_plugins.sensors
from hipkin_core.conventions import IMU_CHANNELS, SEGMENTS
from hipkin_core.plugins import Registry
from hipkin_core.testing import parametrize_with_checks
from hipkin_plugins.sensors import icm20948_device as dev
from hipkin_plugins.sensors.clocks import VirtualClock
from hipkin_plugins.sensors.icm20948 import Icm20948Source, SensorLostWarning, SensorRecoveredWarning
from hipkin_plugins.sensors.icm20948_emulated import (
    EmulatedIcm20948Source,
    build_emulated_suit,
    to_chip_frame,
    walk_streams,
)
from hipkin_plugins.sensors.suit import EmulatorConfig, load_suit

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "suit.toml"
SUIT = load_suit(EXAMPLE)  # pelvis bus 1 0x68, left thigh bus 3 0x68, right thigh bus 1 0x69 via mux 0x70/1
WALK = "1.0:8"


@pytest.fixture(scope="module")
def walk():
    """The simulated walk's chip-frame streams and its session (100 Hz, the chips' rate)."""
    return walk_streams(SUIT, EmulatorConfig(protocol=WALK))


def run(walk, faults=(), seconds: float = 4.0, **health):
    """Free-running samples of the example suit on a virtual clock, with ``faults``."""
    streams, session = walk
    suit = SUIT.model_copy(update={"health": SUIT.health.model_copy(update=health)}) if health else SUIT
    clock = VirtualClock()
    world = build_emulated_suit(suit, clock, streams=streams, emulator=EmulatorConfig(fault=list(faults)))
    source = Icm20948Source.on_buses(suit, world.open_bus, clock)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        samples = [s for _, s in zip(range(int(seconds * suit.rate_hz)), source.samples())]
    return source, world, samples, session, caught


def block(values: np.ndarray, segment: str) -> np.ndarray:
    number = SEGMENTS.index(segment)
    return values[..., 6 * number : 6 * number + 6]


def assert_nothing_fabricated(samples, session, slack_s: float = 0.0) -> None:
    """Every finite sensor block is the walk's sample of the moment it was read (never an older one, never
    the previous block again); a bad sensor is NaN in all six channels."""
    truth = session.imu.values
    rate = session.imu.rate_hz
    for segment in SEGMENTS:
        previous = None
        for sample in samples:
            values = block(sample.values, segment)
            finite = np.isfinite(values)
            assert finite.all() or not finite.any(), f"{segment} at {sample.time}: partly NaN {values}"
            if not finite.all():
                continue
            first = int(np.floor(sample.time * rate + 1e-9))
            last = int(np.floor((sample.time + slack_s) * rate + 1e-9))
            rows = block(truth[first : last + 1], segment)
            assert any(np.array_equal(values, row) for row in rows), (
                f"{segment} at {sample.time:.2f} s: not the walk's sample"
            )
            assert previous is None or not np.array_equal(values, previous), f"{segment}: repeated at {sample.time}"
            previous = values


def bad_times(samples, segment: str) -> np.ndarray:
    return np.array([s.time for s in samples if not np.isfinite(block(s.values, segment)).all()])


# ------------------------------------------------------------------------------------ bit-exact


def test_the_simulators_counts_come_back_bit_exactly(walk):
    source, world, samples, session, _ = run(walk, seconds=3.0)
    streams, _ = walk
    assert all(np.isfinite(s.values).all() for s in samples)
    for segment in SEGMENTS:
        chip = world.chips[segment]
        served = np.array(chip.served[-len(samples) :])
        values = np.array([block(s.values, segment) for s in samples])
        # driver SI values == the simulator's values, to the bit
        np.testing.assert_array_equal(values, block(session.imu.values[served], segment))
        # ... and back to the very counts the chip served
        sensor = next(s for s in SUIT.sensors if s.placement == segment)
        counts = np.concatenate(
            [dev.accel_si_to_counts(values[:, :3], 8), dev.gyro_si_to_counts(values[:, 3:], 500)], axis=1
        )
        np.testing.assert_array_equal(to_chip_frame(counts, sensor), streams[segment].counts[served])
    assert_nothing_fabricated(samples, session)
    times = np.array([s.time for s in samples])
    np.testing.assert_allclose(np.diff(times), 0.02, atol=1e-9)  # paced on the virtual clock, no drift


def test_read_sample_does_not_pace_itself_and_never_repeats_a_sample(walk):
    streams, _ = walk
    clock = VirtualClock()
    world = build_emulated_suit(SUIT, clock, streams=streams)
    source = Icm20948Source.on_buses(SUIT, world.open_bus, clock)
    first = source.read_sample(deadline=None)
    again = source.read_sample(deadline=None)  # no time has passed: nothing new was latched
    assert np.isfinite(first.values).all() and np.isnan(again.values).all()
    assert clock.now() == again.time and all(h.stale_count == 1 for h in source.health().values())
    clock.advance(0.02)
    assert np.isfinite(source.read_sample().values).all()


# ------------------------------------------------------------------------------------ faults


def fault(kind, sensor="left_thigh", start_s=1.0, end_s=1.5, **settings):
    return {"sensor": sensor, "kind": kind, "start_s": start_s, "end_s": end_s, **settings}


def test_nack_window_gives_nan_for_that_sensor_only_then_recovers(walk):
    source, _, samples, session, caught = run(walk, [fault("nack")], seconds=3.0)
    bad = bad_times(samples, "left_thigh")
    assert len(bad) == 25 and bad.min() >= 1.0 and bad.max() < 1.5
    assert not len(bad_times(samples, "pelvis")) and not len(bad_times(samples, "right_thigh"))
    health = source.health()["left_thigh"]
    assert health.total_failures == 25 and health.retries == 25 * (SUIT.health.attempts - 1)
    assert health.consecutive_failures == 0 and health.state == "ok" and health.lost_count == 0
    assert "OSError" in health.last_error and not caught  # 0.5 s is not lost
    assert_nothing_fabricated(samples, session)


def test_occasional_nacks_are_retried_within_the_deadline(walk):
    flaky = [fault("nack", start_s=0.1, end_s=None, probability=0.3)]
    source, _, samples, session, _ = run(walk, flaky)
    health = source.health()["left_thigh"]
    once = run(walk, flaky, attempts=1)[0].health()["left_thigh"]
    assert health.retries > 30 and health.total_failures < 0.3 * health.samples  # vs ~50 % with one try
    assert once.retries == 0 and once.total_failures > 2 * health.total_failures
    assert health.fresh + health.total_failures == health.samples  # a retry never finds the sample gone
    assert_nothing_fabricated(samples, session)


def test_stuck_without_data_ready_is_stale_then_lost_then_reinitialised(walk):
    source, world, samples, session, caught = run(walk, [fault("no_ready", "pelvis", 1.0, 3.0)], seconds=5.0)
    bad = bad_times(samples, "pelvis")
    assert bad.min() >= 1.0 and 2.9 < bad.max() < 3.2  # re-initialised at 2.0 s, fresh again once it ends
    health = source.health()["pelvis"]
    assert health.stale_count == len(bad) and health.total_failures == 0
    assert health.lost_count == 1 and health.reinitialisations >= 1 and health.state == "ok"
    kinds = [e.kind for e in source.events]
    assert kinds[0] == "lost" and kinds[-1] == "recovered"
    lost = next(e for e in source.events if e.kind == "lost")
    assert 2.0 <= lost.time < 2.05 and "'pelvis' (bus 1, address 0x68)" in lost.message
    assert [w.category for w in caught] == [SensorLostWarning, SensorRecoveredWarning]
    assert_nothing_fabricated(samples, session)


def test_frozen_counts_with_data_ready_are_stale(walk):
    source, _, samples, session, _ = run(walk, [fault("same_counts", "right_thigh", 1.0, 2.0)], seconds=3.0)
    bad = bad_times(samples, "right_thigh")
    assert bad.min() >= 1.0 and bad.max() < 2.0 and len(bad) == 50  # every read in the window
    assert source.health()["right_thigh"].stale_count == 50
    assert_nothing_fabricated(samples, session)


@pytest.mark.parametrize(("end_s", "reset"), [(2.5, True), (1.3, True), (1.3, False)])
def test_disconnect_and_reconnect(walk, end_s, reset):
    faults = [fault("disconnect", "right_thigh", 1.0, end_s, reset_on_reconnect=reset)]
    source, world, samples, session, caught = run(walk, faults, seconds=5.0)
    bad = bad_times(samples, "right_thigh")
    health = source.health()["right_thigh"]
    assert health.state == "ok" and health.consecutive_failures == 0  # back in the end
    if not reset:  # the chip kept its registers: it delivers as soon as it answers
        assert bad.max() < end_s and health.lost_count == 0
    else:  # a power-cycled chip is asleep: stale until it is lost (1 s) and set up again
        assert bad.max() >= 2.0 and health.lost_count == 1 and health.reinitialisations >= 1
        assert world.chips["right_thigh"].configuration()["awake"]
        assert [w.category for w in caught] == [SensorLostWarning, SensorRecoveredWarning]
    # failed reads: every sample while it NACKs, until it is lost (after 1 s: 51 samples); then re-init tries
    assert health.total_failures == min(int(round((end_s - 1.0) * 50)), 51)
    assert not len(bad_times(samples, "pelvis"))  # the mux's other bus user is unaffected
    assert_nothing_fabricated(samples, session)


def test_slow_transactions_delay_but_fabricate_nothing(walk):
    source, _, samples, session, _ = run(walk, [fault("slow", "pelvis", 1.0, 2.0, delay_s=0.015)], seconds=3.0)
    health = source.health()["pelvis"]
    assert health.late > 0 and health.total_failures == 0
    times = np.array([s.time for s in samples])
    steps = np.round(np.diff(times) / 0.02, 6)
    assert set(steps) <= {1.0, 2.0} and 2.0 in steps  # missed ticks are skipped, the schedule holds
    np.testing.assert_allclose(times / 0.02, np.round(times / 0.02), atol=1e-6)
    assert_nothing_fabricated(samples, session, slack_s=0.04)


def test_retries_stop_at_the_deadline(walk):
    faults = [fault("nack", "pelvis", 1.0, 1.4), fault("slow", "pelvis", 1.0, 1.4, delay_s=0.012)]
    source, _, samples, session, _ = run(walk, faults, seconds=2.0)
    health = source.health()["pelvis"]
    assert health.total_failures > 0 and health.retries == health.total_failures  # one retry fits, not two
    assert_nothing_fabricated(samples, session, slack_s=0.04)


def test_a_sensor_that_stays_gone_is_reported_once_and_retried(walk):
    source, _, samples, _, caught = run(walk, [fault("disconnect", "left_thigh", 0.5, None)], seconds=4.0)
    health = source.health()["left_thigh"]
    assert health.state == "lost" and health.lost_count == 1 and [w.category for w in caught] == [SensorLostWarning]
    assert sum(e.kind == "reinit_failed" for e in source.events) >= 4  # every 0.5 s
    assert np.isfinite(block(samples[-1].values, "pelvis")).all()


# ------------------------------------------------------------------------------------ the sources


def test_emulated_source_from_the_suit_file():
    source = EmulatedIcm20948Source(str(EXAMPLE), protocol="1.0:4", seed=3)
    assert source.get_params() == {
        "suit": str(EXAMPLE),
        "calibrate": None,
        "paced": False,
        "subject": None,
        "gait": None,
        "protocol": "1.0:4",
        "seed": 3,
    }
    recording = source.record(30)
    assert recording.channels == IMU_CHANNELS and len(recording) == 30
    assert recording.placements["left_thigh"].axis_map == ("-x", "y", "-z")
    served = source.world.chips["pelvis"].served[-30:]
    np.testing.assert_array_equal(recording.values, source.world.session.imu.values[served])
    source.close()
    source.close()


def test_registered_and_reachable_by_name():
    registry = Registry.from_plugins([("sensors", hipkin_plugins.sensors)])
    assert registry.spec("sensor", "icm20948").requires == ("smbus2",)
    source = registry.get("sensor", "icm20948-emulated", suit=str(EXAMPLE), protocol="1.0:4")
    assert isinstance(source, EmulatedIcm20948Source) and np.isfinite(source.read_sample().values).all()


def test_icm20948_with_the_emulator_backend_runs_in_real_time():
    suit = {**SUIT.model_dump(by_alias=True), "backend": "emulator", "emulator": {"protocol": "1.0:3"}}
    source = Icm20948Source(suit)
    samples = [s for _, s in zip(range(5), source.samples())]
    assert all(np.isfinite(s.values).all() for s in samples)
    assert 0.07 < samples[-1].time - samples[0].time < 0.2  # 4 periods of 20 ms, real time
    source.close()


@parametrize_with_checks([EmulatedIcm20948Source(str(EXAMPLE), protocol="1.0:4")])
def test_contract_kit(plugin, check):
    check(plugin)
