"""Draw every figure the documentation shows, from stlopt itself (matplotlib, Agg).

    python docs/gen_figures.py                 # into docs/figures/
    python docs/gen_figures.py --out DIR       # elsewhere (the build test does)

Nothing in the site is a pasted picture: each image is computed here from the
library's own tasks, environments and metrics, so it shows what the code does today.
``make docs`` runs this before ``mkdocs build``; ``tests/test_docs.py`` checks that
every image a page shows is in `FIGURES`. Needs the ``plot`` extra (matplotlib).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

import stlopt

OUT = Path(__file__).resolve().parent / "figures"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.spines.top": False,
                         "axes.spines.right": False})
    return plt


def paper_task(path: Path) -> None:
    """The paper task's regions (read off its specification) and two planar episodes."""
    from stlopt.episodes import SATISFYING
    from stlopt.report.figures import draw_regions
    from stlopt.tasks import paper_task
    from stlopt.tasks.regions import regions

    plt = _plt()
    task = paper_task()
    env = task.make_env("planar")
    runs = {"nominal parameters (violate)": env.run(task.nominal),
            "a satisfying set": env.run(task.params_from(SATISFYING))}
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(9.5, 3.9), layout="constrained",
                                 width_ratios=(1, 1.25))
    draw_regions(ax, regions(task.formula, task.spec), ("x", "y"))
    for (label, tr), color in zip(runs.items(), ("tab:red", "tab:blue"), strict=True):
        x, y = np.asarray(tr.channels["x"]), np.asarray(tr.channels["y"])
        ok = bool(stlopt.satisfied(task.formula, tr))
        ax.plot(x, y, color=color, lw=1.4, label=f"{label}: satisfied {ok}")
        bx.plot(tr.t, x, color=color, lw=1.2)
        bx.plot(tr.t, y, color=color, lw=1.2, ls="--")
    ax.plot(*task.env_settings.get("planar", {}).get("home", (0.5, 0.0)), "ko", ms=4)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7, loc="lower left")
    ax.set_title("paper task on the planar environment", fontsize=9)
    for a, b, name in ((3, 4, "A"), (8, 10, "B"), (13, 15, "C")):
        bx.axvspan(a, b, color="0.85", lw=0)
        bx.text((a + b) / 2, 0.78, name, ha="center", fontsize=8)
    bx.set_xlabel("t (s)")
    bx.set_ylabel("x (solid), y (dashed)")
    bx.set_ylim(-0.35, 0.85)
    bx.set_title("the same episodes against time; grey: the windows of F", fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def signal(path: Path) -> None:
    """A trace and its robustness signal (at="all") under three metrics."""
    plt = _plt()
    dt = 0.01
    t = np.arange(0, 6 + dt / 2, dt)
    x = 0.6 * np.sin(1.3 * t) + 0.25 * np.sin(4.1 * t + 0.5)
    trace = stlopt.Trace.from_arrays(dt=dt, x=x)
    spec = "F[0, 1] x > 0.5"
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(8, 4.6), sharex=True, layout="constrained")
    ax.plot(t, x, color="k", lw=1.2)
    ax.axhline(0.5, color="0.5", ls=":", lw=1)
    ax.set_ylabel("x")
    ax.set_title(f"trace x(t) and the robustness signal of {spec}", fontsize=9)
    for metric, color in (("space", "tab:blue"), ("smooth", "tab:orange"), ("new", "tab:green")):
        sig = stlopt.robustness(spec, trace, metric, at="all")
        bx.plot(sig.t, sig.values, color=color, lw=1.3, label=metric)
    sat = stlopt.satisfied(spec, trace, at="all")
    bx.fill_between(sat.t, -1.2, 0.6, where=np.asarray(sat.values), color="0.9", lw=0,
                    label="satisfied")
    bx.axvspan(t[sig.n_complete - 1], t[-1], color="tab:red", alpha=0.08, lw=0,
               label="window clipped")
    bx.axhline(0, color="k", lw=0.6)
    bx.set_ylim(-1.2, 0.6)
    bx.set_xlabel("t (s)")
    bx.set_ylabel("robustness")
    bx.legend(fontsize=7, ncols=5, loc="lower left")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def and_operators(path: Path) -> None:
    """Each metric's AND of two predicates, x > 0 & y > 0, at y = 0.3, against x."""
    plt = _plt()
    x = np.linspace(-1, 1, 801)
    trace = stlopt.Trace.from_arrays(dt=1.0, x=x[:, None], y=np.full((x.size, 1), 0.3))
    fig, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
    styles = {"space": {"lw": 2.4, "color": "0.3"}, "lse": {}, "smooth": {},
              "agm": {}, "new": {}}
    for metric, style in styles.items():
        params = {"scale": 1.0} if metric == "agm" else {}
        v = stlopt.robustness("x > 0 & y > 0", trace, metric, **params)
        ax.plot(x, np.asarray(v), label=metric, lw=style.get("lw", 1.3),
                color=style.get("color"))
    ax.axhline(0, color="k", lw=0.6)
    ax.axvline(0, color="k", lw=0.6)
    ax.set_xlabel("x  (the value of the first predicate; the second is y = 0.3)")
    ax.set_ylabel("robustness of x > 0 & y > 0")
    ax.legend(fontsize=8, ncols=5, loc="upper left")
    ax.set_title("one AND under five metrics (default parameters; agm with scale 1)",
                 fontsize=9)
    fig.savefig(path, dpi=110)
    plt.close(fig)


FIGURES: dict[str, Callable[[Path], None]] = {
    "paper-task.png": paper_task,
    "signal.png": signal,
    "and-operators.png": and_operators,
}


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT, help="folder (default docs/figures)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for name, draw in FIGURES.items():
        draw(args.out / name)
    print(f"drew {len(FIGURES)} figures into {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
