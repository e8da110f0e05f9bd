"""The study report's figures (matplotlib, Agg), each a function of the store.

Paper figures: Fig. 1 end-effector paths per evaluation coloured by iteration with
the regions and the best evaluation in red; Fig. 2 robustness against the (x, y) of
each waypoint; Fig. 3 the BO surrogate (GP mean and standard deviation) over region
B's waypoint at the end of a run; Fig. 4 distance to region C during its window per
evaluation. Beyond the paper: best-so-far curves with 95% confidence bands, and the
empirical distribution of TS.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..tasks import Task
from ..tasks.regions import Region, regions
from .episode import COLORS

__all__ = ["fig_paths", "fig_waypoints", "fig_surrogate", "fig_distance", "fig_convergence",
           "fig_ts_ecdf", "box_distance"]


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _patches(ax: Any, regs: Sequence[Region], *, label: bool = True,
             only: int | None = None) -> None:
    """Region boxes in their colours (``only``: just region number ``only``)."""
    from matplotlib.patches import Rectangle

    for i, (reg, color) in enumerate(zip(regs, COLORS, strict=False)):
        if only is not None and i != only:
            continue
        if "x" in reg.box and "y" in reg.box:
            (x0, x1), (y0, y1) = reg.box["x"], reg.box["y"]
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=color, alpha=0.3, lw=0))
            if label:
                ax.annotate(f"{reg.label} [{reg.window[0]:g}, {reg.window[1]:g}] s", (x1, y1),
                            fontsize=7)


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=100)
    _plt().close(fig)
    return path


def fig_paths(task: Task, traces: list[Any], values: list[float], path: Path,
              title: str) -> Path:
    """Fig. 1: every evaluation's path, darker = later, the best in red."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 5), layout="constrained")
    _patches(ax, regions(task.formula))
    cmap = plt.get_cmap("Blues")
    n = len(traces)
    best = int(np.argmax(values))
    for i, tr in enumerate(traces):
        ax.plot(tr["x"], tr["y"], color=cmap(0.25 + 0.75 * i / max(1, n - 1)), lw=0.8)
    ax.plot(traces[best]["x"], traces[best]["y"], color="red", lw=2,
            label=f"best (evaluation {best + 1})")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(title, fontsize=9)
    return _save(fig, path)


def fig_waypoints(task: Task, params: np.ndarray, values: Sequence[float], path: Path,
                  title: str) -> Path:
    """Fig. 2: the metric's value at each waypoint position the optimiser tried."""
    plt = _plt()
    regs = regions(task.formula)
    fig, axes = plt.subplots(1, 3, figsize=(12, 4), layout="constrained", sharey=True)
    names = list(task.param_names)
    vmin, vmax = float(np.min(values)), float(np.max(values))
    sc = None
    for i, ax in enumerate(axes):
        xi, yi = names.index(f"x{i + 1}"), names.index(f"y{i + 1}")
        _patches(ax, regs, only=i)
        sc = ax.scatter(params[:, xi], params[:, yi], c=values, cmap="viridis", vmin=vmin,
                        vmax=vmax, s=18, edgecolors="k", linewidths=0.3)
        ax.set_xlabel(f"x{i + 1} [m]")
        ax.set_title(f"waypoint {i + 1}" + (f" (region {regs[i].label})" if i < len(regs)
                                             else ""), fontsize=9)
        ax.set_xlim(task.lower[xi], task.upper[xi])
        ax.set_ylim(task.lower[yi], task.upper[yi])
    axes[0].set_ylabel("y [m]")
    fig.colorbar(sc, ax=axes, label="robustness")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def fig_surrogate(task: Task, X: np.ndarray, Y: np.ndarray, path: Path, title: str,
                  waypoint: int = 2) -> Path:
    """Fig. 3: the GP (fitted on the run's evaluations, as BO saw them at the end) over
    waypoint ``waypoint``'s (x, y), the other parameters at the best evaluation."""
    import torch

    from ..optim.bo import BayesOpt

    plt = _plt()
    bo = BayesOpt(task.dim, seed=0)
    for x, y in zip(X, Y, strict=True):
        bo.tell(x, float(y))
    model = bo.fit()
    names = list(task.param_names)
    xi, yi = names.index(f"x{waypoint}"), names.index(f"y{waypoint}")
    g = np.linspace(0, 1, 60)
    U, V = np.meshgrid(g, g)
    base = X[int(np.argmax(Y))]
    grid = np.tile(base, (U.size, 1))
    grid[:, xi], grid[:, yi] = U.ravel(), V.ravel()
    with torch.no_grad():
        post = model.posterior(torch.tensor(grid, dtype=torch.float64))
        mean = post.mean.numpy().reshape(U.shape)
        std = post.variance.clamp_min(0).sqrt().numpy().reshape(U.shape)
    px = task.lower[xi] + U * (task.upper[xi] - task.lower[xi])
    py = task.lower[yi] + V * (task.upper[yi] - task.lower[yi])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), layout="constrained")
    for ax, data, label, cmap in ((axes[0], -mean, "GP mean of the cost (-robustness)",
                                   "viridis"), (axes[1], std, "GP standard deviation", "magma")):
        im = ax.contourf(px, py, data, levels=30, cmap=cmap)
        fig.colorbar(im, ax=ax, label=label)
        _patches(ax, regions(task.formula), only=waypoint - 1)
        phys = task.from_unit(X)
        ax.scatter(phys[:, xi], phys[:, yi], s=8, c="w", edgecolors="k", linewidths=0.3)
        ax.set_xlabel(f"x{waypoint} [m]")
        ax.set_ylabel(f"y{waypoint} [m]")
    k = np.unravel_index(np.argmin(-mean), mean.shape)
    axes[0].plot(px[k], py[k], "o", color="lime", ms=8, label="minimum of the mean cost")
    axes[0].legend(fontsize=8, loc="lower left")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def box_distance(trace: Any, region: Region) -> float:
    """Smallest distance (m) of the path to the region's box during its time window."""
    t = trace.t
    k = (t >= region.window[0] - 1e-9) & (t <= region.window[1] + 1e-9)
    d2 = np.zeros(int(k.sum()))
    for ch, (lo, hi) in region.box.items():
        v = np.asarray(trace[ch])[k]
        d2 += np.maximum(0.0, np.maximum(lo - v, v - hi)) ** 2
    return float(np.sqrt(d2.min())) if d2.size else math.inf


