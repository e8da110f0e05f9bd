"""A stored run of a Python task continues only with the simulator that made it
(issue 27, item 1): its code and the values it closes over (globals it reads, closure
cells, defaults, partial arguments, a callable instance's state), with a refusal that
names what changed; partials and instances have a stable identity; where the identity
cannot be established, storing the run needs ``version=``."""

from __future__ import annotations

import functools
import subprocess
import sys
import textwrap
import threading

import numpy as np
import pytest

import stlopt
from stlopt.study.fingerprint import fingerprint

SPEC = "F[0, 1] x > 1.5"
PARAMS = [("a", 0.0, 2.0, 0.5)]
T = np.arange(11) * 0.1
GAIN = 1.0


def sim(p):
    return {"t": T, "x": GAIN * p["a"] * np.ones_like(T)}


def helper(a):
    return GAIN * a


def via_helper(p):
    return {"t": T, "x": helper(p["a"]) * np.ones_like(T)}


def scaled_first(scale, p):
    return {"t": T, "x": scale * p["a"] * np.ones_like(T)}


def scaled(p, scale):
    return {"t": T, "x": scale * p["a"] * np.ones_like(T)}


def closing(scale):
    def inner(p):
        return {"t": T, "x": scale * p["a"] * np.ones_like(T)}
    return inner


class Sim:
    def __init__(self, scale):
        self.scale = scale
        self.weights = np.ones(3)

    def __call__(self, p):
        return {"t": T, "x": self.scale * p["a"] * np.ones_like(T) * self.weights[0]}


class Stop(Exception):
    pass


def _stopped_after(n):
    seen = []

    def on_evaluation(ev):
        seen.append(ev)
        if len(seen) == n:
            raise Stop

    return on_evaluation


def _task(fn, **kw):
    return stlopt.Task(spec=SPEC, parameters=PARAMS, simulate=fn, **kw)


def _run(task, db, **kw):
    return stlopt.optimize(task, metric="space", optimizer="random", budget=6, seed=3, db=db,
                           study="s", **kw)


def test_a_changed_global_does_not_continue_the_stored_run(tmp_path, monkeypatch):
    """Before: stopped after 3 evaluations with GAIN = 1.0, resumed with 2.0, the run
    stored half of each."""
    db = tmp_path / "r.db"
    with pytest.raises(Stop):
        _run(_task(sim), db, on_evaluation=_stopped_after(3))
    monkeypatch.setattr(sys.modules[__name__], "GAIN", 2.0)
    with pytest.raises(stlopt.Error) as info:
        _run(_task(sim), db)
    message = str(info.value)
    assert "-# simulate global GAIN = 1.0" in message
    assert "+# simulate global GAIN = 2.0" in message
    monkeypatch.setattr(sys.modules[__name__], "GAIN", 1.0)
    resumed = _run(_task(sim), db)  # the simulator that made it: continues
    whole = stlopt.optimize(_task(sim), metric="space", optimizer="random", budget=6, seed=3)
    assert [e.value for e in resumed.evaluations] == [e.value for e in whole.evaluations]


def test_a_global_read_by_a_helper_is_part_of_the_identity(monkeypatch):
    before = _task(via_helper).text
    monkeypatch.setattr(sys.modules[__name__], "GAIN", 3.0)
    after = _task(via_helper).text
    assert "# simulate global helper: global GAIN = 1.0" in before
    assert "# simulate global helper: global GAIN = 3.0" in after


@pytest.mark.parametrize("old, new, line", [
    (closing(1.0), closing(2.0), "closure scale = "),
    (functools.partial(scaled, scale=1.0), functools.partial(scaled, scale=2.0),
     "partial keyword scale = "),
    (functools.partial(scaled_first, 1.0), functools.partial(scaled_first, 2.0),
     "partial argument 1 = "),
    (Sim(1.0), Sim(2.0), "instance.scale = "),
])
def test_closure_defaults_partials_and_instance_state_are_part_of_the_identity(
        tmp_path, old, new, line):
    db = tmp_path / "r.db"
    first = _run(_task(old), db)
    with pytest.raises(stlopt.Error) as info:
        _run(_task(new), db)
    assert f"+# simulate {line}2.0" in str(info.value), str(info.value)
    again = _run(_task(old), db)  # the same values in a new object: the same run
    assert [e.value for e in again.evaluations] == [e.value for e in first.evaluations]


