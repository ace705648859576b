"""Reading a TOML file into a pydantic model, with errors that name the file and the field.

:func:`load_model` is the one way a hipkin config file (a suit layout, a labelling chain, …) is read:
a missing or unreadable file, TOML that does not parse and a document that does not validate are each
one :class:`~hipkin_core.errors.ValidationError` starting with the file's name, then — for validation
— every field at fault as a path (``sensor[1].mux.address``), pydantic's message and what was found:

    suit.toml: sensor[1].mux.address: Input should be a valid integer (found 'x')

:func:`parse_model` validates an already parsed document (a mapping) the same way, and
:func:`validation_message` formats any ``pydantic.ValidationError`` so.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel
from pydantic import ValidationError as PydanticValidationError

from hipkin_core.errors import ValidationError

M = TypeVar("M", bound=BaseModel)

#: Error types whose ``input`` is the whole document or value being checked (a validator's own
#: message says what is wrong): "found …" is left out for them.
_OWN_MESSAGE = ("value_error", "assertion_error")


def field_path(loc: tuple[Any, ...], root: str) -> str:
    """``('sensor', 1, 'mux', 'address')`` → ``sensor[1].mux.address``; ``root`` for the document itself."""
    text = ""
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or root


def validation_message(error: PydanticValidationError, root: str = "config") -> str:
    """Every error of ``error`` as ``field: message (found …)``, ``; ``-separated."""
    return "; ".join(
        f"{field_path(tuple(item['loc']), root)}: {str(item['msg']).removeprefix('Value error, ')}"
        + ("" if item["type"] in _OWN_MESSAGE else f" (found {item.get('input')!r})")
        for item in error.errors()
    )


def parse_model(model: type[M], document: Mapping[str, Any], *, origin: str, root: str = "config") -> M:
    """``model`` validated from ``document``; errors start with ``origin`` (a file name)."""
    try:
        return model.model_validate(dict(document))
    except PydanticValidationError as error:
        raise ValidationError(f"{origin}: {validation_message(error, root)}") from None


def read_toml(path: str | os.PathLike[str], *, what: str = "TOML file", table: str | None = None) -> dict[str, Any]:
    """The parsed document of ``path`` (or its ``[table]``); ``what`` names the file in messages
    (``no such suit file``)."""
    path = Path(path)
    try:
        document = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValidationError(f"{path}: no such {what}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise ValidationError(f"{path}: not valid TOML ({error})") from None
    except OSError as error:
        raise ValidationError(f"{path}: cannot read the {what} ({error.strerror or type(error).__name__})") from None
    if table is not None:
        if not isinstance(document.get(table), dict):
            raise ValidationError(f"{path}: expected a [{table}] table, found {sorted(document) or 'none'}")
        document = document[table]
    return document


def load_model(
    model: type[M],
    path: str | os.PathLike[str],
    *,
    what: str = "TOML file",
    table: str | None = None,
    root: str = "config",
) -> M:
    """Read ``path`` (or its ``[table]``) and validate it as ``model``; every error names the file and
    the field (see the module docstring)."""
    return parse_model(model, read_toml(path, what=what, table=table), origin=str(Path(path)), root=root)


__all__ = ["field_path", "load_model", "parse_model", "read_toml", "validation_message"]
