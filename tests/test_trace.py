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
