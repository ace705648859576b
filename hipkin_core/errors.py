"""Exceptions raised by hipkin. Every message names the field or file, what was found and what was expected."""

from __future__ import annotations

from typing import Any


class HipkinError(Exception):
    """Base class of every error hipkin raises on purpose (the CLI prints these without a traceback)."""


class ValidationError(HipkinError, ValueError):
    """A container, config or file holds data of the wrong shape, type, unit or range."""


class LayoutMismatchError(HipkinError, ValueError):
    """Two stages, or a stage and its input, disagree about a keypoint layout or data kind."""


class PluginNotFoundError(HipkinError, LookupError):
    """No plugin is registered under the requested stage and name."""


class PluginLoadError(HipkinError, ImportError):
    """A plugin failed to import, register or instantiate."""


class ModelMismatchError(HipkinError, ValueError):
    """A model file does not match the sensor data it is asked to process."""


def pydantic_message(where: str, error: Any) -> str:
    """One line from a ``pydantic.ValidationError``: ``where: field: message (found ...); ...``."""
    parts = []
    for item in error.errors():
        loc = ".".join(str(p) for p in item.get("loc", ())) or "(root)"
        found = item.get("input")
        shown = "" if isinstance(found, dict) else f" (found {found!r})"
        parts.append(f"{loc}: {item.get('msg')}{shown}")
    return f"{where}: " + "; ".join(parts)
