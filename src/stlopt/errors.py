"""The exception hierarchy.

One root (`stlopt.Error`) so that callers can catch everything stlopt raises on bad
input, and leaves that also inherit the builtin they refine so that code written
against ``ValueError`` / ``KeyError`` keeps working.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

__all__ = [
    "did_you_mean",
    "Error",
    "SpecError",
    "TaskError",
    "TraceError",
    "EvaluationError",
    "HorizonError",
    "UnknownChannelError",
    "UnknownNameError",
]


class Error(Exception):
    """Root of every error stlopt raises on bad input."""


class SpecError(Error, ValueError):
    """A malformed specification.

    Carries the position (1-based ``line`` and ``column``), the offending source line
    and a caret under the offending text, so that the message alone locates the fault.
    """

    def __init__(
        self,
        message: str,
        *,
        text: str | None = None,
        line: int | None = None,
        column: int | None = None,
        expected: tuple[str, ...] = (),
        source: str = "spec",
    ) -> None:
        self.reason = message
        self.line = line
        self.column = column
        self.expected = expected
        self.source_line = None
        if text is not None and line is not None:
            # lines as the parser counts them: "\n" only (splitlines() would also split
            # at form feeds and other separators and show the wrong line)
            lines = text.split("\n")
            if 1 <= line <= len(lines):
                self.source_line = lines[line - 1].removesuffix("\r")
        full = message
        if expected:
            full += "; expected " + _one_of(expected)
        if line is not None and column is not None:
            full = f"{source}:{line}:{column}: {full}"
            if self.source_line is not None:
                shown, offset = _window(_displayable(self.source_line), column - 1)
                full += f"\n  {shown}\n  {' ' * offset}^"
        super().__init__(full)


# control characters, surrogates (undecodable bytes) and U+FFFD: shown as '?' in the
# quoted line so that the message prints anywhere; a tab as one space keeps the caret
# under its column
_UNPRINTABLE = re.compile("[\x00-\x08\x0a-\x1f\x7f-\x9f\ud800-\udfff\ufffd]")


def _displayable(line: str) -> str:
    return _UNPRINTABLE.sub("?", line.replace("\t", " "))


_WIDTH = 100  # the most of a long line a message quotes, around the caret


def _window(line: str, index: int) -> tuple[str, int]:
    """``line`` cut to about `_WIDTH` characters around ``index``, and the caret's offset."""
    if len(line) <= _WIDTH:
        return line, index
    start = min(max(index - _WIDTH // 2, 0), len(line) - _WIDTH)
    shown = line[start:start + _WIDTH]
    lead = "..." if start > 0 else ""
    tail = "..." if start + _WIDTH < len(line) else ""
    return lead + shown + tail, index - start + len(lead)


def _one_of(items: tuple[str, ...]) -> str:
    items = tuple(dict.fromkeys(items))
    if len(items) == 1:
        return items[0]
    return "one of " + ", ".join(items)


class TaskError(Error, ValueError):
    """A task file that cannot be used: names the file, the key and what was expected."""


class TraceError(Error, ValueError):
    """A trace that cannot be evaluated: bad time stamps, NaN values, ragged channels."""


class EvaluationError(Error, ValueError):
    """A formula that cannot be evaluated on a given trace."""


class HorizonError(EvaluationError):
    """The trace ends before the specification's horizon."""


class UnknownChannelError(EvaluationError, KeyError):
    """A predicate names a channel the trace does not have."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class UnknownNameError(Error, KeyError):
    """An unknown metric, parameter or other registered name."""

    def __str__(self) -> str:
        return str(self.args[0])


def did_you_mean(name: object, options: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest of ``options``, or nothing: the one
    suggestion helper behind every "unknown name" message."""
    import difflib

    close = difflib.get_close_matches(str(name), [str(o) for o in options], n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""
