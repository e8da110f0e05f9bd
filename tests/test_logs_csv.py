"""One CSV reader for `eval` and `monitor` (issue 27 items 9 and 10): the same file gets
the same answer from both commands, and real time stamps (epoch, seconds since midnight,
NaN) are read as they are written."""

from __future__ import annotations

import io

import numpy as np
import pytest

from stlopt import Trace
from stlopt.cli import main
from stlopt.errors import TraceError
from stlopt.logs.csvlog import time_text

SPEC = "F[0, 0.02] x > 0.5"


def _both(capsys, monkeypatch, path, text: str) -> tuple[tuple[int, str], tuple[int, str]]:
    """(rc, stderr) of eval on ``path`` and of monitor on the same text on stdin."""
    path.write_text(text)
    rc_eval = main(["eval", SPEC, str(path)])
    err_eval = capsys.readouterr().err
    monkeypatch.setattr("sys.stdin", io.StringIO(text))
    rc_mon = main(["monitor", SPEC])
    err_mon = capsys.readouterr().err
    return (rc_eval, err_eval), (rc_mon, err_mon)


@pytest.mark.parametrize(("header", "message"), [
    ("t,x,x", "columns 2 and 3 are both named 'x'"),
    ("t,time,x", "columns 't' and 'time' could each be the time column; give --time-column "
                 "to choose"),
    ("a,x", "no time column: name it 't' or 'time', or pass --time-column"),
])
def test_eval_and_monitor_refuse_the_same_headers_with_one_message(capsys, monkeypatch,
                                                                    tmp_path, header, message):
    width = header.count(",")
    rows = "".join(f"{k * 0.01:.2f}" + ",0.7" * width + "\n" for k in range(5))
    (rc_e, err_e), (rc_m, err_m) = _both(capsys, monkeypatch, tmp_path / "h.csv",
                                         f"{header}\n{rows}")
    assert rc_e == rc_m == 1
    assert message in err_e and message in err_m
    assert err_e.count("\n") == err_m.count("\n") == 1  # one line each


def test_a_capital_T_column_is_time_for_both(capsys, monkeypatch, tmp_path):
    text = "T,x\n0,0.1\n0.01,0.9\n0.02,0.3\n0.03,0.0\n"
    path = tmp_path / "T.csv"
    path.write_text(text)
    assert main(["eval", SPEC, str(path), "--json"]) == 0
    assert '"robustness": 0.4' in capsys.readouterr().out
    monkeypatch.setattr("sys.stdin", io.StringIO(text))
    assert main(["monitor", SPEC]) == 0  # was: no time column 't or time'
    out = capsys.readouterr().out.split()
    assert out[:3] == ["t,value", "0,0.4", "0.01,0.4"]


@pytest.mark.parametrize("stamp", ["nan", "inf", "-inf", "NaN"])
def test_non_finite_time_stamps_are_refused_by_both(capsys, monkeypatch, tmp_path, stamp):
    text = f"t,x\n0,0.1\n{stamp},0.4\n0.02,0.3\n"
    (rc_e, err_e), (rc_m, err_m) = _both(capsys, monkeypatch, tmp_path / "n.csv", text)
    assert rc_e == rc_m == 1  # the monitor took `nan,0.4` and went on
    expect = f":3: the time stamp is {stamp!r}; time stamps must be finite"
    assert expect in err_e and f"standard input{expect}" in err_m


@pytest.mark.parametrize(("rows", "how"), [("0,1\n0.01,2\n0.01,3\n", "repeats"),
                                           ("0,1\n0.02,2\n0.01,3\n", "is before")])
def test_duplicate_or_unsorted_stamps_name_the_line(capsys, monkeypatch, tmp_path, rows, how):
    (rc_e, err_e), (rc_m, err_m) = _both(capsys, monkeypatch, tmp_path / "d.csv",
                                         "t,x\n" + rows)
    assert rc_e == rc_m == 1
    assert f"d.csv:4: the time stamp 0.01 {how} the previous row's" in err_e
    assert f"standard input:4: the time stamp 0.01 {how} the previous row's" in err_m


