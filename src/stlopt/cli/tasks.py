"""``stlopt simulate``, ``optimize`` and ``study``: the commands that run a task."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .common import (
    _TASK_HELP,
    UsageError,
    _csv,
    _fmt,
    _output,
    _parse_assignments,
    _parse_params,
    _progress,
    _table,
)

if TYPE_CHECKING:
    from tqdm import tqdm

    from ..study.loop import Evaluation


# ------------------------------------------------------------------- simulate
def _simulate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("task", help=_TASK_HELP)
    p.add_argument("--env", default=None,
                   help="an environment the task can run on (default: the task's)")
    which = p.add_mutually_exclusive_group()
    which.add_argument("--nominal", action="store_true", help="the task's nominal parameters "
                       "(the default)")
    which.add_argument("--params", default=None, metavar="d1=5,d2=5,...",
                       help="parameter values; unnamed ones keep their nominal value")
    p.add_argument("--seed", type=int, default=None, help="seed of the execution noise")
    p.add_argument("--plot", default=None, metavar="PNG", help="draw the path and x(t), y(t)")
    p.add_argument("--render", default=None, metavar="PNG",
                   help="a picture of the arm with the regions and the path (panda only)")
    p.add_argument("--out", default=None, metavar="CSV", help="write the trace")


def _simulate_run(args: argparse.Namespace) -> dict[str, object]:
    import time as _time

    from ..scoring import score
    from ..tasks import task_from_ref

    task = task_from_ref(args.task)
    params = task.params_from(_parse_assignments(args.params) if args.params else {})
    if args.seed is not None:
        from ..study.loop import check_seed

        check_seed(args.seed)
    outputs = {k: _output(getattr(args, k)) for k in ("plot", "render", "out")
               if getattr(args, k)}
    for k in ("plot", "render"):
        if k in outputs and outputs[k].suffix.lower() != ".png":
            raise UsageError(f"--{k} writes a PNG image: give a file name ending in .png, "
                             f"not {str(outputs[k])!r}")
    if "render" in outputs and not task.env_info(args.env).renders:
        from ..envs import ENVIRONMENTS

        able = ", ".join(n for n, e in ENVIRONMENTS.items() if e.renders)
        raise UsageError(f"--render needs an environment that renders ({able}), not "
                         f"{args.env or task.environment!r}")
    env = task.make_env(args.env)
    start = _time.perf_counter()
    trace = env.run(params, seed=args.seed)
    sim_seconds = _time.perf_counter() - start
    result: dict[str, object] = {
        "task": task.name, "environment": env.name,
        "params": dict(zip(task.param_names, map(float, params), strict=True)),
        "seed": args.seed, "samples": trace.T, "duration": trace.t_end,
        "sim_seconds": sim_seconds,
        "metrics": {},
    }
    from ..errors import HorizonError

    try:
        scores = score(task.formula, trace, task.metric_params)
    except HorizonError as exc:  # at='all' is not this command's: the episode is short
        raise HorizonError(str(exc).replace("use a longer trace, or at='all' for the clipped "
                                            "signal", f"lengthen the episode (the "
                                            f"{env.name} environment's duration setting)")
                           ) from None
    result["satisfied"] = scores.satisfied
    for name, value in scores.values.items():  # a metric that cannot score says why
        result["metrics"][name] = value if value is not None else f"n/a: {scores.reasons[name]}"
    if args.plot:
        from ..report.episode import plot_episode

        result["plot"] = str(plot_episode(trace, task.formula, outputs["plot"],
                                          title=f"{task.name} on {env.name}", spec=task.spec))
    if args.render:
        result["render"] = str(env.render(params, outputs["render"], formula=task.formula,
                                          trace=trace))
    if args.out:
        outputs["out"].write_text(_csv({"t": trace.t, **{k: np.asarray(v) for k, v in
                                                         trace.channels.items()}}))
        result["out"] = args.out
    return result


def _simulate_show(result: dict[str, object]) -> str:
    params = ", ".join(f"{k}={v:g}" for k, v in result["params"].items())
    rows = [(m, v) for m, v in result["metrics"].items()]
    lines = [f"{result['task']} on {result['environment']}: {params}",
             f"{result['samples']} samples over {result['duration']:g} s, simulated in "
             f"{result['sim_seconds']:.3f} s", "", _table(["metric", "robustness"], rows),
             f"satisfied: {_fmt(result['satisfied'])}"]
    lines += [f"wrote {result[k]}" for k in ("plot", "render", "out") if k in result]
    return "\n".join(lines)


# ------------------------------------------------------------------- optimize
def _optimize_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("task", help=_TASK_HELP)
    p.add_argument("--metric", default="space", help="the metric to maximise (default: space, "
                   "as for eval and monitor)")
    from ..optim import OPTIMIZERS

    p.add_argument("--optimizer", default="auto",
                   help=f"one of {', '.join(OPTIMIZERS)} (default auto: chosen from the "
                   "task's parameters, the budget and the metric, and printed)")
    p.add_argument("--budget", type=int, default=60, help="evaluations (default 60)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--env", default=None,
                   help="an environment the task can run on (default: the task's)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter of the metric, e.g. k=20 for lse (repeatable)")
    p.add_argument("--option", action="append", default=[], metavar="NAME=VALUE",
                   help="an optimiser option, e.g. sigma0=0.3 (repeatable)")
    p.add_argument("--db", default=None, help="store the run's evaluations in this SQLite file")
    p.add_argument("--study", default=None, help="with --db: the study the run is stored in "
                   "(default optimize-TASK-ENV)")
    p.add_argument("--threads", type=int, default=1, help="simulate the points of one batch "
                   "(--option batch=Q, a CMA-ES generation) on this many threads (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _optimize_run(args: argparse.Namespace) -> dict[str, object]:
    from ..study.execute import single_thread
    from ..study.loop import RunConfig, check_config, check_seed, run_optimization
    from ..tasks import task_from_ref

    single_thread()  # one BLAS / torch thread, as in study workers
    task = task_from_ref(args.task)
    check_seed(args.seed)
    if args.budget < 1:
        raise UsageError(f"--budget must be at least 1 evaluation, got {args.budget}")
    spec = RunConfig(task=task, metric=args.metric, optimizer=args.optimizer, seed=args.seed,
                   budget=args.budget, env=args.env, metric_params=_parse_params(args.param),
                   options=_parse_params(args.option))
    if args.study and not args.db:
        raise UsageError("--study names where --db stores the run: give --db too")
    if args.threads < 1:
        raise UsageError(f"--threads must be at least 1, got {args.threads}")
    task.env_info(spec.env_name)  # an unknown or unsuitable environment, before any work
    check_config(spec)  # bad options, metric parameters: one line, before the progress bar
    bars: list[tqdm] = []
    state = {"best": -math.inf, "sat": False}

    def before(done: list[Evaluation]) -> None:  # the stored evaluations of a resumed run
        state["best"] = max((e.value for e in done), default=-math.inf)
        state["sat"] = any(e.satisfied for e in done)
        bars.append(_progress(args.budget, initial=len(done),
                              disable=args.no_progress or args.json))

    def seen(ev: Evaluation) -> None:
        state["best"] = max(state["best"], ev.value)
        state["sat"] = state["sat"] or ev.satisfied
        sat = "yes" if state["sat"] else "no"
        bars[0].set_postfix_str(f"best {state['best']:.4g}, satisfied {sat}")
        bars[0].update(1)

    try:
        if args.db:
            from ..api import run_stored

            result = run_stored(spec, args.db, study=args.study, on_evaluation=seen,
                                before=before, threads=args.threads)
        else:
            before([])
            result = run_optimization(spec, on_evaluation=seen, threads=args.threads)
    finally:
        for bar in bars:
            bar.close()
    best = result.best
    return {
        "task": task.name, "environment": spec.env_name, "metric": spec.metric,
        "optimizer": spec.optimizer, "seed": spec.seed, "budget": spec.budget,
        "best_value": best.value, "best_index": best.index + 1,
        "best_params": dict(zip(task.param_names, map(float, best.params), strict=True)),
        "best_satisfied": best.satisfied,
        "SR": result.success_rate, "TS": result.first_success,
        "wall_time": result.wall_time, "db": args.db,
        "optimizer_choice": result.stop.get("auto"),
        "optimizer_notes": {k: v for k, v in result.stop.items() if k != "auto"},
        "values": [e.value for e in result.evaluations],
        "satisfied": [e.satisfied for e in result.evaluations],
    }


def _optimize_show(r: dict[str, object]) -> str:
    params = ", ".join(f"{k}={v:.4g}" for k, v in r["best_params"].items())
    ts = r["TS"] if r["TS"] is not None else "fail"
    choice = r["optimizer_choice"]
    chose = (f"auto chose {choice['optimizer']}: {choice['reason']}" if choice else None)
    return "\n".join(([chose] if chose else []) + [
        f"{r['optimizer']} on {r['task']} ({r['environment']}), metric {r['metric']}, "
        f"seed {r['seed']}: {r['budget']} evaluations in {r['wall_time']:.1f} s",
        f"best {r['metric']} = {r['best_value']:.6g} at evaluation {r['best_index']} "
        f"(satisfied: {_fmt(r['best_satisfied'])})",
        f"best parameters: {params}",
        f"SR = {100 * r['SR']:.1f}% ({sum(r['satisfied'])} of {r['budget']} satisfy), TS = {ts}",
    ] + ([f"optimizer notes: {r['optimizer_notes']}"] if r["optimizer_notes"] else [])
      + ([f"stored in {r['db']}"] if r["db"] else []))


# ------------------------------------------------------------------- study
def _study_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("study", help="a study file (TOML), e.g. examples/paper-study.toml")
    p.add_argument("--workers", type=int, default=2, help="parallel runs (default 2)")
    p.add_argument("--executor", default="local", help="local (process pool), ray, or inline "
                   "(serial, in this process)")
    p.add_argument("--address", default=None, help="with --executor ray: the cluster address")
    p.add_argument("--db", default="results.db", help="the SQLite store (default results.db)")
    p.add_argument("--name", default=None, help="store the study under this name instead of "
                   "the file's [study] name (e.g. after changing it)")
    p.add_argument("--extend", action="store_true", help="allow seeds, metrics, optimizers or "
                   "tasks added to a stored study whose configuration is otherwise unchanged")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _study_run(args: argparse.Namespace) -> dict[str, object]:
    from ..study.config import load_study
    from ..study.execute import run_study
    from ..study.store import Store
    from ..study.summary import cell_records, format_summary, summarize

    study = load_study(args.study)
    if args.name is not None:
        study = study.renamed(args.name)
    if args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    _output(args.db)
    result = run_study(study, args.db, workers=args.workers, executor=args.executor,
                       address=args.address, source=args.study,
                       base=Path(args.study).resolve().parent,
                       progress=not (args.no_progress or args.json), extend=args.extend)
    store = Store(args.db, readonly=True)
    try:
        cells = summarize(store, study.name)
    finally:
        store.close()
    result["table"] = format_summary(cells, "table")
    result["summary"] = cell_records(cells)
    return result


def _study_show(r: dict[str, object]) -> str:
    lines = [f"study {r['study']}: {r['runs']} runs ({r['resumed_from']} already done) in "
             f"{r['wall_time']:.1f} s, stored in {r['db']}", "", r["table"]]
    if r["failed"]:
        lines += ["", f"{len(r['failed'])} run(s) failed:"] + [f"  {e}" for e in r["failed"]]
    if r.get("skipped"):
        cells = ", ".join(f"{c['metric']} on {c['task']}" for c in r["skipped"])
        lines += ["", f"not run (the metric cannot evaluate the task's specification; "
                      f"docs/semantics.md says which formulas each metric takes): {cells}"]
    return "\n".join(lines)
