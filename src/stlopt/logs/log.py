"""`Log`: a recording whose channels each have their own time stamps, evaluated in dense
time (`stlopt.semantics.dense`) with a stated interpolation.

`Trace` is one uniform grid; a robot's log is not: topics at their own rates, stamps that
jitter. ``Log.read`` takes a CSV (a channel's samples are its non-empty cells), a ``.npy``
or Parquet log (read whole), or a bag (`stlopt.logs.bags`); ``robustness`` and ``signal``
evaluate with ``interpolation="hold"`` (zero-order hold) or ``"linear"``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import TraceError
from ..semantics.dense import Jumpy, Piecewise, dense_robustness, dense_signal
from ..stl import ast
from ..stl.transforms import channels as formula_channels

__all__ = ["Log"]


def _formula(formula: str | ast.Formula) -> ast.Formula:
    from ..stl.parser import parse

    return parse(formula) if isinstance(formula, str) else formula


@dataclass(frozen=True)
class Log:
    """Channels ``name -> (t, values)``, times in seconds after ``origin``."""

    where: str
    origin: float
    channels: Mapping[str, tuple[np.ndarray, np.ndarray]]

    @classmethod
    def read(cls, path: str | Path, *, time_column: str | None = None,
             names: Iterable[str] | None = None,
             fields: Mapping[str, str] | None = None, stamp: str = "log") -> Log:
        """A log file: CSV, ``.npy`` (structured, or a directory of columns), Parquet, or a
        bag (``.mcap``, ``.db3``, ``.bag``, a rosbag2 directory), which reads only the
        channels ``names`` (each a derived name or mapped by ``fields``) at the bag's
        receive times, or ``stamp="header"`` at the messages' header stamps."""
        from .bags import is_bag, read_bag

        p = Path(path)
        if is_bag(p):
            if names is None:
                raise TraceError(f"{p}: name the channels to read from a bag (names=)")
            origin, chans = read_bag(p, names, fields=fields, stamp=stamp)
            return cls(str(p), origin, chans)
        if fields or stamp != "log":
            raise TraceError(f"{p}: fields= and stamp= are for bags; this log is not one")
        if p.suffix.lower() == ".csv":
            from .csvlog import read_csv

            origin, chans = read_csv(p, time_column=time_column)
            return cls(str(p), origin, chans)
        from .sources import open_source

        source = open_source(p, time_column=time_column)
        if source.time_name is None:
            raise TraceError(f"{p}: no time column (t or time); dense time needs the stamps")
        cols = list(source.names)
        parts = list(source.blocks(cols, 1 << 20))
        t = np.concatenate([b[source.time_name] for b in parts])
        origin = float(t[0])
        t = t - origin
        return cls(str(p), origin, {c: (t, np.concatenate([b[c] for b in parts]))
                                    for c in cols})

    def _used(self, f: ast.Formula) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        from ..errors import UnknownChannelError, did_you_mean

        for n in formula_channels(f):
            if n not in self.channels:
                raise UnknownChannelError(f"{self.where}: no channel {n!r}"
                                          f"{did_you_mean(n, list(self.channels))}; the log "
                                          f"has {', '.join(self.channels)}")
        return dict(self.channels)

    def _named(self, exc: Exception) -> Exception:
        """``exc`` with the log's file in front, where it does not say it already."""
        from ..errors import Error

        if isinstance(exc, Error) and not str(exc).startswith(self.where):
            return type(exc)(f"{self.where}: {exc}")
        return exc

    def robustness(self, formula: str | ast.Formula, *,
                   interpolation: str | Mapping[str, str] = "hold",
                   at: float | None = None) -> float:
        """Space robustness at ``at`` (seconds on the log's own clock, ``origin`` plus the
        relative time; default the first time every channel read has a sample)."""
        f = _formula(formula)
        rel = None if at is None else float(at) - self.origin
        try:
            return dense_robustness(f, self._used(f), interpolation=interpolation, at=rel)
        except Exception as exc:
            raise self._named(exc) from None

    def signal(self, formula: str | ast.Formula, *,
               interpolation: str | Mapping[str, str] = "hold") -> Piecewise | Jumpy:
        """The robustness signal, exactly (times relative to ``origin``). ``interpolation``:
        one reading for every channel, or a mapping of channels to readings (``"*"``: the
        others), e.g. ``{"gear": "hold", "*": "linear"}``."""
        f = _formula(formula)
        try:
            return dense_signal(f, self._used(f), interpolation=interpolation)
        except Exception as exc:
            raise self._named(exc) from None
