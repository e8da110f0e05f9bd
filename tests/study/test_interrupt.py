"""Ctrl-C and SIGKILL stop a study at once (issue 27, item 3).

Before: SIGINT with 611 evaluations stored let the study go on to 1,781 evaluations and
exit 19.7 s later, printing worker tracebacks or runs shown as "errored"; after a
SIGKILL of the study process, its orphan workers wrote 4-7 more evaluations over 2-3 s.
"""

from __future__ import annotations

import os
import random
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_study import TINY, _children, _evaluations, dump

from stlopt.study.config import study_from_toml
from stlopt.study.execute import run_study

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")

# 2 metrics x 2 optimisers x 10 seeds x 60 = 2,400 evaluations: long enough for 20 stops
TEXT = TINY.replace("budget = 10", "budget = 60").replace("seeds = 2", "seeds = 10")
TOTAL = 2400
STOPS = 20


def _alive(pids: set[int]) -> list[int]:
    out = []
    for pid in pids:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            out.append(pid)
    return out


def _default_sigint() -> None:
    """In the child: Ctrl-C's default action, whatever the test runner inherited (a
    shell's background job, `nohup`, starts with SIGINT ignored, and Python then keeps
    ignoring it, as a detached study should)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(spec: Path, db: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "stlopt.cli", "study", str(spec), "--db",
                             str(db), "--workers", "2", "--no-progress"],
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)


def _wait_for_evaluations(proc: subprocess.Popen, db: Path, more_than: int) -> bool:
    deadline = time.time() + 90
    while time.time() < deadline and proc.poll() is None:
        if db.exists() and _evaluations(db) > more_than:
            return True
        time.sleep(0.05)
    return False


def _stop(proc: subprocess.Popen, db: Path, how: str) -> tuple[float, str]:
    """Send the signal; the seconds until the study and its workers are gone, and its
    stderr. ``group``: to the whole process group, as a terminal's Ctrl-C does."""
    workers = _children(proc.pid)
    sig = signal.SIGINT if how.startswith("int") else signal.SIGKILL
    t0 = time.perf_counter()
    if how.endswith("group"):
        os.killpg(proc.pid, sig)
    else:
        os.kill(proc.pid, sig)
    _, err = proc.communicate(timeout=60)
    while _alive(workers) and time.perf_counter() - t0 < 10:
        time.sleep(0.01)
    gone = time.perf_counter() - t0
    assert not _alive(workers), f"workers {_alive(workers)} outlived the study ({how})"
    return gone, err


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    db = tmp_path_factory.mktemp("clean") / "clean.db"
    run_study(study_from_toml(TEXT), db, workers=2, progress=False)
    return db


def test_ctrl_c_stops_the_study_at_once_and_says_how_to_resume(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(TEXT)
    db = tmp_path / "r.db"
    proc = _start(spec, db)
    assert _wait_for_evaluations(proc, db, 20), "the study never started"
    gone, err = _stop(proc, db, "int-group")
    stored = _evaluations(db)
    assert proc.returncode == 130, err
    assert gone < 1.5, f"the study took {gone:.2f} s to stop"
    assert "Traceback" not in err and "errored" not in err and "failed" not in err, err
    found = re.search(rf"interrupted: (\d+) of {TOTAL} evaluations stored, (\d+) of 40 "
                      r"runs finished", err)
    assert found, err
    assert int(found.group(1)) == stored  # what it says is what is in the store
    assert f"run the same study on {db} again to resume" in err
    time.sleep(1.0)
    assert _evaluations(db) == stored  # nothing is written after the stop


def test_stopped_at_random_moments_nothing_is_written_after_and_the_resume_is_exact(
        tmp_path, clean):
    """SIGINT or SIGKILL, to the study process alone or to its whole group, at random
    moments (some while it starts), 20 times; after each stop nothing more is written,
    then the resumed study equals an uninterrupted one, evaluation for evaluation.
    SIGKILL ends the process at once; the time a Ctrl-C takes is measured."""
    spec = tmp_path / "s.toml"
    spec.write_text(TEXT)
    db = tmp_path / "r.db"
    rng = random.Random(27)
    stops, slowest = 0, 0.0
    for attempt in range(STOPS + 4):  # a few spare, should a start finish the study
        if stops == STOPS:
            break
        before = _evaluations(db) if db.exists() else 0
        proc = _start(spec, db)
        if attempt % 3 == 2:  # SIGKILL while it starts: imports, registering, spawning
            time.sleep(rng.uniform(0.5, 4.0))
        elif not _wait_for_evaluations(proc, db, before):
            proc.communicate(timeout=300)
            break  # finished before it could be stopped
        else:
            time.sleep(rng.uniform(0.0, 0.5))
        if proc.poll() is not None:
            proc.communicate()
            break
        how = rng.choice(["int-group", "int-alone", "kill-group", "kill-alone"]
                         if attempt % 3 != 2 else ["kill-group", "kill-alone"])
        gone, err = _stop(proc, db, how)
        stored = _evaluations(db) if db.exists() else 0
        if how.startswith("int"):
            assert proc.returncode == 130 and "Traceback" not in err, (how, err)
            assert f"interrupted: {stored} of {TOTAL} evaluations stored" in err, (how, err)
            slowest = max(slowest, gone)
        time.sleep(0.5)
        assert (_evaluations(db) if db.exists() else 0) == stored, \
            f"written after the stop ({how})"
        stops += 1
    assert stops == STOPS, f"the study finished after {stops} stops, before {STOPS}"
    assert slowest < 1.5, f"a Ctrl-C took {slowest:.2f} s to end the study"
    final = subprocess.run([sys.executable, "-m", "stlopt.cli", "study", str(spec), "--db",
                            str(db), "--workers", "2", "--no-progress"],
                           capture_output=True, text=True, timeout=300)
    assert final.returncode == 0, final.stderr
    assert dump(db) == dump(clean)