def _log(origin: int, n: int, step: str = "0.01") -> str:
    """A log at 100 Hz from ``origin`` seconds, stamps written as a logger writes them."""
    from decimal import Decimal

    lines = ["t,x"]
    for k in range(n):
        stamp = Decimal(origin) + k * Decimal(step)
        lines.append(f"{stamp},{0.5 + 0.4 * np.sin(k / 7):.6f}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("origin", [0, 43_200, 1_700_000_000])
def test_the_monitor_reads_real_clocks_to_the_end(capsys, monkeypatch, origin):
    text = _log(origin, 3000)
    monkeypatch.setattr("sys.stdin", io.StringIO(text))
    assert main(["monitor", SPEC]) == 0  # stopped at sample 1910 (midnight) and 13 (epoch)
    out = capsys.readouterr().out.split()[1:]
    assert len(out) == 2998  # every sample but the last two (the horizon)
    times = [row.split(",")[0] for row in out]
    assert len(set(times)) == len(times)  # were all `1700000000` at epoch times
    assert times[1] == f"{origin}.01" and times[-1] == f"{origin + 29}.97"
    values = np.array([float(row.split(",")[1]) for row in out])
    monkeypatch.setattr("sys.stdin", io.StringIO(_log(0, 3000)))
    assert main(["monitor", SPEC]) == 0
    at_zero = np.array([float(r.split(",")[1]) for r in capsys.readouterr().out.split()[1:]])
    np.testing.assert_array_equal(values, at_zero)  # the clock's origin changes nothing


@pytest.mark.parametrize("origin", [43_200, 1_700_000_000])
def test_eval_takes_a_100_hz_epoch_log_as_uniform(tmp_path, capsys, origin):
    path = tmp_path / "epoch.csv"
    path.write_text(_log(origin, 1000))
    assert main(["eval", SPEC, str(path), "--at", "all"]) == 0  # was: not uniform
    rows = capsys.readouterr().out.split()
    assert rows[0] == "t,space,satisfied,complete" and len(rows) == 1001
    assert rows[2].startswith(f"{origin}.01,") and rows[-1].startswith(f"{origin + 9}.99,")
    tr = Trace.from_csv(path)
    assert tr.dt == pytest.approx(0.01, rel=1e-12) and tr.t0 == origin


def test_float_epoch_stamps_are_uniform_in_the_api():
    t = 1_700_000_000 + 0.01 * np.arange(2000)  # float stamps: 2.4e-7 s apart in the last bit
    tr = Trace.from_samples(t, x=np.zeros(2000))
    assert tr.T == 2000 and tr.dt == pytest.approx(0.01, rel=1e-9)
    jitter = t.copy()
    jitter[5] += 1e-5  # 1e-3 of the step: real jitter is still refused
    with pytest.raises(TraceError, match="are not uniform"):
        Trace.from_samples(jitter, x=np.zeros(2000))


def test_empty_cells_are_a_channels_own_time_stamps(tmp_path):
    path = tmp_path / "rates.csv"
    path.write_text("t,x,y\n0,1,5\n0.5,2,\n1,3,7\n1.5,4,\n2,5,9\n")
    with pytest.raises(TraceError, match=r"channel 'y' has empty cells \(its own time stamps\)"):
        Trace.from_csv(path)
    tr = Trace.from_csv(path, resample=0.5)
    np.testing.assert_allclose(tr["y"], [5, 6, 7, 8, 9])  # y interpolated on its own stamps
    np.testing.assert_allclose(tr["x"], [1, 2, 3, 4, 5])


def test_the_monitor_refuses_an_empty_cell(capsys, monkeypatch):
    monkeypatch.setattr("sys.stdin", io.StringIO("t,x\n0,1\n0.01,\n"))
    assert main(["monitor", SPEC]) == 1
    assert "standard input:3: column 'x' holds '', not a number" in capsys.readouterr().err


def test_a_binary_input_is_one_message_for_the_monitor(capsys, tmp_path):
    binary = tmp_path / "b.bin"
    binary.write_bytes(b"t,x\n0,1\n\xff\xfe\x00\x01\n")
    assert main(["monitor", SPEC, "--input", str(binary)]) == 1
    assert "not UTF-8 text (byte 0xff cannot be decoded); is it a binary file?" in \
        capsys.readouterr().err


@pytest.mark.parametrize(("t", "step", "text"), [
    (1_700_000_000.03, 0.01, "1700000000.03"), (0.30000000000000004, 0.1, "0.3"),
    (43_200.5, 0.5, "43200.5"), (-0.0, 1.0, "0"), (2.0, 1e-3, "2"),
])
def test_time_text(t, step, text):
    assert time_text(t, step) == text