def fig_distance(series: dict[str, list[float]], path: Path, title: str) -> Path:
    """Fig. 4: distance to a region during its window, per evaluation, one line per run."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    for label, d in series.items():
        ax.plot(np.arange(1, len(d) + 1), d, lw=1.2, label=label, marker=".", ms=3)
    ax.set_xlabel("evaluation")
    ax.set_ylabel("distance to region C in [13, 15] s [m]")
    ax.set_yscale("symlog", linthresh=1e-3)
    ax.legend(fontsize=7, ncol=2)
    ax.set_title(title, fontsize=9)
    return _save(fig, path)


def _band(curves: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    mean = curves.mean(axis=0)
    if curves.shape[0] < 2:
        return mean, mean, mean
    from scipy.stats import t

    half = t.ppf(0.975, curves.shape[0] - 1) * curves.std(axis=0, ddof=1) / np.sqrt(
        curves.shape[0])
    return mean, mean - half, mean + half


def fig_convergence(curves: dict[tuple[str, str], np.ndarray], path: Path) -> Path:
    """Best-so-far space robustness (a common scale for every metric) per optimiser."""
    plt = _plt()
    optimizers = sorted({o for _, o in curves})
    fig, axes = plt.subplots(1, len(optimizers), figsize=(5 * len(optimizers), 4),
                             layout="constrained", sharey=True, squeeze=False)
    for ax, opt in zip(axes[0], optimizers, strict=True):
        for (metric, o), c in sorted(curves.items()):
            if o != opt:
                continue
            mean, lo, hi = _band(c)
            x = np.arange(1, c.shape[1] + 1)
            line, = ax.plot(x, mean, lw=1.3, label=metric)
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.15)
        ax.axhline(0, color="k", lw=0.6, ls="--")
        ax.set_title(opt)
        ax.set_xlabel("evaluation")
    axes[0][0].set_ylabel("best space robustness so far (mean, 95% CI)")
    axes[0][-1].legend(fontsize=8, title="optimised metric")
    return _save(fig, path)


def fig_ts_ecdf(ts: dict[tuple[str, str], list[int | None]], budget: int, path: Path) -> Path:
    """Fraction of runs that have succeeded by each evaluation."""
    plt = _plt()
    optimizers = sorted({o for _, o in ts})
    fig, axes = plt.subplots(1, len(optimizers), figsize=(5 * len(optimizers), 4),
                             layout="constrained", sharey=True, squeeze=False)
    grid = np.arange(1, budget + 1)
    for ax, opt in zip(axes[0], optimizers, strict=True):
        for (metric, o), values in sorted(ts.items()):
            if o != opt:
                continue
            arr = np.array([np.inf if v is None else v for v in values])
            ax.step(grid, [(arr <= g).mean() for g in grid], where="post", label=metric)
        ax.set_title(opt)
        ax.set_xlabel("evaluation")
        ax.set_ylim(-0.02, 1.02)
    axes[0][0].set_ylabel("fraction of runs satisfied by then (ECDF of TS)")
    axes[0][-1].legend(fontsize=8)
    return _save(fig, path)
