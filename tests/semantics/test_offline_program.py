"""The fused offline program (`semantics.kernels.offline`): the space robustness signal
equal to the evaluator's walk, sample for sample, on random formulas of every operator
(future and past, until / release / since / trigger), in blocks from one sample to the
whole trace; and the evaluator routes ``at="all"`` to it only where it applies."""

from __future__ import annotations

import random

import numpy as np
import pytest

import stlopt
from stlopt.errors import EvaluationError
from stlopt.properties.generate import (
    random_formula,
    random_mixed_formula,
    random_trace_arrays,
)
from stlopt.semantics.evaluator import evaluate
from stlopt.semantics.kernels import offline
from stlopt.semantics.kernels.offline import OfflineProgram
from stlopt.semantics.space import Space
from stlopt.stl import nnf
from stlopt.stl.ast import Not


def _walk(f, trace):
    """The evaluator's walk (the reference), not the fused program."""
    return np.asarray(evaluate(f, trace, Space(), at="all", metric_name="space",
                               fused=False).values)


def _formula(rng, i, dt):
    f = random_mixed_formula(rng, 3, dt) if i % 3 else random_formula(rng, 3, dt=dt)
    return nnf(Not(f)) if i % 5 == 0 else f  # NNF brings release and trigger


@pytest.mark.parametrize("seed", range(4))
def test_signal_equals_the_walk(seed):
    rng, nrng = random.Random(seed), np.random.default_rng(seed)
    kinds = set()
    for i in range(150):
        dt = 1.0 if i % 2 else 0.1
        f = _formula(rng, i, dt)
        T = int(nrng.integers(1, 120))
        data = random_trace_arrays(nrng, T)
        trace = stlopt.Trace.from_arrays(dt=dt, **data)
        try:
            ref = _walk(f, trace)
        except EvaluationError:
            with pytest.raises(EvaluationError):
                stlopt.robustness(f, trace, at="all")
            continue
        prog = OfflineProgram(f, dt)
        for block in (1, 3, 64, None):
            got = prog.signal([data[c] for c in prog.channels], T, block=block)
            np.testing.assert_array_equal(got, ref, err_msg=f"{stlopt.to_text(f)} {block}")
        np.testing.assert_array_equal(np.asarray(stlopt.robustness(f, trace, at="all").values),
                                      ref)
        kinds.update(prog.nodes[:, 0].tolist())
    assert kinds == set(range(14))  # every opcode ran


def test_long_windows_and_a_sample_range():
    """Windows far longer than the block, and outputs from the middle of the channels
    (the chunked evaluator's call: ``base``, ``start``, ``stop``)."""
    rng = np.random.default_rng(5)
    x, y = rng.normal(size=3000), rng.normal(size=3000)
    trace = stlopt.Trace.from_arrays(dt=0.01, x=x, y=y)
    for text in ("F[0, 5] G[0.3, 2] x > 0.2", "x > 0 U[0.5, 9] y > 1.5",
                 "H[0, 4] O[1, 2] (x > 1 | y < -1)", "(x > -1) S[2, 7] (y > 2)",
                 "G[0, 3] (prev x > 0 | F[0, 10] y > 2.5)"):
        f = stlopt.parse(text)
        ref = _walk(f, trace)
        prog = OfflineProgram(f, 0.01)
        np.testing.assert_array_equal(prog.signal([x, y][: len(prog.channels)], 3000,
                                                  block=50), ref, err_msg=text)
        cols = [x, y][: len(prog.channels)]
        lo = max(1000 - prog.past, 0)
        hi = min(1500 + prog.future, 3000)
        part = prog.signal([c[lo:hi] for c in cols], 3000, base=lo, start=1000, stop=1500,
                           block=77)
        np.testing.assert_array_equal(part, ref[1000:1500], err_msg=text)


def test_batches_and_broadcast_channels():
    rng = np.random.default_rng(2)
    x = rng.normal(size=(3, 2, 200))
    y = rng.normal(size=200)  # broadcast against x's batch
    trace = stlopt.Trace.from_arrays(dt=0.1, x=x, y=y)
    f = stlopt.parse("F[0, 2] (x > 0.5 & y < 0) | O[0, 1] x < -1")
    got = np.asarray(stlopt.robustness(f, trace, at="all").values)
    assert got.shape == (3, 2, 200)
    np.testing.assert_array_equal(got, _walk(f, trace))


