"""A seeded run gives the same evaluations from Python, the command line and a study's
pool worker: each pins BLAS and torch to one thread (a GP fit's sums depend on how BLAS
splits them), so a run resumed another way is never mixed."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import stlopt
from stlopt.study.config import study_from_toml
from stlopt.study.execute import run_study
from stlopt.study.store import Store
from stlopt.tasks import packaged_task

BUDGET = 9


@pytest.mark.parametrize("optimizer", ["bo", "tbo"])
def test_python_cli_and_worker_make_the_same_run(tmp_path, optimizer):
    from threadpoolctl import threadpool_limits

    with threadpool_limits(2):  # the caller's setting: the run pins its own
        py = stlopt.optimize(packaged_task("paper"), metric="space", optimizer=optimizer,
                             budget=BUDGET, seed=11)
    py_values = [e.value for e in py.evaluations]

    task_file = Path(stlopt.__file__).parent / "tasks" / "paper.toml"
    out = subprocess.run(
        [sys.executable, "-m", "stlopt.cli", "optimize", str(task_file),
         "--metric", "space", "--optimizer", optimizer, "--budget", str(BUDGET),
         "--seed", "11", "--json", "--no-progress"],
        capture_output=True, text=True, check=True)
    cli_values = json.loads(out.stdout)["values"]

    study = study_from_toml(f"""
[study]
name = "identity"
task = "paper"
budget = {BUDGET}
seeds = [11]
metrics = ["space"]
optimizers = ["{optimizer}"]
""")
    db = tmp_path / "s.db"
    run_study(study, db, workers=2)
    store = Store(db)
    (run,) = store.runs()
    worker_values = [e.value for e in store.evaluations(run["id"])]
    store.close()
    assert py_values == cli_values == worker_values
    assert len(set(np.round(py_values, 12))) > 1
