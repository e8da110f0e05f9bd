"""Reading a TOML file key by key, so that every fault names the file, the key and
what was expected (task files and study files alike, one reader for both).

A misspelt key gets a "did you mean"; a wrong type says what it got; nothing of a
broken file reaches the code that uses it.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .errors import Error, did_you_mean

__all__ = ["TomlReader", "read_text"]


def read_text(path: str | Path, error: type[Error], what: str) -> str:
    """The text of ``path`` (UTF-8), or ``error`` naming the file and the reason."""
    path = Path(path)
    try:
        return path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise error(f"cannot read {what} {str(path)!r}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not a text file (byte {exc.start} is not UTF-8); a {what} is "
                    "TOML text") from None


class TomlReader:
    """Checks on the tables of one TOML document; ``error`` is the exception type the
    faults are raised as (``TaskError``, ``StudyError``)."""

    def __init__(self, source: str, error: type[Error]) -> None:
        self.source = source
        self.error = error

    def load(self, text: str) -> dict[str, Any]:
        try:
            return tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise self.error(f"{self.source}: invalid TOML: {exc}") from None

    def fail(self, key: str, message: str) -> Error:
        return self.error(f"{self.source}: {key}: {message}")

    def keys(self, table: Mapping[str, Any], allowed: tuple[str, ...], where: str,
             what: str = "key") -> None:
        for key in table:
            if key not in allowed:
                raise self.fail(f"{where}.{key}" if where else key,
                                f"unknown {what}{did_you_mean(key, allowed)}; expected "
                                f"{'one of ' if len(allowed) > 1 else ''}{', '.join(allowed)}")

    def table(self, data: Mapping[str, Any], key: str, where: str = "",
              required: bool = False) -> Mapping[str, Any]:
        if required and key not in data:
            raise self.fail(f"{where}{key}", f"missing table [{where}{key}]")
        value = data.get(key, {})
        if not isinstance(value, Mapping):
            raise self.fail(f"{where}{key}", f"expected a table, got {type(value).__name__}")
        return value

    def number(self, data: Mapping[str, Any], key: str, where: str) -> float:
        if key not in data:
            raise self.fail(where, f"missing key {key!r} (a number)")
        value = data[key]
        numeric = isinstance(value, int | float) and not isinstance(value, bool)
        if not numeric or not math.isfinite(value):
            raise self.fail(f"{where}.{key}", f"expected a finite number, got {value!r}")
        return float(value)

    def integer(self, data: Mapping[str, Any], key: str, where: str, *, default: int,
                minimum: int) -> int:
        value = data.get(key, default)
        if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
            raise self.fail(f"{where}.{key}", f"expected an integer >= {minimum}, got {value!r}")
        return value

    def string(self, data: Mapping[str, Any], key: str, where: str, default: str | None = None
               ) -> str:
        if key not in data:
            if default is not None:
                return default
            raise self.fail(where, f"missing key {key!r} (a string)")
        value = data[key]
        if not isinstance(value, str) or not value:
            raise self.fail(f"{where}.{key}", f"expected a non-empty string, got {value!r}")
        return value

    def names(self, data: Mapping[str, Any], key: str, where: str, registry: Any,
              default: list[str]) -> tuple[str, ...]:
        """A non-empty list of distinct names registered in ``registry``."""
        value = data.get(key, default)
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise self.fail(f"{where}.{key}", f"expected a non-empty list of names, got {value!r}")
        for v in value:
            if v not in registry:
                raise self.fail(f"{where}.{key}", f"unknown {registry.kind} {v!r}"
                                f"{did_you_mean(v, registry)}; available: {', '.join(registry)}")
        twice = sorted({v for v in value if value.count(v) > 1})
        if twice:
            raise self.fail(f"{where}.{key}", f"listed twice: {', '.join(twice)}")
        return tuple(value)
