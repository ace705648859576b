"""ICM-20948 driver (issue 16 A): the device description, the suit TOML, SI values for known register
contents at every full scale, bank switching, WHO_AM_I, three sensors on two buses and a mux, gyro-bias
calibration — all through the register-level emulator on a virtual clock."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from hipkin_core.conventions import IMU_CHANNELS, SEGMENTS
from hipkin_core.errors import ValidationError
from hipkin_plugins.sensors import icm20948_device as dev
from hipkin_plugins.sensors.clocks import VirtualClock
from hipkin_plugins.sensors.icm20948 import CalibrationError, Icm20948Source, SensorError, open_smbus
from hipkin_plugins.sensors.icm20948_emulated import build_emulated_suit
from hipkin_plugins.sensors.icm20948_emulator import FakeSMBus, Stream
from hipkin_plugins.sensors.suit import load_suit, parse_suit

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "suit.toml"
RATE = 100.0  # the chips' stream rate at the default 50 Hz suit


def layout(**changes) -> dict:
    """Three sensors: pelvis and left thigh on bus 1 (0x68, 0x69), right thigh on bus 3 at 0x68;
    ``changes[placement] = {...}`` edits one sensor, other keys the top level."""
    sensors = [
        {"placement": "pelvis", "bus": 1, "address": 0x68},
        {"placement": "left_thigh", "bus": 1, "address": 0x69},
        {"placement": "right_thigh", "bus": 3, "address": 0x68},
    ]
    for sensor in sensors:
        sensor.update(changes.pop(sensor["placement"], {}))
    return {"sensor": sensors, **changes}


def noisy_streams(n: int = 400, **settings) -> dict[str, Stream]:
    return {
        segment: Stream.still([0.0, 1.0, 0.0], [0.0, 0.0, 0.0], n, RATE, noise_lsb=3.0, seed=k, **settings)
        for k, segment in enumerate(SEGMENTS)
    }


def source_on(suit: dict, streams: dict[str, Stream], **params):
    config = parse_suit(suit)
    clock = VirtualClock()
    world = build_emulated_suit(config, clock, streams=streams)
    return Icm20948Source.on_buses(config, world.open_bus, clock, **params), world, clock


class Spy:
    """Records every call made on a fake bus."""

    def __init__(self, bus: FakeSMBus, calls: list) -> None:
        self._bus, self._calls = bus, calls

    def __getattr__(self, name):
        method = getattr(self._bus, name)

        def call(*args):
            self._calls.append((self._bus.bus.number, name, *args))
            return method(*args)

        return call


def spied(suit: dict, streams: dict[str, Stream]):
    config = parse_suit(suit)
    clock = VirtualClock()
    world = build_emulated_suit(config, clock, streams=streams)
    calls: list = []
    source = Icm20948Source.on_buses(config, lambda n: Spy(world.open_bus(n), calls), clock)
    return source, world, clock, calls


# ------------------------------------------------------------------------------------ the device


def test_output_data_rates_follow_the_datasheet():
    assert dev.gyro_odr_hz(10) == 100.0  # 1100 / 11: the datasheet's gyro base, not Pimoroni's 1125
    assert dev.accel_odr_hz(10) == pytest.approx(102.2727, abs=1e-4)
    assert dev.gyro_divider_for(100.0) == 10 and dev.accel_divider_for(100.0) == 10
    assert dev.accel_divider_for(1.0) == 1124 and dev.gyro_divider_for(1.0) == dev.GYRO_DIV_MAX  # 8 bits: 4.3 Hz
    assert dev.accel_divider_bytes(0x234) == (0x02, 0x34)
    with pytest.raises(ValueError, match="GYRO_SMPLRT_DIV"):
        dev.gyro_odr_hz(256)


def test_config_bytes_place_dlpf_full_scale_and_fchoice():
    assert dev.gyro_config_1(500, 4) == (4 << 3) | (1 << 1) | 1
    assert dev.accel_config(16, 4) == (4 << 3) | (3 << 1) | 1
    decoded = dev.decode_config(dev.gyro_config_1(2000, 5), dev.GYRO_SENSITIVITY_LSB_PER_DPS)
    assert decoded == dev.DecodedConfig(2000, 5)
    with pytest.raises(ValueError, match="only effective with the DLPF on"):
        dev.gyro_config_1(500, 7)


def test_burst_is_big_endian_int16():
    counts = np.array([0x1234, -200, 0, 32767, -32768, 1], dtype=np.int16)
    raw = dev.encode_burst(counts)
    assert raw[:4] == bytes([0x12, 0x34, 0xFF, 0x38]) and len(raw) == 12
    np.testing.assert_array_equal(dev.decode_burst(list(raw)), counts)


# ------------------------------------------------------------------------------------ SI values


@pytest.mark.parametrize(("accel_g", "gyro_dps"), [(2, 250), (4, 500), (8, 1000), (16, 2000)])
def test_si_values_for_known_register_contents_at_each_full_scale(accel_g, gyro_dps):
    accel_sens, gyro_sens = dev.ACCEL_SENSITIVITY_LSB_PER_G[accel_g], dev.GYRO_SENSITIVITY_LSB_PER_DPS[gyro_dps]
    # +1 g, -0.5 g, one LSB on the accelerometer; +100, -10 dps and -1 LSB on the gyroscope
    counts = np.array([accel_sens, -accel_sens / 2, 1, 100 * gyro_sens, -10 * gyro_sens, -1])
    counts = np.rint(counts).astype(np.int16)
    rows = np.tile(counts, (50, 1))
    rows[1::2, 2] = 2  # successive bursts differ (an identical one would be taken as a frozen chip)
    stream = Stream(rows, RATE, accel_g, gyro_dps)
    settings = {"accel_range_g": accel_g, "gyro_range_dps": gyro_dps}
    source, world, clock = source_on(
        layout(pelvis=settings, left_thigh=settings, right_thigh=settings), dict.fromkeys(SEGMENTS, stream)
    )
    source.open()
    clock.advance(0.1 - clock.now() + 1e-4)  # sample 10 (an even one) is the latest latched
    values = source.read_sample().values[:6]
    g = dev.STANDARD_GRAVITY
    np.testing.assert_allclose(values[:3], [g, -g / 2, g / accel_sens], rtol=1e-15, atol=0)
    np.testing.assert_allclose(values[3:], np.radians(counts[3:] / gyro_sens), rtol=1e-15, atol=0)
    np.testing.assert_allclose(values[3:], np.radians([100.0, -10.0, -1 / gyro_sens]), atol=math.radians(1 / gyro_sens))
    config = world.chips["pelvis"].configuration()
    assert (config["accel_range_g"], config["gyro_range_dps"]) == (accel_g, gyro_dps)


def test_a_chip_set_to_another_full_scale_serves_rescaled_counts():
    stream = Stream.still([0.0, 1.0, 0.5], [0.0, 100.0, 0.0], 50, RATE, noise_lsb=0.0)
    stream = Stream(stream.counts + np.arange(50)[:, None].astype(np.int16) % 2, RATE)  # 8 g / 500 dps
    wide = {"accel_range_g": 16, "gyro_range_dps": 1000}
    source, _, clock = source_on(layout(pelvis=wide), dict.fromkeys(SEGMENTS, stream))
    clock.advance(0.2)
    values = source.read_sample().values
    np.testing.assert_allclose(values[:6], values[6:12], atol=2 * 9.81 / 2048)  # same physics, coarser LSB
    assert values[1] == pytest.approx(9.81, abs=0.01)


def test_axis_map_turns_chip_axes_into_the_segment_frame():
    counts = np.tile(np.array([100, 200, 300, 10, 20, 30], dtype=np.int16), (40, 1))
    counts[1::2, 0] += 1
    stream = Stream(counts, RATE)
    source, _, clock = source_on(layout(left_thigh={"axis_map": ["-x", "y", "-z"]}), dict.fromkeys(SEGMENTS, stream))
    clock.advance(0.1001)
    values = source.read_sample().values
    pelvis, left = values[:6], values[6:12]
    np.testing.assert_array_equal(left, pelvis * np.array([-1, 1, -1, -1, 1, -1]))


# ------------------------------------------------------------------------------------ banks, probing


def test_bank_switching_is_cached_and_configuration_lands_in_bank_2():
    source, world, clock, calls = spied(layout(), noisy_streams())
    source.open()
    writes = [c for c in calls if c[1] == "write_byte_data" and c[2] == 0x68 and c[0] == 1]
    banks = [c[4] >> 4 for c in writes if c[3] == dev.REG_BANK_SEL]
    assert 2 in banks and banks[-1] == 0  # configured in bank 2, back in bank 0 for data
    config = world.chips["pelvis"].configuration()
    assert config["awake"] and config["data_ready_enabled"]
    assert (config["accel_dlpf_cfg"], config["gyro_dlpf_cfg"]) == (4, 4)
    assert config["gyro_odr_hz"] == 100.0 and config["accel_odr_hz"] > 100.0  # ≥ twice the 50 Hz rate
    calls.clear()
    for _ in range(10):
        clock.advance(0.02)
        source.read_sample()
    assert not [c for c in calls if c[1] == "write_byte_data"]  # no bank writes while streaming
    reads = [c for c in calls if c[0] == 1 and c[2] == 0x68]
    assert [c[1] for c in reads[:2]] == ["read_byte_data", "read_i2c_block_data"]
    assert reads[0][3] == dev.INT_STATUS_1.address and reads[1][3:] == (dev.ACCEL_XOUT_H.address, 12)
    assert len(reads) == 20  # data-ready + one 12-byte burst per sample


def test_who_am_i_mismatch_names_bus_address_mux_and_value():
    suit = layout(
        pelvis={"address": 0x69, "bus": 2},
        right_thigh={"bus": 1, "address": 0x68, "mux": {"address": 0x70, "channel": 1}},
    )
    config = parse_suit(suit)
    clock = VirtualClock()
    world = build_emulated_suit(config, clock, streams=noisy_streams())
    world.chips["right_thigh"].who_am_i = 0x71
    world.chips["right_thigh"]._power_on()
    source = Icm20948Source.on_buses(config, world.open_bus, clock)
    with pytest.raises(
        SensorError, match=r"'right_thigh' \(bus 1, address 0x68, mux 0x70 channel 1\).*read 0x71, expected 0xEA"
    ):
        source.open()


def test_a_sensor_that_does_not_answer_is_named():
    config = parse_suit(layout())
    clock = VirtualClock()
    world = build_emulated_suit(config, clock, streams=noisy_streams())
    del world.buses[3].devices[0x68]
    with pytest.raises(SensorError, match=r"'right_thigh' \(bus 3, address 0x68\): no answer.*Remote I/O"):
        Icm20948Source.on_buses(config, world.open_bus, clock).open()


def test_missing_smbus2_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "smbus2", None)
    with pytest.raises(SensorError, match=r"needs the smbus2 package.*hipkin\[runtime\].*icm20948-emulated"):
        open_smbus(1)


# ------------------------------------------------------------------------------------ three sensors


def test_three_sensors_on_two_buses_and_a_mux_each_read_their_own_chip():
    suit = load_suit(EXAMPLE)
    buses = {(s.bus, s.address, None if s.mux is None else s.mux.channel) for s in suit.sensors}
    assert buses == {(1, 0x68, None), (3, 0x68, None), (1, 0x69, 1)}
    streams = {
        segment: Stream.still([0.1 * k, 1.0, 0.0], [k, 0.0, 0.0], 400, RATE, noise_lsb=1.0, seed=k)
        for k, segment in enumerate(SEGMENTS)
    }
    clock = VirtualClock()
    world = build_emulated_suit(suit, clock, streams=streams)
    calls: list = []
    source = Icm20948Source.on_buses(suit, lambda n: Spy(world.open_bus(n), calls), clock)
    rows = []
    for _ in range(5):
        clock.advance(0.02)
        rows.append(source.read_sample().values)
    values = np.array(rows)
    assert np.isfinite(values).all()
    gyro_x = values[:, [3, 9, 15]]  # chip gyro x = k dps; the maps turn it into segment z, -x, x
    chip_x = np.radians([0.0, 1.0, 2.0])
    np.testing.assert_allclose(values[:, 5], chip_x[0], atol=0.01)
    np.testing.assert_allclose(-gyro_x[:, 1], chip_x[1], atol=0.01)
    np.testing.assert_allclose(gyro_x[:, 2], chip_x[2], atol=0.01)
    mux_writes = [c for c in calls if c[1] == "write_byte"]
    assert mux_writes == [(1, "write_byte", 0x70, 1 << 1)]  # selected once, then cached
    assert all(chip.configuration()["awake"] for chip in world.chips.values())


def test_two_sensors_behind_one_mux_switch_channels_every_sample():
    muxed = {"bus": 1, "address": 0x68}
    suit = layout(
        left_thigh={**muxed, "mux": {"address": 0x71, "channel": 0}},
        right_thigh={**muxed, "mux": {"address": 0x71, "channel": 5}},
        pelvis={"address": 0x69},
    )
    source, world, clock, calls = spied(suit, noisy_streams())
    source.open()
    calls.clear()
    for _ in range(3):
        clock.advance(0.02)
        assert np.isfinite(source.read_sample().values).all()
    assert [c[3] for c in calls if c[1] == "write_byte"] == [1, 1 << 5] * 3


# ------------------------------------------------------------------------------------ calibration


def test_calibration_at_standstill_removes_the_gyro_bias():
    streams = {
        segment: Stream.still([0.0, 1.0, 0.0], [1.5, -0.8, 0.3], 1200, RATE, noise_lsb=4.0, seed=k)
        for k, segment in enumerate(SEGMENTS)
    }
    source, _, clock = source_on(layout(), streams)
    biases = source.calibrate(2.0)
    assert set(biases) == set(SEGMENTS)
    np.testing.assert_allclose(np.degrees(biases["pelvis"]), [1.5, -0.8, 0.3], atol=0.05)
    after = np.array([s.values for _, s in zip(range(50), source.samples())])
    gyro = after[:, [3, 4, 5, 9, 10, 11, 15, 16, 17]]
    assert abs(np.degrees(gyro.mean())) < 0.05 and source.gyro_bias["pelvis"] == pytest.approx(biases["pelvis"])


def test_calibration_refuses_when_the_suit_moves():
    rng = np.random.default_rng(1)
    moving = Stream(
        np.column_stack(
            [np.zeros((400, 1)), np.full((400, 1), 4096), np.zeros((400, 1)), rng.normal(0, 300, (400, 3))]
        ).astype(np.int16),
        RATE,
    )
    streams = noisy_streams()
    streams["left_thigh"] = moving
    source, _, _ = source_on(layout(), streams)
    with pytest.raises(CalibrationError, match=r"'left_thigh' moved \(gyro SD .* dps, limit 0.5"):
        source.calibrate(1.0)
    assert not np.any(source.gyro_bias["left_thigh"])  # nothing applied


def test_calibrate_on_open_from_the_suit():
    suit = layout(calibration={"seconds": 0.5, "on_start": True})
    source, _, clock = source_on(suit, noisy_streams())
    source.open()
    assert clock.now() > 0.5 and all(np.abs(b).max() < 0.01 for b in source.gyro_bias.values())


# ------------------------------------------------------------------------------------ suit TOML


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "suit.toml"
    path.write_text(text, encoding="utf-8")
    return path


SENSORS = """
[[sensor]]
placement = "pelvis"
bus = 1
address = 0x68
[[sensor]]
placement = "left_thigh"
bus = 1
address = {left}
[[sensor]]
placement = "right_thigh"
bus = 3
address = 0x68
"""


def test_example_suit_loads():
    suit = load_suit(EXAMPLE)
    assert suit.rate_hz == 50.0 and suit.backend == "smbus2"
    assert [s.placement for s in suit.sensors_in_order()] == list(SEGMENTS)
    assert suit.sensors_in_order()[0].placement_record().axis_map == ("-z", "y", "x")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (SENSORS.format(left="0x6A"), r"sensor\[1\]\.address: expected 0x68 or 0x69.*found 0x6A"),
        (SENSORS.format(left="0x68"), r"sensor\[1\] 'left_thigh' \(bus 1, address 0x68\) and sensor\[0\] 'pelvis'"),
        (
            SENSORS.format(left="0x69").replace('"right_thigh"', '"right_shank"'),
            r"sensor\[2\]\.placement: expected one",
        ),
        (
            SENSORS.format(left="0x69").replace("bus = 3", "bus = 3\ngyro_dlpf_hz = 51.2"),
            r"gyro_dlpf_hz: 51.2 Hz is not below",
        ),
        (
            SENSORS.format(left="0x69").replace("bus = 3", "bus = 3\ngyro_dlpf_hz = 20"),
            r"gyro_dlpf_hz: .*expected one of",
        ),
        (
            SENSORS.format(left="0x69").replace("bus = 3", "bus = 3\nmux = { address = 0x60, channel = 1 }"),
            r"sensor\[2\]\.mux\.address: expected a TCA9548A",
        ),
        (
            SENSORS.format(left="0x69").replace("bus = 3", "bus = 3\naxis_map = ['x', 'x', 'z']"),
            r"sensor\[2\]\.axis_map: .*signed permutation",
        ),
        (
            SENSORS.format(left="0x69").replace("bus = 3", "bus = 3\ngyro_range_dps = 300"),
            r"sensor\[2\]\.gyro_range_dps: expected one of \[250, 500, 1000, 2000\]",
        ),
        (SENSORS.format(left="0x69").replace("bus = 3", "bus = 3\nspeed = 1"), r"sensor\[2\]\.speed: Extra inputs"),
        ("rate_hz = 50\n", r"sensor: Field required"),
        (SENSORS.format(left="0x69") + "[[emulator.fault]]\nkind = 'nack'\n", r"emulator\.fault: .*expected sensor"),
        ("chip_rate_hz = 20\n" + SENSORS.format(left="0x69"), r"chip_rate_hz: expected between rate_hz \(50\)"),
        ("rate_hz = = 3", r"not valid TOML"),
    ],
)
def test_suit_errors_name_the_file_and_field(tmp_path, text, message):
    path = write(tmp_path, text)
    with pytest.raises(ValidationError, match=message) as error:
        load_suit(path)
    assert str(error.value).startswith(str(path))


def test_missing_suit_file(tmp_path):
    with pytest.raises(ValidationError, match=r"nowhere\.toml: no such suit file"):
        load_suit(tmp_path / "nowhere.toml")


def test_source_reports_the_suit_and_channels():
    narrow = {"accel_dlpf_hz": 11.5, "gyro_dlpf_hz": 11.6}  # below 12.5 Hz
    source, _, _ = source_on(
        layout(rate_hz=25.0, pelvis=narrow, left_thigh=narrow, right_thigh=narrow), noisy_streams()
    )
    assert source.channels == IMU_CHANNELS and source.rate_hz == 25.0
    assert set(source.placements) == set(SEGMENTS)
    assert math.isclose(source.config.odr_floor_hz, 50.0)
