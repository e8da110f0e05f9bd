import numpy as np
import pytest

from stlopt.study import RunSpec, run_optimization
from stlopt.study.store import Store, StoreError
from stlopt.tasks import paper_task


def test_store_round_trip_and_resume(tmp_path):
    task = paper_task()
    spec = RunSpec(task, "smooth", "cma", seed=2, budget=15)
    full = run_optimization(spec)

    store = Store(tmp_path / "r.db")
    sid = store.study("s", {"a": 1})
    rid = store.run(sid, "k", spec, task_toml="...")
    # first part of the run, as if killed after 7 evaluations
    part = RunSpec(task, "smooth", "cma", seed=2, budget=7)
    run_optimization(part, on_evaluation=lambda ev: store.add(rid, ev))
    assert len(store.evaluations(rid)) == 7
    # resume: the stored evaluations are replayed, the rest computed
    new = []
    resumed = run_optimization(spec, on_evaluation=lambda ev: (store.add(rid, ev),
                                                               new.append(ev)),
                               done=store.evaluations(rid))
    assert len(new) == 8
    stored = store.evaluations(rid)
    assert [e.index for e in stored] == list(range(15))
    np.testing.assert_allclose([e.value for e in stored], [e.value for e in full.evaluations])
    np.testing.assert_allclose(np.array([e.x for e in stored]),
                               np.array([e.x for e in full.evaluations]))
    assert [e.value for e in resumed.evaluations] == [e.value for e in stored]
    store.finish(rid)
    assert store.runs(sid)[0]["state"] == "done"
    assert store.study("s", {}) == sid  # idempotent
    store.close()


def test_store_refuses_foreign_files(tmp_path):
    bad = tmp_path / "x.db"
    bad.write_bytes(b"not a database at all" * 100)
    with pytest.raises(StoreError, match="not a usable stlopt database"):
        Store(bad)
