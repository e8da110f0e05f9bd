"""Table I as measured, beside the paper's claims, as text, Markdown or JSON."""

from __future__ import annotations

import json

from ..tables import render
from .audit import PROPERTIES, Cell

__all__ = ["format_table", "table_rows", "counterexamples", "LEGEND"]

_LABEL = {"weakly_smooth": "weakly smooth", "sound": "sound", "converges": "converges",
          "shadow_lifting": "shadow-lifting", "scale_invariant": "scale-invariant"}


def _yn(v: bool | None) -> str:
    return "n/a" if v is None else ("yes" if v else "no")


LEGEND = ("cells: measured / claimed by the paper, (!) = disagreement, "
          "[counter-examples / cases tried], n/a = not measurable for that metric")


def table_rows(cells: list[Cell]) -> tuple[list[str], list[list[str]]]:
    """Table I as header and text rows (what the table, Markdown and HTML show)."""
    metrics = list(dict.fromkeys(c.metric for c in cells))
    props = [p for p in PROPERTIES if any(c.prop == p for c in cells)]
    by = {(c.metric, c.prop): c for c in cells}

    def entry(c: Cell | None) -> str:
        if c is None:
            return "-"
        mark = "" if None in (c.claimed, c.verdict) or c.claimed == c.verdict else " (!)"
        return f"{_yn(c.verdict)} / {_yn(c.claimed)}{mark} [{c.counterexamples}/{c.tried}]"

    header = ["property", *metrics]
    rows = [[_LABEL[p], *(entry(by.get((m, p))) for m in metrics)] for p in props]
    return header, rows


def format_table(cells: list[Cell], fmt: str = "table") -> str:
    if fmt == "json":
        return json.dumps([c.public() for c in cells], indent=2)
    header, rows = table_rows(cells)
    if fmt not in ("table", "md"):
        raise ValueError(f"unknown format {fmt!r}; formats: table, md, json")
    return render(header, rows, fmt) + ("\n\n" if fmt == "md" else "\n") + LEGEND


def counterexamples(cells: list[Cell]) -> str:
    """The worst counter-example of every cell that has one, with its note."""
    out = []
    for c in cells:
        if c.worst or c.note:
            out.append(f"{c.metric} / {_LABEL[c.prop]}: {c.note}" if c.note else
                       f"{c.metric} / {_LABEL[c.prop]}:")
            if c.worst:
                out.append(f"    worst: {c.worst}")
    return "\n".join(out)