def test_a_changed_default_is_refused(tmp_path):
    def fn(p, scale=1.0):
        return {"t": T, "x": scale * p["a"] * np.ones_like(T)}

    db = tmp_path / "r.db"
    _run(_task(fn), db)
    fn.__defaults__ = (2.0,)
    with pytest.raises(stlopt.Error, match=r"\+# simulate default scale = 2\.0"):
        _run(_task(fn), db)


def test_an_array_state_change_is_refused():
    a, b = Sim(1.0), Sim(1.0)
    b.weights[1] = 1.0 + 1e-15
    assert fingerprint(a).digest() == fingerprint(Sim(1.0)).digest()
    assert fingerprint(a).digest() != fingerprint(b).digest()


def test_partials_and_instances_have_the_same_identity_in_every_process(tmp_path):
    """Before: their identity held a memory address, so every resume was refused."""
    (tmp_path / "simmod.py").write_text(textwrap.dedent("""
        import functools
        import numpy as np
        import stlopt

        T = np.arange(11) * 0.1
        SETTINGS = {"names": {"b", "a", "c"}, "k": [1, 2.5]}

        def scaled(p, scale):
            return {"t": T, "x": scale * p["a"] * np.ones_like(T)}

        class Sim:
            def __init__(self, scale):
                self.scale = scale
                self.rng = np.random.default_rng(5)
                self.settings = SETTINGS

            def __call__(self, p):
                return {"t": T, "x": self.scale * p["a"] * np.ones_like(T)}

        for fn in (functools.partial(scaled, scale=2.0), Sim(2.0), Sim(2.0).__call__):
            print(stlopt.Task(spec="F[0, 1] x > 1", parameters=[("a", 0, 2)],
                              simulate=fn).text)
    """))
    texts = []
    for seed in ("1", "2"):
        out = subprocess.run([sys.executable, "simmod.py"], cwd=tmp_path, text=True,
                             capture_output=True, env={"PYTHONHASHSEED": seed,
                                                       "PATH": "/usr/bin:/bin",
                                                       "PYTHONPATH": ":".join(sys.path)})
        assert out.returncode == 0, out.stderr
        texts.append(out.stdout)
    assert texts[0] == texts[1]
    assert " at 0x" not in texts[0]
    assert "# simulate instance.scale = 2.0" in texts[0]
    assert "# simulate self.scale = 2.0" in texts[0]


LOCK = threading.Lock()


def locked(p):
    with LOCK:
        return {"t": T, "x": p["a"] * np.ones_like(T)}


def test_an_identity_that_cannot_be_established_needs_a_version(tmp_path):
    db = tmp_path / "r.db"
    task = _task(locked)
    stlopt.optimize(task, metric="space", optimizer="random", budget=3)  # no store: fine
    with pytest.raises(stlopt.Error) as info:
        _run(task, db)
    message = str(info.value)
    assert "global LOCK (a _thread.lock, whose state cannot be read" in message
    assert 'version="..."' in message
    first = _run(_task(locked, version="lock-1"), db)
    again = _run(_task(locked, version="lock-1"), db)
    assert [e.value for e in again.evaluations] == [e.value for e in first.evaluations]
    with pytest.raises(stlopt.Error, match=r'\+# simulate version = "lock-2"'):
        _run(_task(locked, version="lock-2"), db)
    with pytest.raises(stlopt.Error, match="version: expected a one-line name"):
        _task(locked, version="")


def test_a_plain_function_keeps_its_former_identity():
    """A function that closes over nothing keeps the text stlopt wrote before (its
    stored runs resume after the upgrade)."""
    def plain(p):
        return {"t": p["a"]}

    text = _task(plain).text
    assert text.splitlines()[1].startswith("# simulate source sha256 ")
    assert text.splitlines()[1].endswith("; simulate_batch none; dt None")
    assert text.splitlines()[2] == "[task]"
