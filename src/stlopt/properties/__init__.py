"""The measured audit of the metric properties the seed paper claims (its Table I)."""

from .audit import AUDITED_METRICS, PROPERTIES, Cell, audit
from .table import format_table

__all__ = ["AUDITED_METRICS", "PROPERTIES", "Cell", "audit", "format_table"]
