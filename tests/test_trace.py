import numpy as np
import pytest
import torch

import stlopt
from stlopt import Trace, TraceError


def test_from_arrays_and_views():
    tr = Trace.from_arrays(dt=0.5, t0=1.0, x=[1, 2, 3], y=np.zeros((4, 3)),
                           bounds={"x": (0, 5)})
    assert tr.T == 3 and tr.batch_shape == (4,)
    np.testing.assert_allclose(tr.t, [1.0, 1.5, 2.0])
    assert tr.t_end == 2.0 and tr.names == ("x", "y") and tr.bounds == {"x": (0.0, 5.0)}
    assert tr["x"].dtype == np.float64


def test_from_samples_uniform_and_resample():
    t = np.array([0.0, 0.1, 0.2, 0.3])
    tr = Trace.from_samples(t, x=[0, 1, 2, 3])
    assert tr.dt == pytest.approx(0.1) and tr.T == 4
    with pytest.raises(TraceError, match=r"not uniform: the step is 0\.2 s between rows 2 and "
                       r"3 but 0\.133333 s on average .*pass resample=DT"):
        Trace.from_samples([0, 0.1, 0.2, 0.4], x=[0, 1, 2, 3])
    tr = Trace.from_samples([0, 0.1, 0.2, 0.4], x=[0, 1, 2, 4], resample=0.1)
    np.testing.assert_allclose(tr["x"], [0, 1, 2, 3, 4])
    tr = stlopt.resample([0, 1, 3], dt=1.0, x=[0.0, 2.0, 6.0])
    np.testing.assert_allclose(tr["x"], [0, 2, 4, 6])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"t": [0, 1, 1, 2], "x": [1, 2, 3, 4]},
         "the time stamps are not strictly increasing: t[1] = 1 is followed by t[2] = 1"),
        ({"t": [0, 1, 2], "x": [1, np.nan, 3]},
         "channel 'x' holds NaN at sample 1 (t = 1 s); remove or interpolate it before "
         "evaluating"),
        ({"t": [0, 1, 2], "x": [1, 2, np.inf]},
         "channel 'x' holds an infinite value at sample 2 (t = 2 s); remove or interpolate it "
         "before evaluating"),
        ({"t": [0, 1, 2], "x": [1, 2, 3], "y": [1, 2]},
         "channel 'y' has 2 samples but there are 3 time stamps"),
        ({"t": [], "x": []}, "the trace is empty (0 samples)"),
    ],
)
def test_from_samples_errors(kwargs, message):
    t = kwargs.pop("t")
    with pytest.raises(TraceError) as info:
        Trace.from_samples(t, **kwargs)
    assert str(info.value) == message


def test_constructor_errors():
    with pytest.raises(TraceError, match=r"^channels have different numbers of samples "
                       r"\(x: 3, y: 2\)$"):
        Trace.from_arrays(dt=1, x=[1, 2, 3], y=[1, 2])
    with pytest.raises(TraceError, match="a trace needs at least one channel"):
        Trace.from_arrays(dt=1)
    with pytest.raises(TraceError, match="dt must be a positive finite number"):
        Trace.from_arrays(dt=0, x=[1])
    with pytest.raises(TraceError, match=r"NaN at sample 1 \(t = 0.1 s\) \(batch index \(1,\)\)"):
        Trace.from_arrays(dt=0.1, x=[[0, 0], [0, np.nan]])
    with pytest.raises(TraceError, match="batch shapes do not broadcast"):
        Trace.from_arrays(dt=1, x=np.zeros((2, 3)), y=np.zeros((3, 3)))
    with pytest.raises(TraceError, match="mix NumPy arrays and torch tensors"):
        Trace.from_arrays(dt=1, x=np.zeros(3), y=torch.zeros(3))
    with pytest.raises(TraceError, match=r"bounds for channel 'x' must satisfy lo < hi"):
        Trace.from_arrays(dt=1, x=[1, 2], bounds={"x": (2, 1)})
    with pytest.raises(TraceError, match="NaN at sample 0"):
        Trace.from_arrays(dt=1, x=torch.tensor([float("nan"), 1.0]))


