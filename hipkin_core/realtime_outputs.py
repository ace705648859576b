"""What the real-time loop emits per tick (:class:`Estimate`) and the outputs that take it: UDP/JSON
datagrams for an exoskeleton controller, a CSV file of estimates, and lines on standard output.

UDP datagram schema ``hipkin-estimate/1`` — one UTF-8 JSON object per estimate, one datagram each::

    {"schema": "hipkin-estimate/1", "seq": 41, "tick": 41, "time": 0.82, "sample_time": 1234.56,
     "valid": true, "invalid": [], "warmup": true, "invalid_in_field": 0,
     "angles": {"left_hip_flexion": 12.3, "right_hip_flexion": -4.1, ...}}

* ``seq`` — estimate number of the run (0, 1, 2, …; a gap means datagrams were lost on the way);
  ``tick`` — the period it belongs to (a gap larger than ``seq``'s means periods were skipped);
* ``time`` — seconds since the run's first tick on the monotonic clock (the tick's scheduled time,
  or the trigger edge's time stamp); ``sample_time`` — the sensor source's own time stamp;
* ``valid`` — every channel of this sample was read fresh (and accepted by the estimator); when false,
  ``invalid`` names the sensors whose channels failed (or were refused) and the estimator was given
  their last valid values instead (see
  :mod:`hipkin_core.realtime`);
* ``warmup`` — the estimate is still within the estimator's receptive field from the start or from
  a gap (the estimator's ``stream_status().warmup``; the history there is zeros): do not trust it for
  control — act on estimates with ``valid`` true and ``warmup`` false;
* ``invalid_in_field`` — how many invalid samples lie within the receptive field of this estimate (0:
  the estimate rests on fresh data only);
* ``angles`` — degrees, signed (flexion positive), by output name; ``null`` if not a number.

Datagrams are sent with ``sendto`` on a non-blocking socket: the loop never waits for the network, and
a datagram the operating system refuses is counted (``udp_errors``), not retried. Receive with
:func:`decode_datagram` (or any JSON parser).
"""

from __future__ import annotations

import json
import math
import os
import socket
import sys
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from hipkin_core.containers import SensorPlacement
from hipkin_core.errors import ValidationError

DATAGRAM_SCHEMA = "hipkin-estimate/1"
#: The largest datagram the encoder will produce (fits one Ethernet frame with room to spare).
MAX_DATAGRAM_BYTES = 1400


@dataclass(frozen=True, slots=True)
class RunInfo:
    """What every output is told when the run opens: the source's channels, units and placements, the
    estimator's output names, the rate, the run's id and metadata for the log's sidecar."""

    session_id: str
    channels: tuple[str, ...]
    outputs: tuple[str, ...]
    rate_hz: float
    units: tuple[str, ...] | None = None
    placements: Mapping[str, SensorPlacement] = field(default_factory=dict)
    receptive_field: int = 1
    extra: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class Estimate:
    """One tick's result: the sample as given to the estimator (``values``: every source channel, held
    values where ``valid`` is false), the estimate (``angles``, in the order of ``RunInfo.outputs``),
    and the bookkeeping described in the module docstring; ``read_ms`` / ``inference_ms`` time this
    tick's sensor read and estimator step."""

    seq: int
    tick: int
    time: float
    sample_time: float
    values: np.ndarray
    valid: bool
    invalid: tuple[str, ...]
    warmup: bool
    invalid_in_field: int
    angles: np.ndarray
    read_ms: float
    inference_ms: float


class Output(ABC):
    """A consumer of estimates. :meth:`open` once, :meth:`emit` per tick, :meth:`close` once.
    ``sync`` pushes buffered data to stable storage (called periodically by the logger thread)."""

    #: Outputs whose ``emit`` may block (files, terminals) run in the logger thread; the others (UDP)
    #: run in the loop itself.
    blocking: bool = True

    def open(self, info: RunInfo) -> None:
        self.info = info

    @abstractmethod
    def emit(self, estimate: Estimate) -> None: ...

    def sync(self) -> None:  # noqa: B027 - an optional hook
        """Make what was emitted durable (fsync); default: nothing to do."""

    def close(self) -> None:  # noqa: B027 - an optional hook
        """Flush and release; safe to call more than once."""

    def describe(self) -> str:
        return type(self).__name__


def _number(value: float) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def encode_datagram(estimate: Estimate, names: tuple[str, ...]) -> bytes:
    """The ``hipkin-estimate/1`` JSON datagram of ``estimate`` (see the module docstring)."""
    payload = {
        "schema": DATAGRAM_SCHEMA,
        "seq": estimate.seq,
        "tick": estimate.tick,
        "time": round(estimate.time, 6),
        "sample_time": _number(estimate.sample_time),
        "valid": estimate.valid,
        "invalid": list(estimate.invalid),
        "warmup": estimate.warmup,
        "invalid_in_field": estimate.invalid_in_field,
        "angles": {name: _number(value) for name, value in zip(names, estimate.angles.tolist())},
    }
    data = json.dumps(payload, separators=(",", ":"), allow_nan=False).encode("utf-8")
    if len(data) > MAX_DATAGRAM_BYTES:
        raise ValidationError(f"UDP datagram of {len(data)} bytes exceeds {MAX_DATAGRAM_BYTES} (too many outputs?)")
    return data


