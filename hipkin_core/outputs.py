"""Outputs of commands: nothing is overwritten or half-written, and OS errors are one-line messages.

``with output_file(path, force=force, option="--force", what="model file") as tmp:`` (or
:func:`output_folder`) is entered **before** the work that produces the output:

* it refuses, naming the command's own option, a target that exists (unless ``force``), a file target
  that is a folder or a folder target that is a file, and a parent folder that is missing, not a folder
  or not writable;
* it holds the target's lock file (``<target>.lock``, :mod:`hipkin_core.locks`) until the output is in
  place, so a second writer of the same model or export is refused while the first works;
* the work writes ``tmp``, a hidden temporary sibling (``.<name>.<pid>.tmp``); only when the block
  ends without an error is it renamed onto the target (a folder being replaced is moved aside first and
  removed after), so a failure or a kill never leaves a half-written target, and a failure removes the
  temporary sibling (one left by a kill is removed by the next writer of that target).

:func:`reporting_os_errors` turns an :class:`OSError` escaping a command into a one-line
:class:`~hipkin_core.errors.HipkinError` (file and reason) instead of a traceback.
"""

from __future__ import annotations

import functools
import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import Any, TypeVar

from hipkin_core.errors import HipkinError, ValidationError
from hipkin_core.locks import WriteLock
from hipkin_core.sessions.fileio import _fsync_dir, sweep_temp_siblings, temp_sibling

F = TypeVar("F", bound=Callable[..., Any])


def _check_parent(path: Path, option: str) -> None:
    parent = path.parent
    if not parent.exists():
        raise ValidationError(f"{option} {path}: the folder {parent} does not exist; expected an existing folder")
    if not parent.is_dir():
        raise ValidationError(f"{option} {path}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ValidationError(f"{option} {path}: the folder {parent} is not writable")


def check_output_file(path: Path, *, force: bool, option: str = "--out", force_option: str = "--force") -> None:
    """Refuse a file target that cannot or must not be written (see the module docstring)."""
    path = Path(path)
    if path.is_dir():
        raise ValidationError(f"{option} {path}: is a folder; expected a file name")
    _check_parent(path, option)
    if path.exists() and not force:
        raise ValidationError(f"{option} {path}: already exists; pass {force_option} to replace it")


def check_output_folder(path: Path, *, force: bool, option: str = "--out", force_option: str = "--force") -> None:
    """Refuse a folder target that cannot or must not be written (an existing non-empty folder unless
    ``force``; an empty one is taken)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValidationError(f"{option} {path}: is a file; expected a folder (new, or empty)")
    _check_parent(path, option)
    if path.is_dir() and any(path.iterdir()) and not force:
        raise ValidationError(f"{option} {path}: the folder already holds files; pass {force_option} to replace it")


@contextmanager
def _output(path: Path, check: Callable[[], None], what: str, *, folder: bool) -> Iterator[Path]:
    check()
    with WriteLock(path, what=what):
        check()  # again: another writer may have finished while this one waited
        sweep_temp_siblings(path)
        tmp, old = temp_sibling(path), temp_sibling(path, "old.tmp")
        _remove(tmp)
        if folder:
            tmp.mkdir()
        try:
            yield tmp
            if not tmp.exists():
                raise ValidationError(f"{path}: nothing was written")
            if folder and path.exists():
                os.replace(path, old)
            os.replace(tmp, path)
            _fsync_dir(path.parent)
        finally:
            _remove(tmp)
            _remove(old)


def output_file(
    path: Path, *, force: bool, option: str = "--out", force_option: str = "--force", what: str = "file"
) -> AbstractContextManager[Path]:
    """Check ``path``, lock it, and yield the temporary sibling to write; renamed onto ``path`` at the end."""
    path = Path(path)
    return _output(
        path, lambda: check_output_file(path, force=force, option=option, force_option=force_option), what, folder=False
    )


def output_folder(
    path: Path, *, force: bool, option: str = "--out", force_option: str = "--force", what: str = "folder"
) -> AbstractContextManager[Path]:
    """Check ``path``, lock it, and yield a temporary sibling folder to fill; moved onto ``path`` at the end."""
    path = Path(path)
    return _output(
        path,
        lambda: check_output_folder(path, force=force, option=option, force_option=force_option),
        what,
        folder=True,
    )


def _remove(path: Path) -> None:
    try:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()
    except OSError:
        pass


def os_error_message(error: OSError) -> str:
    where = error.filename if error.filename is not None else "(file)"
    return f"{where}: {error.strerror or type(error).__name__}"


def reporting_os_errors(function: F) -> F:
    """Decorate a command so that an :class:`OSError` becomes a one-line :class:`HipkinError`."""

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return function(*args, **kwargs)
        except OSError as error:
            raise HipkinError(os_error_message(error)) from None

    return wrapper  # type: ignore[return-value]


__all__ = [
    "check_output_file",
    "check_output_folder",
    "os_error_message",
    "output_file",
    "output_folder",
    "reporting_os_errors",
]