def test_a_predicate_that_is_not_finite_is_named():
    x = np.array([1.0, 2.0, 0.0, 4.0])
    trace = stlopt.Trace.from_arrays(dt=1.0, x=x, y=np.ones(4))
    with pytest.raises(EvaluationError, match=r"predicate 'y / x > 1' is not finite"):
        stlopt.robustness("G[0, 1] y / x > 1", trace, at="all")
    big = stlopt.Trace.from_arrays(dt=1.0, x=np.array([1e308, 1.0]))
    with pytest.raises(EvaluationError, match="overflows float64"):
        stlopt.robustness("x * 10 > 1", big, at="all")
    # x - c read by and / or is computed inside them: named all the same, first or not,
    # with its sample (the evaluator then walks, and the walk words its own refusal)
    x, y = np.array([1.0, 1e308, 2.0]), np.ones(3)
    big = stlopt.Trace.from_arrays(dt=1.0, x=x, y=y)
    for text in ("y > 0 & x > -1e308", "x > -1e308 & y > 0", "F[0, 1] (y > 0 | x > -1e308)"):
        prog = OfflineProgram(stlopt.parse(text), 1.0)
        with pytest.raises(EvaluationError, match=r"'x > -1e\+308' .* sample 1"):
            prog.signal([x, y], 3)
        with pytest.raises(EvaluationError, match=r"'x > -1e\+308' is not finite"):
            stlopt.robustness(text, big, at="all")


def test_the_evaluator_routes_only_what_applies(monkeypatch):
    calls = []
    real = OfflineProgram.signal

    def spy(self, *args, **kwargs):
        calls.append(self)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(OfflineProgram, "signal", spy)
    x = np.linspace(-1, 1, 50)
    trace = stlopt.Trace.from_arrays(dt=0.1, x=x)
    stlopt.robustness("F[0, 1] x > 0", trace, at="all")
    assert len(calls) == 1
    stlopt.robustness("F[0, 1] x > 0", trace)  # a value at one time: the walk
    stlopt.robustness("F[0, 1] x > 0", trace, "lse", at="all")  # not min / max
    assert len(calls) == 1
    torch = pytest.importorskip("torch")
    tensor = stlopt.Trace.from_arrays(dt=0.1, x=torch.tensor(x))
    stlopt.robustness("F[0, 1] x > 0", tensor, at="all")  # torch (autograd): the walk
    assert len(calls) == 1
    assert offline.BLOCK >= 1024


def test_a_sample_no_operator_reads_raises_nothing():
    """A shared sub-formula is computed on the hull of its parents' ranges, which may hold
    samples neither reads; a predicate that is not finite there is the walk's to judge."""
    tr = stlopt.Trace.from_arrays(dt=1.0, x=np.array([1.0, 1, 1, 1, 0, 1, 1, 1]),
                                  y=np.ones(8))
    f = stlopt.parse("F[6,7] (y/x > 0) | O[6,7] (y/x > 0)")
    np.testing.assert_array_equal(np.asarray(stlopt.robustness(f, tr, at="all").values),
                                  _walk(f, tr))


def test_the_walk_where_the_program_would_not_pay(monkeypatch):
    """Many long windows (a buffer of the trace's length per node: far more memory than
    the walk's signals) and batches of short traces (a kernel call per row) walk."""
    from stlopt.semantics import evaluator

    calls = []
    real = OfflineProgram.signal
    monkeypatch.setattr(OfflineProgram, "signal",
                        lambda self, *a, **k: calls.append(1) or real(self, *a, **k))
    x = np.random.default_rng(0).normal(size=3000)
    many = " & ".join(f"F[0, 1e9] x > {i / 10}" for i in range(30))
    monkeypatch.setattr(evaluator, "_FUSED_BYTES", 0)  # the bound is then 16 signals
    trace = stlopt.Trace.from_arrays(dt=1.0, x=x)
    np.testing.assert_array_equal(np.asarray(stlopt.robustness(many, trace, at="all").values),
                                  _walk(stlopt.parse(many), trace))
    assert not calls
    stlopt.robustness("F[0, 2] x > 0", trace, at="all")
    assert len(calls) == 1
    short = stlopt.Trace.from_arrays(dt=1.0, x=x.reshape(30, 100))
    stlopt.robustness("F[0, 2] x > 0", short, at="all")
    assert len(calls) == 1


def test_any_number_of_channels_gives_the_walk():
    """Few samples: one 2-D array of channels; many: a tuple of columns."""
    rng = np.random.default_rng(4)
    for T in (50, 400_000):
        data = {f"c{i}": rng.normal(size=T) for i in range(5)}
        trace = stlopt.Trace.from_arrays(dt=0.1, **data)
        f = stlopt.parse(" | ".join(f"G[0, 0.3] c{i} > 0.5" for i in range(5)))
        np.testing.assert_array_equal(np.asarray(stlopt.robustness(f, trace, at="all").values),
                                      _walk(f, trace))
