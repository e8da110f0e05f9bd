"""The errors of the study layer, apart so that every module of it can raise them."""

from __future__ import annotations

from ..errors import Error

__all__ = ["StoreError"]


class StoreError(Error, RuntimeError):
    """A database that cannot be used: another schema version, not an stlopt store, a
    damaged table or value, a full disk, or one already in use by another study."""
