"""The loop against the emulated suit (the icm20948 driver on the register-level emulator, in real time,
from the registry by name): a sensor disconnected for 0.6 s gives invalid samples that are marked in the
log and counted, the estimator only ever gets finite values, and the summary carries the driver's
per-sensor health report."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from hipkin_core.plugins import get_registry
from hipkin_core.realtime import RealtimeLoop
from hipkin_core.realtime_log import SessionLogOutput
from hipkin_core.sessions import read_session
from tests.test_realtime import RecordingEstimator

SUIT = Path(__file__).resolve().parents[1] / "examples" / "suit.toml"


@pytest.fixture
def emulated_suit():
    registry = get_registry()
    if "icm20948-emulated" not in {spec.name for spec in registry.list("sensor")}:
        pytest.skip("the sensors plugin does not register icm20948-emulated (blocked or absent)")
    config = tomllib.loads(SUIT.read_text())
    config["emulator"].update(
        protocol="1.0:4",  # a short walk: simulated in well under a second
        fault=[
            {"sensor": "left_thigh", "kind": "disconnect", "start_s": 0.6, "end_s": 1.2, "reset_on_reconnect": False}
        ],
    )
    with registry.get("sensor", "icm20948-emulated", suit=config, paced=True) as source:
        yield source


def test_a_disconnected_sensor_is_marked_counted_and_never_fed_as_nan(emulated_suit, tmp_path):
    estimator = RecordingEstimator(receptive_field=10)
    log = SessionLogOutput(tmp_path)
    loop = RealtimeLoop(emulated_suit, estimator, outputs=[log], duration_s=2.0, stats_every_s=None)
    summary = loop.run()
    assert summary.rows >= 90 and summary.stop_reason == "duration"

    # On a loaded machine the loop can run over and skip periods (counted in stats.skipped); more than
    # max_hold of them in a row are a gap the log shows as such, so gaps are allowed only when counted.
    session = read_session(log.stem, allow_gaps=summary.stats.skipped > 0)
    valid = np.asarray(session.annotations["valid"])
    invalid = np.asarray(session.annotations["invalid"])
    assert 20 <= (~valid).sum() <= 40  # the 0.6 s window (30 samples) give or take the read timing
    assert set(invalid[~valid]) == {"left_thigh"} and set(invalid[valid]) == {""}
    assert summary.stats.invalid == (~valid).sum()
    assert np.isfinite(np.array(estimator.inputs)).all()  # RecordingEstimator also asserts it per step
    left = [i for i, c in enumerate(session.imu.channels) if c.startswith("left_thigh")]
    first_bad = int(np.argmax(~valid))
    # held: the log (what the estimator got) repeats the last valid left-thigh values over the gap
    np.testing.assert_array_equal(session.imu.values[~valid][:, left][0], session.imu.values[first_bad - 1, left])
    assert valid[-10:].all()  # the sensor came back
    health = summary.health["left_thigh"]
    assert health["total_failures"] + health["stale_count"] >= (~valid).sum()
    assert summary.health["pelvis"]["fresh"] == summary.rows
