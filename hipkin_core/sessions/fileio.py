"""File plumbing shared by the session, dataset and ``.mot`` writers and readers: session path naming,
atomic writes with fsync, JSON bytes and strict JSON reading, pydantic error messages."""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pydantic
from pydantic import BaseModel

from hipkin_core.errors import ValidationError, pydantic_message

PathLike = str | os.PathLike


def session_paths(path: PathLike) -> tuple[Path, Path]:
    """``(csv, sidecar)`` paths of a session given its CSV, its sidecar or its stem."""
    path = Path(path)
    if path.suffix.lower() in (".csv", ".json"):
        stem = path.with_suffix("")
    else:
        stem = path
    return stem.with_name(stem.name + ".csv"), stem.with_name(stem.name + ".json")


def _pydantic_message(where: str, error: pydantic.ValidationError) -> str:
    return pydantic_message(where, error)


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def temp_sibling(path: Path, tag: str = "tmp") -> Path:
    """A hidden temporary name beside ``path`` owned by this process: ``.<name>.<pid>.<tag>``."""
    return path.with_name(f".{path.name}.{os.getpid()}.{tag}")


def sweep_temp_siblings(path: Path) -> None:
    """Remove the temporary siblings of ``path`` (``.<name>.<pid>.tmp``) left by processes that died."""
    from hipkin_core.locks import process_alive

    try:
        leftovers = list(path.parent.glob(f".{glob_escape(path.name)}.*.tmp"))
    except OSError:
        return
    for leftover in leftovers:
        pid = leftover.name[len(path.name) + 2 :].split(".")[0]
        if pid.isdigit() and int(pid) != os.getpid() and not process_alive(int(pid)):
            try:
                if leftover.is_dir():
                    import shutil

                    shutil.rmtree(leftover, ignore_errors=True)
                else:
                    leftover.unlink()
            except OSError:
                pass


def glob_escape(name: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary sibling, fsync and rename (never a half-written file).

    The temporary file is removed if anything fails; one left by a killed process is removed by the
    next write of the same file."""
    sweep_temp_siblings(path)
    tmp = temp_sibling(path)
    try:
        with open(tmp, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise
    _fsync_dir(path.parent)


def os_error(path: Path | str, action: str, error: OSError) -> ValidationError:
    """A one-line error for an operating-system failure on ``path`` (no traceback)."""
    reason = error.strerror or type(error).__name__
    return ValidationError(f"{path}: cannot {action} ({reason})")


def _json_bytes(model: BaseModel) -> bytes:
    return (json.dumps(model.model_dump(mode="json"), indent=2, allow_nan=False) + "\n").encode("utf-8")


def _check_new(paths: Iterable[Path], overwrite: bool, option: str = "overwrite=True") -> None:
    if overwrite:
        return
    existing = [str(p) for p in paths if p.exists()]
    if existing:
        raise ValidationError(f"{', '.join(existing)} already exist(s); pass {option} to replace")


def _read_json_object(path: Path) -> Any:
    """Parse a JSON file, raising ValidationError naming the file, line and column on bad content."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as error:
        raise os_error(path, "read it", error) from None
    except json.JSONDecodeError as error:
        raise ValidationError(
            f"{path}: line {error.lineno}, column {error.colno}: invalid JSON ({error.msg})"
        ) from None
    except UnicodeDecodeError as error:
        raise ValidationError(f"{path}: not UTF-8 text ({error})") from None