def test_from_csv(tmp_path):
    path = tmp_path / "tr.csv"
    path.write_text("time,x,y\n0,1,2\n0.5,2,3\n1.0,3,4\n")
    tr = Trace.from_csv(path)
    assert tr.dt == 0.5 and tr.names == ("x", "y")
    np.testing.assert_allclose(tr["y"], [2, 3, 4])
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n0,1\n1,oops\n")
    with pytest.raises(TraceError, match=r"^.*bad\.csv:3: column 'x' holds 'oops', not a number$"):
        Trace.from_csv(bad)
    ragged = tmp_path / "ragged.csv"
    ragged.write_text("t,x\n0,1\n1,2,3\n")
    with pytest.raises(TraceError, match=r"ragged\.csv:3: 3 fields, but the header has 2"):
        Trace.from_csv(ragged)
    uneven = tmp_path / "uneven.csv"
    uneven.write_text("t,x\n0,1\n1,2\n3,3\n")
    with pytest.raises(TraceError, match=r"uneven\.csv: the time stamps are not uniform"):
        Trace.from_csv(uneven)
    assert Trace.from_csv(uneven, resample=1.0).T == 4
    with pytest.raises(TraceError, match="cannot read trace file"):
        Trace.from_csv(tmp_path / "missing.csv")


def test_from_pandas_and_dict():
    pd = pytest.importorskip("pandas")
    df = pd.DataFrame({"t": [0.0, 0.2, 0.4], "x": [1.0, 2.0, 3.0]})
    assert Trace.from_pandas(df).dt == pytest.approx(0.2)
    idx = pd.DataFrame({"x": [1.0, 2.0]}, index=pd.to_datetime(["2026-01-01 00:00:00",
                                                               "2026-01-01 00:00:02"]))
    assert Trace.from_pandas(idx).dt == pytest.approx(2.0)
    tr = Trace.from_dict({"t": [0, 1], "x": [5, 6]})
    assert tr.names == ("x",)
    with pytest.raises(TraceError, match="no time entry 't'; the entries are x"):
        Trace.from_dict({"x": [5, 6]})


# ---------------------------------------------------------------- CSV headers and time
@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("t,x,x\n0,1,2\n1,3,4\n", "columns 2 and 3 are both named 'x'"),
        ("t,x, x \n0,1,2\n1,3,4\n", "columns 2 and 3 are both named 'x'"),
        ("t,x,\n0,1,2\n1,3,4\n", "column 3 of the header has no name"),
        (",t,x\n0,0,1\n1,1,2\n", "column 1 of the header has no name"),
        ("t,x\x00y\n0,1\n1,2\n", "the name of column 2, 'x\\x00y', holds a control character; "
                                 "is it a binary file?"),
    ],
)
def test_csv_header_faults(tmp_path, text, message):
    path = tmp_path / "h.csv"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(TraceError) as info:
        Trace.from_csv(path)
    assert str(info.value) == f"{path}:1: {message}"


def test_csv_time_column_must_be_named(tmp_path):
    path = tmp_path / "a.csv"
    path.write_text("a,x\n0,1\n1,3\n")  # was: the first column silently taken as time
    with pytest.raises(TraceError) as info:
        Trace.from_csv(path)
    assert str(info.value) == (f"{path}: no time column: name it 't' or 'time', or pass "
                               "time_column= (the columns are a, x)")
    assert Trace.from_csv(path, time_column="a").names == ("x",)
    both = tmp_path / "both.csv"
    both.write_text("time,t,x\n0,5,1\n1,6,3\n")
    with pytest.raises(TraceError, match=r"both\.csv: columns 'time' and 't' could each be the "
                       r"time column; pass time_column= to choose$"):
        Trace.from_csv(both)
    tr = Trace.from_csv(both, time_column="time")  # 't' is then a channel
    assert tr.names == ("t", "x")
    np.testing.assert_allclose(tr["t"], [5, 6])
    upper = tmp_path / "upper.csv"
    upper.write_text("Time,x\n0,1\n2,3\n")
    assert Trace.from_csv(upper).dt == 2.0


def test_csv_byte_order_mark_is_dropped(tmp_path):
    path = tmp_path / "bom.csv"
    path.write_bytes("x,t\n1,0\n2,1\n".encode("utf-8-sig"))
    tr = Trace.from_csv(path)
    assert tr.names == ("x",)  # was '\ufeffx'
    path.write_bytes("\ufefft,x\n0,1\n1,2\n".encode())
    assert Trace.from_csv(path).names == ("x",)


def test_csv_binary_or_unreadable_content(tmp_path):
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"t,x\n0,1\n1,\xff\xfe\n")
    with pytest.raises(TraceError, match=r"bin\.csv: not UTF-8 text \(byte 0xff cannot be "
                       r"decoded\); is it a binary file\?$"):
        Trace.from_csv(binary)
    huge = tmp_path / "huge.csv"
    huge.write_text("t,x\n0,1\n1," + "1" * 200_000 + "\n")
    with pytest.raises(TraceError, match=r"huge\.csv:3: not a readable CSV row: field larger"):
        Trace.from_csv(huge)


@pytest.mark.parametrize("name", ["time", "source", "resample", "bounds", "t", "cls", "dt",
                                  "t0", "path", "time_column", "channels"])
