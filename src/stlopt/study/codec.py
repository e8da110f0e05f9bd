"""The stored form of a trace: exactly the float64 values that were scored, compressed.

A stored trace must decode to the trace its stored values and satisfaction were computed
on: the float32 first differences of format 1 did not (a path that satisfied
``x > 1000`` at x = 1000.00001 decoded as unsatisfied, values above 3.4e38 became inf).
Format 2 keeps each sample's 64 bits: the bit patterns, read as integers, are
differenced three times with wrap-around (exactly invertible; a float's bits grow
monotonically with its magnitude, so a smooth path leaves small integers), the bytes are
grouped by significance, and zlib compresses the result (a smooth path of 501 samples
takes about 1.4x the room of the lossy float32 form, 0.6x that of the raw values);
channel names are a JSON list, so any name (``a,b``) round-trips. Blobs of format 1
(no magic prefix) still decode, with the precision they were stored with. A blob that
does not decode is a `StoreError` naming what is wrong.
"""

from __future__ import annotations

import json
import zlib

import numpy as np

from ..trace import Trace
from .errors import StoreError

__all__ = ["encode_trace", "decode_trace"]

_MAGIC = b"STLT\x02"  # format 2; a format-1 blob starts with zlib's header (0x78)


_ORDER = 3  # differences of the bit patterns


def _pack(values: np.ndarray) -> bytes:
    """float64 rows (``k x T``) to bytes, losslessly: integer differences of the bit
    patterns (uint64 arithmetic wraps, so the inverse is exact), then the bytes of each
    row grouped by significance (what zlib compresses well)."""
    ints = np.ascontiguousarray(values, dtype="<f8").view("<u8").copy()
    for _ in range(_ORDER):
        ints[:, 1:] = ints[:, 1:] - ints[:, :-1]
    return np.ascontiguousarray(ints.view(np.uint8).reshape(*ints.shape, 8)
                                .transpose(0, 2, 1)).tobytes()


def _unpack(raw: bytes, k: int, T: int) -> np.ndarray:
    planes = np.frombuffer(raw, dtype=np.uint8).reshape(k, 8, T).transpose(0, 2, 1)
    ints = np.ascontiguousarray(planes).view("<u8").reshape(k, T)
    for _ in range(_ORDER):
        ints = np.cumsum(ints, axis=1, dtype=np.uint64)
    return ints.view("<f8").astype(np.float64)


def encode_trace(trace: Trace) -> bytes:
    names = json.dumps(list(trace.channels)).encode()
    rows = np.stack([np.asarray(trace[c], dtype=np.float64) for c in trace.channels])
    head = np.array([trace.T, len(trace.channels)], dtype="<i8").tobytes()
    meta = np.array([trace.dt, trace.t0], dtype="<f8").tobytes()
    body = len(names).to_bytes(4, "little") + names + head + meta + _pack(rows)
    return _MAGIC + zlib.compress(body, 6)


def decode_trace(blob: bytes, *, where: str = "a stored trace") -> Trace:
    if len(blob) == 0:
        raise StoreError(f"{where} is not in this store: it is a compact export (stlopt "
                         "export --compact keeps the traces a report draws only); use the "
                         "full database")
    blob = bytes(blob)
    try:
        if blob.startswith(_MAGIC):
            names, rows, dt, t0 = _decode_v2(zlib.decompress(blob[len(_MAGIC):]))
        else:
            names, rows, dt, t0 = _decode_v1(zlib.decompress(blob))
    except (zlib.error, ValueError, TypeError, UnicodeDecodeError) as exc:
        raise StoreError(f"{where} is damaged and cannot be decoded ({exc})") from None
    return Trace.from_arrays(dt=dt, t0=t0, **dict(zip(names, rows, strict=True)))


def _header(raw: bytes) -> tuple[bytes, int, int, int, float, float]:
    """(names' bytes, sample count, channel count, body offset, dt, t0): both formats'."""
    n = int.from_bytes(raw[:4], "little")
    if len(raw) < 36 + n:
        raise ValueError(f"{len(raw)} bytes are too few for its header")
    T, k = (int(v) for v in np.frombuffer(raw[4 + n : 20 + n], dtype="<i8"))
    dt, t0 = (float(v) for v in np.frombuffer(raw[20 + n : 36 + n], dtype="<f8"))
    if T < 1 or k < 1:
        raise ValueError(f"{k} channels of {T} samples")
    return raw[4 : 4 + n], T, k, 36 + n, dt, t0


def _decode_v2(raw: bytes) -> tuple[list[str], np.ndarray, float, float]:
    names_raw, T, k, at, dt, t0 = _header(raw)
    names = json.loads(names_raw.decode())
    if not isinstance(names, list) or not all(isinstance(s, str) for s in names):
        raise ValueError("its channel names are not a list of names")
    if k != len(names) or len(raw) - at != 8 * k * T:
        raise ValueError(f"{k} channels of {T} samples do not fit {len(raw) - at} bytes")
    return names, _unpack(raw[at:], k, T), dt, t0


def _decode_v1(raw: bytes) -> tuple[list[str], np.ndarray, float, float]:
    """Format 1 (the stores written before format 2): float32 first differences, names
    joined by commas; decoded with the precision it was stored with."""
    names_raw, T, k, at, dt, t0 = _header(raw)
    names = names_raw.decode().split(",")
    body = np.frombuffer(raw[at:], dtype=np.float32)
    if k != len(names) or body.size != k * T:
        raise ValueError(f"{k} channels of {T} samples do not fit {body.size} values")
    return names, np.cumsum(body.reshape(k, T).astype(np.float64), axis=1), dt, t0
