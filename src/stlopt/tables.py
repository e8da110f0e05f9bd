"""Text and Markdown tables: the one renderer behind the CLI, Table I and Table II."""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["render"]


def render(header: Sequence[str], rows: Sequence[Sequence[str]], fmt: str = "table") -> str:
    """``fmt`` "table": columns padded to their widest cell, a dashed rule under the
    header; "md": a GitHub Markdown table (``|`` in cells escaped)."""
    if fmt == "md":
        def esc(cell: str) -> str:
            return str(cell).replace("|", "\\|")

        lines = ["| " + " | ".join(map(esc, header)) + " |", "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(map(esc, r)) + " |" for r in rows]
        return "\n".join(lines)
    if fmt != "table":
        raise ValueError(f"unknown table format {fmt!r}; formats: table, md")
    widths = [max([len(str(h))] + [len(str(r[i])) for r in rows]) for i, h in enumerate(header)]
    lines = ["  ".join(str(h).ljust(w) for h, w in zip(header, widths, strict=True)).rstrip(),
             "  ".join("-" * w for w in widths)]
    lines += ["  ".join(str(v).ljust(w) for v, w in zip(r, widths, strict=True)).rstrip()
              for r in rows]
    return "\n".join(lines)
