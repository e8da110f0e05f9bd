"""What a run and a study *are*: canonical, hashed configurations.

A stored run is only worth resuming or reporting if it was made with the same
configuration as the one asked for now. Keys such as ``lse/bo/seed=3`` name a run
but do not identify it: a study edited between two invocations (another budget, a
metric parameter, the task's specification, a newer stlopt) used to continue old
runs with new settings, mixing two experiments in one table. So every run carries
the canonical form of everything that determines its evaluations, and its hash; the
runner and ``stlopt optimize`` both register runs through `run_config`, and a
difference is refused with the list of what changed.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import math
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING

from ..errors import Error

if TYPE_CHECKING:
    from .config import Study
    from .loop import RunConfig

__all__ = ["run_config", "config_hash", "differences", "study_identity", "StudyChangedError",
           "compare_studies"]


class StudyChangedError(Error, ValueError):
    """A study or run re-run on a database that holds it with another configuration."""


def _canonical(value: object) -> object:
    """JSON-stable values: tuples as lists, non-finite numbers as text. Parameters are
    compared after `resolve` has cast them (``k = 10`` and ``k = 10.0`` are one value)."""
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, list | tuple):
        return [_canonical(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)
    try:  # numpy scalars
        return _canonical(value.item())
    except AttributeError:
        return str(value)


def _version() -> str:
    from .. import __version__

    return __version__


def run_config(spec: RunConfig) -> dict[str, object]:
    """Everything that determines a run's evaluations, in canonical form: the task's
    text, the environment, the optimised metric and its resolved parameters (every
    metric is scored, so the task's metric table is in the task text), the optimiser
    and its resolved options, budget, seed and stlopt's version. A Python task whose
    simulator's identity is unknown (`fingerprint.unknown_identity`) has none: refused."""
    from ..optim import OPTIMIZERS
    from ..semantics import METRICS
    from .fingerprint import unknown_identity

    unknown = unknown_identity(spec.task.text)
    if unknown:
        raise Error(
            f"task {spec.task.name!r}: stlopt cannot tell whether its Python simulator is "
            "the one that made a stored run, so it cannot store or resume the run: "
            + "; ".join(unknown) + ". Give stlopt.Task(..., version=\"...\"), a name you "
            "change whenever the simulator's results change (or make those values plain "
            "numbers, arrays or picklable objects)")
    return _canonical({
        "stlopt": _version(),
        "task": spec.task.text,
        "environment": spec.env_name,
        "metric": spec.metric,
        "metric_params": METRICS[spec.metric].resolve_params(spec.params_for(spec.metric)),
        "optimizer": spec.optimizer,
        "options": OPTIMIZERS[spec.optimizer].resolve_options(spec.options),
        "budget": spec.budget,
        "seed": spec.seed,
    })


def config_hash(config: Mapping[str, object]) -> str:
    text = json.dumps(_canonical(config), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def study_identity(study: Study) -> dict[str, object]:
    """A study's configuration: what its runs share (task, environment, budget,
    version) and its grid (seeds; metrics with parameters; optimisers with options)."""
    from ..optim import OPTIMIZERS
    from ..semantics import METRICS

    task = study.task
    return _canonical({
        "stlopt": _version(),
        "task": task.text,
        "environment": study.environment,
        "budget": study.budget,
        "seeds": list(study.seeds),
        "metrics": {m: METRICS[m].resolve_params({
            **METRICS[m].current_names(task.metric_params.get(m, {})),
            **METRICS[m].current_names(study.metric_params.get(m, {}))}) for m in study.metrics},
        "optimizers": {o: OPTIMIZERS[o].resolve_options(study.options.get(o, {}))
                       for o in study.optimizers},
    })


def _show(value: object) -> str:
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= 60 else text[:57] + "..."


def _text_diff(old: str, new: str, limit: int = 6) -> list[str]:
    lines = [ln for ln in difflib.unified_diff(old.splitlines(), new.splitlines(), lineterm="",
                                               n=0) if not ln.startswith(("---", "+++", "@@"))]
    return [f"    {ln}" for ln in lines[:limit]] + (["    ..."] if len(lines) > limit else [])


def differences(old: object, new: object, where: str = "") -> list[str]:
    """Human-readable differences between two canonical configurations."""
    if isinstance(old, Mapping) and isinstance(new, Mapping):
        out = []
        for key in sorted(set(old) | set(new)):
            name = f"{where}.{key}" if where else str(key)
            if key not in old:
                out.append(f"{name}: added {_show(new[key])}")
            elif key not in new:
                out.append(f"{name}: removed (was {_show(old[key])})")
            else:
                out += differences(old[key], new[key], name)
        return out
    if old == new:
        return []
    if isinstance(old, str) and isinstance(new, str) and ("\n" in old or "\n" in new):
        return [f"{where}: changed", *_text_diff(old, new)]
    return [f"{where}: {_show(old)} -> {_show(new)}"]


def removed_added(old: Iterable[object], new: Iterable[object], what: str
                  ) -> tuple[list[str], list[str]]:
    """``what: removed ...`` and ``what: added ...`` lines (each empty where nothing was)
    for two lists: a removal changes a study, an addition extends it."""
    old, new = list(old), list(new)
    gone = [x for x in old if x not in new]
    more = [x for x in new if x not in old]
    return ([f"{what}: removed {', '.join(map(str, gone))}"] if gone else [],
            [f"{what}: added {', '.join(map(str, more))}"] if more else [])


def compare_studies(old: Mapping[str, object], new: Mapping[str, object]
                    ) -> tuple[list[str], list[str]]:
    """(changes, additions) of ``new`` against the stored ``old``. Changes (anything
    shared by runs, a metric's parameters or an optimiser's options, removed seeds or
    cells) always refuse; additions (seeds, metrics, optimisers) are what ``--extend``
    allows."""
    changes, additions = [], []
    for key in sorted(set(old) | set(new)):
        if key in ("seeds", "metrics", "optimizers"):
            continue
        changes += differences(old.get(key), new.get(key), key)
    removed, added = removed_added(list(old.get("seeds", [])), list(new.get("seeds", [])),
                                   "seeds")
    changes += removed
    additions += added
    for group in ("metrics", "optimizers"):
        before, after = old.get(group, {}), new.get(group, {})
        for name in before:
            if name not in after:
                changes.append(f"{group}: removed {name}")
            else:
                changes += differences(before[name], after[name], f"{group}.{name}")
        added = [n for n in after if n not in before]
        if added:
            additions.append(f"{group}: added {', '.join(added)}")
    return changes, additions
