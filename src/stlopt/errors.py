"""The exception hierarchy.

One root (`stlopt.Error`) so that callers can catch everything stlopt raises on bad
input, and leaves that also inherit the builtin they refine so that code written
against ``ValueError`` / ``KeyError`` keeps working.
"""

from __future__ import annotations

__all__ = [
    "Error",
    "SpecError",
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
            lines = text.splitlines() or [""]
            if 1 <= line <= len(lines):
                self.source_line = lines[line - 1]
        full = message
        if expected:
            full += "; expected " + _one_of(expected)
        if line is not None and column is not None:
            full = f"{source}:{line}:{column}: {full}"
            if self.source_line is not None:
                caret = " " * (column - 1) + "^"
                full += f"\n  {self.source_line}\n  {caret}"
        super().__init__(full)


def _one_of(items: tuple[str, ...]) -> str:
    items = tuple(dict.fromkeys(items))
    if len(items) == 1:
        return items[0]
    return "one of " + ", ".join(items)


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
