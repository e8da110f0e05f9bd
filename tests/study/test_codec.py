"""The stored form of a trace is lossless (float64), and old float32 blobs still decode.

Issue 27, item 4: with float32 differences, a trace that satisfied ``x > 1000`` at
x = 1000.00001 decoded as unsatisfied, values above 3.4e38 came back as inf, and a
channel named ``a,b`` made every stored trace "damaged".
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest

from stlopt.study.codec import decode_trace, encode_trace
from stlopt.study.errors import StoreError
from stlopt.trace import Trace


def _format1(trace: Trace) -> bytes:
    """The encoder of stlopt 0.2.0 (format 1), copied so old stores stay readable."""
    names = ",".join(trace.channels).encode()
    arrays = [np.asarray(trace[c], dtype=np.float32) for c in trace.channels]
    body = b"".join(np.concatenate([a[:1], np.diff(a)]).astype(np.float32).tobytes()
                    for a in arrays)
    head = np.array([trace.T, len(arrays)], dtype=np.int64).tobytes()
    meta = np.array([trace.dt, trace.t0], dtype=np.float64).tobytes()
    return zlib.compress(len(names).to_bytes(4, "little") + names + head + meta + body, 6)


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return np.array_equal(np.asarray(a, dtype="<f8").view("<u8"),
                          np.asarray(b, dtype="<f8").view("<u8"))


def test_the_value_that_was_scored_is_the_value_decoded() -> None:
    x = np.array([999.0, 1000.00001, 1000.00001, 999.5])
    back = decode_trace(encode_trace(Trace.from_arrays(dt=0.1, x=x)))
    assert back["x"][1] == 1000.00001 and back["x"][1] > 1000  # float32 gave 1000.0
    assert _same_bits(back["x"], x)


def test_extreme_values_round_trip_bit_for_bit() -> None:
    x = np.array([1e300, -1.7976931348623157e308, 3.5e38, 5e-324, -0.0, 0.0, 1e-310])
    y = np.array([1.0, 2.0, np.nextafter(2.0, 3.0), 7.0, -7.0, 1e308, 1e-300])
    back = decode_trace(encode_trace(Trace.from_arrays(dt=0.25, t0=-3.5, x=x, y=y)))
    assert _same_bits(back["x"], x) and _same_bits(back["y"], y)
    assert back.dt == 0.25 and back.t0 == -3.5


def test_random_walks_round_trip_exactly() -> None:
    rng = np.random.default_rng(7)
    for T in (1, 2, 3, 4, 17, 500):
        chans = {"p": np.cumsum(rng.normal(size=T)), "q": rng.normal(size=T) * 1e200,
                 "r": rng.integers(-5, 5, size=T).astype(float)}
        back = decode_trace(encode_trace(Trace.from_arrays(dt=0.01, **chans)))
        assert list(back.channels) == ["p", "q", "r"]
        for name, values in chans.items():
            assert _same_bits(back[name], values), (T, name)


def test_any_channel_name_round_trips() -> None:
    chans = {"a,b": np.arange(4.0), 'q"uote': np.ones(4), "ünï": -np.ones(4)}
    back = decode_trace(encode_trace(Trace.from_arrays(dt=1.0, **chans)))
    assert list(back.channels) == list(chans)
    assert _same_bits(back["a,b"], np.arange(4.0))


def test_a_smooth_path_takes_little_room() -> None:
    t = np.linspace(0, 5, 501)
    trace = Trace.from_arrays(dt=0.01, x=np.sin(t) * 3, y=np.cos(t) * 2 + 0.5 * t)
    size = len(encode_trace(trace))
    assert size < 2 * 8 * 501  # less than the raw float64 values


def test_format_1_blobs_still_decode() -> None:
    x = np.array([0.0, 0.5, 1.25, 2.0])
    back = decode_trace(_format1(Trace.from_arrays(dt=0.5, t0=1.0, x=x, y=-x)))
    assert list(back.channels) == ["x", "y"]
    np.testing.assert_array_equal(back["x"], x)  # exact in float32 too
    np.testing.assert_array_equal(back["y"], -x)
    assert back.dt == 0.5 and back.t0 == 1.0


@pytest.mark.parametrize("cut", [1, 10, 40])
def test_a_damaged_blob_is_a_store_error(cut: int) -> None:
    blob = encode_trace(Trace.from_arrays(dt=0.1, x=np.arange(50.0)))
    with pytest.raises(StoreError, match="damaged"):
        decode_trace(blob[:-cut], where="run 'a', evaluation 3")


def test_a_body_of_the_wrong_size_is_a_store_error() -> None:
    import json

    names = json.dumps(["x"]).encode()
    head = np.array([5, 1], dtype="<i8").tobytes() + np.array([0.1, 0.0], "<f8").tobytes()
    body = len(names).to_bytes(4, "little") + names + head + b"\0" * 32  # 4 of 5 samples
    with pytest.raises(StoreError, match="do not fit"):
        decode_trace(b"STLT\x02" + zlib.compress(body))