def test_channels_may_have_any_name(tmp_path, name):
    path = tmp_path / "n.csv"
    path.write_text(f"stamp,{name},x\n0,1,2\n0.5,3,4\n")
    tr = Trace.from_csv(path, time_column="stamp")  # was a TypeError for most names
    assert tr.names == (name, "x") and tr.dt == 0.5
    np.testing.assert_allclose(tr[name], [1, 3])
    tr = Trace.from_dict({"t": [0, 1], name: [1, 3]} if name != "t" else
                         {"stamp": [0, 1], "t": [1, 3]}, time_key="t" if name != "t" else "stamp")
    assert tr.names == (name,)
    assert Trace({name: [1.0, 2.0]}, dt=0.1).names == (name,)


def test_from_samples_and_resample_take_a_channel_named_t():
    tr = Trace.from_samples([0.0, 1.0], t=[5.0, 6.0], x=[1.0, 2.0])
    assert tr.names == ("t", "x")
    np.testing.assert_allclose(stlopt.resample([0.0, 2.0], dt=1.0, t=[0.0, 2.0])["t"], [0, 1, 2])


def test_from_pandas_names_and_duplicates():
    pd = pytest.importorskip("pandas")
    df = pd.DataFrame({"stamp": [0.0, 0.5], "resample": [1.0, 2.0], "t": [3.0, 4.0]})
    tr = Trace.from_pandas(df, time_column="stamp")
    assert tr.names == ("resample", "t") and tr.dt == 0.5
    with pytest.raises(TraceError, match="columns 'time' and 't' could each be the time column"):
        Trace.from_pandas(pd.DataFrame({"time": [0.0, 1.0], "t": [0.0, 1.0]}))
    dup = pd.DataFrame([[0.0, 1.0, 2.0], [1.0, 3.0, 4.0]], columns=["t", "x", "x"])
    with pytest.raises(TraceError, match="two columns are named 'x'"):
        Trace.from_pandas(dup)
    with pytest.raises(TraceError, match="no column 'q'; columns are stamp, resample, t"):
        Trace.from_pandas(df, time_column="q")