def decode_datagram(data: bytes) -> dict[str, Any]:
    """Parse and check one datagram; raises :class:`ValidationError` naming what is wrong."""
    try:
        payload = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ValidationError(f"UDP datagram: not UTF-8 JSON ({exc})") from None
    if not isinstance(payload, dict) or payload.get("schema") != DATAGRAM_SCHEMA:
        found = payload.get("schema") if isinstance(payload, dict) else type(payload).__name__
        raise ValidationError(f"UDP datagram: schema {found!r}, expected {DATAGRAM_SCHEMA!r}")
    missing = [k for k in ("seq", "tick", "time", "valid", "warmup", "angles") if k not in payload]
    if missing:
        raise ValidationError(f"UDP datagram: lacks {missing}")
    return payload


def parse_address(spec: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:9000`` for IPv6) → (host, port)."""
    host, sep, port = str(spec).rpartition(":")
    host = host.strip("[]")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValidationError(f"--udp {spec!r}: expected HOST:PORT, e.g. 127.0.0.1:9870")
    return host, int(port)


class UdpOutput(Output):
    """One ``hipkin-estimate/1`` datagram per estimate to ``(host, port)``; never blocks the loop."""

    blocking = False

    def __init__(self, host: str, port: int):
        self.host, self.port = str(host), int(port)
        try:
            infos = socket.getaddrinfo(self.host, self.port, type=socket.SOCK_DGRAM)
        except OSError as exc:
            raise ValidationError(f"--udp {self.host}:{self.port}: cannot resolve ({exc})") from None
        family, _, _, _, address = infos[0]
        self._address: tuple[Any, ...] = tuple(address)
        self._socket: socket.socket | None = socket.socket(family, socket.SOCK_DGRAM)
        self._socket.setblocking(False)
        self.sent = 0
        self.errors = 0

    def describe(self) -> str:
        return f"udp {self.host}:{self.port}"

    def emit(self, estimate: Estimate) -> None:
        if self._socket is None:
            return
        try:
            self._socket.sendto(encode_datagram(estimate, self.info.outputs), self._address)
            self.sent += 1
        except OSError:  # buffer full, network down: count it, never wait
            self.errors += 1

    def close(self) -> None:
        sock, self._socket = self._socket, None
        if sock is not None:
            sock.close()


def _cells(estimate: Estimate) -> list[str]:
    return [
        repr(estimate.time),
        str(estimate.seq),
        "true" if estimate.valid else "false",
        "true" if estimate.warmup else "false",
        *(repr(float(a)) for a in estimate.angles.tolist()),
    ]


class CsvOutput(Output):
    """A CSV file of the estimates: ``time,seq,valid,warmup,<output names…>`` (degrees). Each row goes to
    the operating system as its own write (survives a kill); ``sync`` fsyncs. Refuses to replace a file
    unless ``overwrite``."""

    def __init__(self, path: str | os.PathLike, *, overwrite: bool = False):
        self.path = Path(path)
        if self.path.exists() and not overwrite:
            raise ValidationError(f"--csv {self.path}: the file exists (remove it or choose another name)")
        self._file: IO[bytes] | None = None

    def describe(self) -> str:
        return f"csv {self.path}"

    def open(self, info: RunInfo) -> None:
        super().open(info)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb", buffering=0)  # noqa: SIM115 - closed in close()
        self._write(",".join(("time", "seq", "valid", "warmup", *info.outputs)))

    def _write(self, line: str) -> None:
        assert self._file is not None
        data = memoryview((line + "\n").encode("utf-8"))
        while data:
            data = data[self._file.write(data) or 0 :]

    def emit(self, estimate: Estimate) -> None:
        self._write(",".join(_cells(estimate)))

    def sync(self) -> None:
        if self._file is not None:
            os.fsync(self._file.fileno())

    def close(self) -> None:
        file, self._file = self._file, None
        if file is not None:
            os.fsync(file.fileno())
            file.close()


class StdoutOutput(Output):
    """Estimates as whitespace-separated lines on standard output (a header line first); a closed pipe
    ends this output only, with one message on standard error."""

    def __init__(self, stream: IO[str] | None = None):
        self._stream = stream
        self._broken = False

    def describe(self) -> str:
        return "stdout"

    def open(self, info: RunInfo) -> None:
        super().open(info)
        self._print(" ".join(("time", "seq", "valid", "warmup", *info.outputs)))

    def _print(self, line: str) -> None:
        if self._broken:
            return
        stream = self._stream or sys.stdout
        try:
            stream.write(line + "\n")
            stream.flush()
        except (BrokenPipeError, ValueError, OSError) as exc:
            self._broken = True
            print(
                f"hipkin run: standard output closed ({type(exc).__name__}); no more estimates there", file=sys.stderr
            )

    def emit(self, estimate: Estimate) -> None:
        cells = _cells(estimate)
        self._print(" ".join(cells[:4] + [f"{float(a):.3f}" for a in estimate.angles.tolist()]))


__all__ = [
    "CsvOutput",
    "DATAGRAM_SCHEMA",
    "Estimate",
    "Output",
    "RunInfo",
    "StdoutOutput",
    "UdpOutput",
    "decode_datagram",
    "encode_datagram",
    "parse_address",
]
