"""The stored form of a trace: float32 first differences, zlib-compressed.

Smooth paths shrink about 5x. The format keeps the channel names, the sample count,
dt and t0; a blob that does not decode is a `StoreError` naming what is wrong, not a
``zlib.error`` from deep inside a report.
"""

from __future__ import annotations

import zlib

import numpy as np

from ..trace import Trace
from .errors import StoreError

__all__ = ["encode_trace", "decode_trace"]


def encode_trace(trace: Trace) -> bytes:
    names = ",".join(trace.channels).encode()
    arrays = [np.asarray(trace[c], dtype=np.float32) for c in trace.channels]
    body = b"".join(np.concatenate([a[:1], np.diff(a)]).astype(np.float32).tobytes()
                    for a in arrays)
    head = np.array([trace.T, len(arrays)], dtype=np.int64).tobytes()
    meta = np.array([trace.dt, trace.t0], dtype=np.float64).tobytes()
    return zlib.compress(len(names).to_bytes(4, "little") + names + head + meta + body, 6)


def decode_trace(blob: bytes, *, where: str = "a stored trace") -> Trace:
    if len(blob) == 0:
        raise StoreError(f"{where} is not in this store: it is a compact export (stlopt "
                         "export --compact keeps the traces a report draws only); use the "
                         "full database")
    try:
        raw = zlib.decompress(blob)
        n = int.from_bytes(raw[:4], "little")
        names = raw[4 : 4 + n].decode().split(",")
        T, k = (int(v) for v in np.frombuffer(raw[4 + n : 20 + n], dtype=np.int64))
        dt, t0 = (float(v) for v in np.frombuffer(raw[20 + n : 36 + n], dtype=np.float64))
        body = np.frombuffer(raw[36 + n :], dtype=np.float32)
        if k != len(names) or T < 1 or body.size != k * T:
            raise ValueError(f"{k} channels of {T} samples do not fit {body.size} values")
        rows = body.reshape(k, T)
    except (zlib.error, ValueError, TypeError, UnicodeDecodeError) as exc:
        raise StoreError(f"{where} is damaged and cannot be decoded ({exc})") from None
    chans = {name: np.cumsum(row.astype(np.float64)) for name, row in zip(names, rows,
                                                                          strict=True)}
    return Trace.from_arrays(dt=dt, t0=t0, **chans)
