"""Lock files: one writer at a time for a session, a dataset, a model file or an export folder.

``with WriteLock(target, what="dataset"):`` creates ``<target>.lock`` exclusively (``O_CREAT | O_EXCL``,
so two processes can never both create it) holding the owner's pid, host, boot id and process start
time, and removes it on leaving the block. A second writer gets a one-line
:class:`~hipkin_core.errors.ValidationError` naming the target, the owner's pid and the lock file.

A lock left by a process that was killed is **stale** and is taken over: on the same host, when the
recorded process no longer runs (``kill(pid, 0)`` fails, it is a zombie, or its start time differs:
the pid was reused) or the machine has rebooted since (another boot id). A lock from another host
(a shared network folder) cannot be checked and is reported with the advice to delete it by hand.

A lock made with ``reentrant=True`` may be taken again by the process that holds it (a command
holding a dataset's lock calls :func:`~hipkin_core.sessions.write_dataset`, which takes it too); any
other second writer is refused, in this process or another.
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path
from types import TracebackType

from hipkin_core.errors import ValidationError

LOCK_SUFFIX = ".lock"
#: A lock file that is still empty or unparseable this long after it was created is stale (its creator
#: died between creating and writing it).
UNREADABLE_STALE_S = 10.0

_HELD: dict[Path, int] = {}  # lock path -> depth, for re-entrance within this process


def lock_path(target: str | os.PathLike) -> Path:
    """The lock file of ``target``: ``<target>.lock`` beside it."""
    target = Path(target)
    return target.with_name(target.name + LOCK_SUFFIX)


def _boot_id() -> str | None:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip() or None
    except OSError:
        return None


def _proc_stat(pid: int) -> tuple[str, str] | None:
    """(state, start time in clock ticks) of a process from /proc, or None where there is no /proc."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rfind(")") + 2 :].split()
    return (fields[0], fields[19]) if len(fields) > 19 else None


def process_alive(pid: int, start: str | None = None) -> bool:
    """Whether process ``pid`` runs on this host (not a zombie; with ``start``, the same process and
    not a later one that reused the pid)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, owned by someone else
        pass
    except OSError:  # pragma: no cover - platforms without signals to pids
        return True
    stat = _proc_stat(pid)
    if stat is None:
        return True
    state, started = stat
    if state in ("Z", "X"):
        return False
    return start is None or started == start


def owner_record() -> dict[str, object]:
    """What a lock file records about the process that holds it."""
    stat = _proc_stat(os.getpid())
    return {
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "boot_id": _boot_id(),
        "process_start": stat[1] if stat else None,
        "created": time.time(),
    }


def record_is_stale(record: dict[str, object]) -> bool:
    """Whether the process a lock (or temporary file) record names is gone (only decidable on this host)."""
    if record.get("host") != socket.gethostname():
        return False
    boot = _boot_id()
    if boot is not None and record.get("boot_id") not in (None, boot):
        return True
    pid = record.get("pid")
    if not isinstance(pid, int):
        return True
    start = record.get("process_start")
    return not process_alive(pid, start if isinstance(start, str) else None)


def _read_record(path: Path) -> dict[str, object] | None:
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return raw if isinstance(raw, dict) else None


class WriteLock:
    """Exclusive lock of ``target`` (a file or folder that is about to be written) for this process.

    ``what`` names the target in messages (``"session"``, ``"dataset"``, ``"model file"``, ...).
    """

    def __init__(self, target: str | os.PathLike, *, what: str = "file", reentrant: bool = False):
        self.target = Path(target)
        self.path = lock_path(self.target)
        self.what = what
        self.reentrant = reentrant
        self._held = False

    def acquire(self) -> WriteLock:
        key = self.path.absolute()
        if self.reentrant and key in _HELD:
            _HELD[key] += 1
            self._held = True
            return self
        payload = json.dumps(owner_record()).encode("utf-8")
        for _ in range(3):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                if self._break_if_stale():
                    continue
                raise self._busy() from None
            except OSError as exc:
                raise ValidationError(
                    f"{self.path}: cannot create the lock file of {self.what} {self.target} ({exc.strerror})"
                ) from None
            try:
                os.write(fd, payload)
                os.fsync(fd)
            finally:
                os.close(fd)
            if self.reentrant:
                _HELD[key] = 1
            self._held = True
            return self
        raise self._busy()

    def _break_if_stale(self) -> bool:
        record = _read_record(self.path)
        if record is None:
            try:
                age = time.time() - self.path.stat().st_mtime
            except FileNotFoundError:
                return True  # released meanwhile
            if age < UNREADABLE_STALE_S:
                return False
        elif not record_is_stale(record):
            return False
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass
        return True

    def _busy(self) -> ValidationError:
        record = _read_record(self.path) or {}
        pid, host = record.get("pid", "?"), record.get("host", "?")
        since = record.get("created")
        when = time.strftime(" since %Y-%m-%d %H:%M:%S", time.localtime(since)) if isinstance(since, float) else ""
        if host not in ("?", socket.gethostname()):
            advice = f"it cannot be checked from here; delete {self.path} if that process is gone"
        else:
            advice = f"wait for it to finish (a lock of a process that died is taken over; {self.path})"
        return ValidationError(
            f"{self.target}: another writer (pid {pid} on {host}{when}) is writing this {self.what}; {advice}"
        )

    def release(self) -> None:
        if not self._held:
            return
        self._held = False
        if self.reentrant:
            key = self.path.absolute()
            depth = _HELD.get(key, 0) - 1
            if depth > 0:
                _HELD[key] = depth
                return
            _HELD.pop(key, None)
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass

    def __enter__(self) -> WriteLock:
        return self.acquire()

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, traceback: TracebackType | None
    ) -> None:
        self.release()


__all__ = ["LOCK_SUFFIX", "WriteLock", "lock_path", "owner_record", "process_alive", "record_is_stale"]