# ---------------------------------------------------------------- API misuse
@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: Trace({"x": [1, 2]}, dt="a"), "dt must be a number, got str 'a'"),
        (lambda: Trace({"x": [1, 2]}, dt="0.1"), "dt must be a number, got str '0.1'"),
        (lambda: Trace({"x": [1, 2]}, dt=None), "dt must be a number, got None"),
        (lambda: Trace({"x": [1, 2]}, dt=[0.1]), "dt must be a number, got list [0.1]"),
        (lambda: Trace({"x": [1, 2]}, dt=True), "dt must be a number, got bool True"),
        (lambda: Trace.from_arrays(dt=0, x=[1, 2]),
         "dt must be a positive finite number of seconds, got 0.0"),
        (lambda: Trace.from_arrays(dt=-0.1, x=[1, 2]),
         "dt must be a positive finite number of seconds, got -0.1"),
        (lambda: Trace.from_arrays(dt=float("nan"), x=[1, 2]),
         "dt must be a positive finite number of seconds, got nan"),
        (lambda: Trace.from_arrays(dt=float("inf"), x=[1, 2]),
         "dt must be a positive finite number of seconds, got inf"),
        (lambda: Trace.from_arrays(dt=1, t0="a", x=[1, 2]), "t0 must be a number, got str 'a'"),
        (lambda: Trace.from_arrays(dt=1, t0=float("nan"), x=[1, 2]), "t0 must be finite, got nan"),
        (lambda: Trace([1, 2], dt=1), "channels must be a mapping of names to arrays, got list"),
        (lambda: Trace({"": [1, 2]}, dt=1), "a channel has an empty name"),
        (lambda: Trace({1: [1, 2], "1": [3, 4]}, dt=1), "two channels are named '1'"),
        (lambda: Trace.from_arrays(dt=1, x=[1, 2], bounds=[(0, 1)]),
         "bounds must map channel names to (lo, hi) pairs, got list"),
        (lambda: Trace.from_arrays(dt=1, x=[1, 2], bounds={"x": (1, 1)}),
         "bounds for channel 'x' must satisfy lo < hi, got (1.0, 1.0)"),
        (lambda: Trace.from_arrays(dt=1, x=[1, 2], bounds={"x": (2, 1)}),
         "bounds for channel 'x' must satisfy lo < hi, got (2.0, 1.0)"),
        (lambda: Trace.from_arrays(dt=1, x=[1, 2], bounds={"x": (float("nan"), 1)}),
         "bounds for channel 'x' must be finite, got (nan, 1.0)"),
        (lambda: Trace.from_arrays(dt=1, x=[1, 2], bounds={"x": (0, float("inf"))}),
         "bounds for channel 'x' must be finite, got (0.0, inf)"),
        (lambda: Trace.from_arrays(dt=1, x=[1, 2], bounds={"xx": (0, 1)}),
         "bounds given for channel 'xx' (did you mean 'x'?), which the trace does not have; its "
         "channels are x"),
        (lambda: Trace.from_arrays(dt=1, x=[1, 2], bounds={"x": (0, 1, 2)}),
         "bounds for channel 'x' must be a (lo, hi) pair, got 3 values (0, 1, 2)"),
        (lambda: Trace.from_arrays(dt=1, x=[1, 2], bounds={"x": 1}),
         "bounds for channel 'x' must be a (lo, hi) pair, got 1"),
        (lambda: Trace.from_arrays(dt=1, x=[1, 2], bounds={"x": "01"}),
         "bounds for channel 'x' must be a (lo, hi) pair, got '01'"),
        (lambda: Trace.from_arrays(dt=1, x=[1, 2], bounds={"x": ("a", 1)}),
         "the lower bound of channel 'x' must be a number, got str 'a'"),
        (lambda: Trace.from_arrays(dt=1, x=[1, 2, 3], y=torch.zeros(2)),
         "channels have different numbers of samples (x: 3, y: 2)"),
        (lambda: Trace.from_arrays(dt=1, x=[]), "the trace is empty (0 samples)"),
        (lambda: Trace.from_arrays(dt=1, x=np.zeros((2, 0))), "the trace is empty (0 samples)"),
        (lambda: Trace.from_arrays(dt=1, x=None), "channel 'x' is None, not an array of numbers"),
        (lambda: Trace.from_arrays(dt=1, x="12"), "channel 'x' is a str, not an array of numbers"),
        (lambda: Trace.from_arrays(dt=1, x={"a": 1}),
         "channel 'x' is a dict, not an array of numbers"),
        (lambda: Trace.from_arrays(dt=1, x=3.0),
         "channel 'x' is a scalar; channels have shape [..., time]"),
        (lambda: Trace.from_arrays(dt=1, x=["1", "2"]),
         "channel 'x' is not numeric: it holds <U1 values"),
        (lambda: Trace.from_arrays(dt=1, x=[1j, 2]),
         "channel 'x' holds complex numbers; channels are real"),
        (lambda: Trace.from_arrays(dt=1, x=torch.tensor([1j, 2])),
         "channel 'x' holds complex numbers; channels are real"),
        (lambda: Trace.from_arrays(dt=1, x=[object(), 1]),
         "channel 'x' is not numeric: float() argument must be a string or a real number, not "
         "'object'"),
        (lambda: Trace.from_arrays(dt=1, x=np.array(["2026-01-01"], dtype="datetime64[D]")),
         "channel 'x' is not numeric: it holds datetime64[D] values"),
        (lambda: Trace.from_arrays(dt=1, x=[1.0, float("inf")]),
         "channel 'x' holds an infinite value at sample 1 (t = 1 s); remove or interpolate it "
         "before evaluating"),
        (lambda: Trace.from_samples(["a", "b"], x=[1, 2]),
         "the time stamps are not numbers: could not convert string to float: np.str_('a')"),
        (lambda: Trace.from_samples(None, x=[1, 2]),
         "the time stamps must be an array of numbers, got None"),
        (lambda: Trace.from_samples([0, 1], x=None),
         "channel 'x' is None, not an array of numbers"),
        (lambda: Trace.from_samples([0, 1], x=5), "channel 'x' is a scalar; channels have shape "
                                                  "[..., time]"),
        (lambda: Trace.from_samples([0, 1], x=[1, 2], resample="a"),
         "resample must be a number, got str 'a'"),
        (lambda: Trace.from_samples([0, 1], x=[1, 2], resample=1e-12),
         "resample=1e-12 s over 1 s would make 1e+12 samples (at most 1e+07)"),
        (lambda: Trace.from_dict([("t", [0, 1])]), "from_dict takes a mapping, got list"),
    ],
)
def test_api_misuse_is_a_trace_error(call, message):
    with pytest.raises(TraceError) as info:
        call()
    assert str(info.value) == message


def test_numeric_inputs_of_every_kind_are_accepted():
    tr = Trace.from_arrays(dt=np.float32(0.5), t0=np.int64(2), x=[True, False],
                           y=np.array([1, 2], dtype=np.int8), z=np.array([1.0, 2.0], dtype=object),
                           bounds={"y": np.array([0, 3])})
    assert tr.dt == 0.5 and tr.t0 == 2.0 and tr.bounds == {"y": (0.0, 3.0)}
    assert all(a.dtype == np.float64 for a in tr.channels.values())
    assert Trace.from_arrays(dt=torch.tensor(0.5), x=torch.tensor([1, 2])).dt == 0.5
