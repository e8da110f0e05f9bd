"""The study report's figures (matplotlib, Agg), each drawn from what a task holds.

The paper's figures, for any task: Fig. 1 the paths of every evaluation in the plane
of two channels (the one the specification's regions are boxes in), darker = later,
the best in red; Fig. 2 robustness against pairs of parameters (`planes`: a waypoint's
two coordinates for a waypoint parameterisation, else consecutive parameters); Fig. 3
a GP surrogate (as BO fits one) over one such pair; Fig. 4 the distance to a region to
reach during its window per evaluation (for a task without one: how far the path left
a region to stay inside). Beyond the paper: best-so-far curves with 95% confidence
bands, and the empirical distribution of TS. Every title and label comes from the
task: channel, parameter and region names, the regions' windows and kinds (to reach,
to stay inside, to avoid), the parameterisation; never a parameter's name pattern.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..tasks import Task
from ..tasks.parameterization import Waypoints
from ..tasks.regions import Region

__all__ = ["fig_paths", "fig_channel_in_time", "fig_planes", "fig_surrogate", "fig_distance",
           "fig_convergence", "fig_ts_ecdf", "box_distance", "box_excursion", "planes", "Plane",
           "draw_regions", "draw_windows"]

COLORS = ("tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive")
_MAX_PLANES = 6  # panels of Fig. 2 (and slices Fig. 3 compares)


def _plt() -> Any:
    """pyplot on the Agg backend; without matplotlib, the error names the extra (from
    Python as from the CLI)."""
    try:
        import matplotlib
    except ModuleNotFoundError as exc:
        from ..extras import missing_extra

        raise missing_extra(exc, "the report's figures") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@dataclass(frozen=True)
class Plane:
    """Two parameters a figure plots against each other: ``title`` names the pair
    (``waypoint 2``), ``a`` and ``b`` are parameter names; ``channels``: the channels
    the pair's values are coordinates in (a waypoint's axes), where the
    specification's regions can be drawn; None for parameters that are no position."""

    title: str
    a: str
    b: str
    channels: tuple[str, str] | None = None


def planes(task: Task, pair: tuple[str, str] | None = None) -> list[Plane]:
    """The pairs of parameters Figs. 2 and 3 show, read off the task's
    parameterisation: for waypoints, each waypoint whose two coordinates along the
    drawn plane ``pair`` (else its first two axes) are both parameters; for any other
    (and waypoints along one axis), consecutive parameters (the last with the one
    before for an odd count). At most six; none for a task of one parameter."""
    names = list(task.param_names)
    p = task.parameterization
    if isinstance(p, Waypoints) and len(p.axes) >= 2:
        axes = pair if pair is not None and set(pair) <= set(p.axes) else tuple(p.axes[:2])
        out = [Plane(f"waypoint {k}", f"{axes[0]}{k}", f"{axes[1]}{k}", (axes[0], axes[1]))
               for k in range(1, p.segments + 1)]
        return [w for w in out if w.a in names and w.b in names][:_MAX_PLANES]
    if len(names) < 2:  # (waypoints along one axis get consecutive parameters too)
        return []
    firsts = list(range(0, len(names) - 1, 2))
    if len(names) % 2:
        firsts.append(len(names) - 2)
    return [Plane(f"parameters {names[i]}, {names[i + 1]}", names[i], names[i + 1])
            for i in firsts][:_MAX_PLANES]


def draw_regions(ax: Any, regs: Sequence[Region], channels: tuple[str, str], *,
                 label: str = "window") -> None:
    """The regions that bound both ``channels`` as boxes: regions to reach filled in
    their colours, regions to stay inside as a dashed outline (an arena is no target,
    and filling it would hide the targets inside it), regions to avoid hatched (grey
    unless the box is also one to reach, as B in ``!B U A & F B``); each box once,
    labelled with its name and windows (``label="name"``: the name only; ``""``: no
    label)."""
    from matplotlib.patches import Circle, Rectangle

    boxes: dict[tuple[str, tuple[float, float], tuple[float, float]], list[Region]] = {}
    for reg in regs:
        bx, by = reg.bounds(channels[0]), reg.bounds(channels[1])
        if bx is not None and by is not None:
            boxes.setdefault((reg.label, bx, by), []).append(reg)
    for i, ((name, (x0, x1), (y0, y1)), same) in enumerate(boxes.items()):
        reach = [r for r in same if r.reach]
        color = COLORS[i % len(COLORS)]
        disc = same[0].disc
        round_ = disc is not None and tuple(disc[:2]) == tuple(channels)
        shape = ((Circle, ((disc[2], disc[3]), disc[4])) if round_ and disc is not None
                 else (Rectangle, ((x0, y0), x1 - x0, y1 - y0)))

        def patch(shape: Any = shape, **kw: Any) -> Any:
            return shape[0](*shape[1], **kw)
        if reach:
            ax.add_patch(patch(facecolor=color, lw=0, alpha=0.3))
        elif any(r.avoid for r in same):
            ax.add_patch(patch(facecolor="0.6", lw=0, alpha=0.45))
        if any(r.stay for r in same):
            ax.add_patch(patch(fill=False, ls="--", lw=1.2, edgecolor=color))
        if any(r.avoid for r in same):
            ax.add_patch(patch(fill=False, hatch="xx", edgecolor="0.25", lw=0.6))
        if label:
            text = "; ".join(r.describe() for r in same) if label == "window" else name
            ax.annotate(text, (x1, y1), fontsize=7)


def draw_windows(ax: Any, regs: Sequence[Region], channel: str) -> None:
    """The regions that bound ``channel``, over time: each a box of its time window by
    its bounds on the channel (a half-bounded side to the edge of the plot), a target
    filled, an arena outlined (so that targets show), a region to avoid grey."""
    from matplotlib.patches import Rectangle

    mine = [(i, reg) for i, reg in enumerate(regs) if channel in reg.box]
    ends = [v for _, reg in mine for v in reg.box[channel] if np.isfinite(v)]
    bottom, top = ax.get_ylim()
    bottom, top = min([bottom, *ends]), max([top, *ends])
    pad = 0.05 * (top - bottom)
    for i, reg in mine:
        (lo, hi), (a, b) = reg.box[channel], reg.window
        lo, hi = max(lo, bottom - pad), min(hi, top + pad)
        if reg.stay:
            ax.add_patch(Rectangle((a, lo), b - a, hi - lo, fill=False, ls="--",
                                   edgecolor=COLORS[i % len(COLORS)]))
        else:
            ax.add_patch(Rectangle((a, lo), b - a, hi - lo, alpha=0.35,
                                   color="0.6" if reg.avoid else COLORS[i % len(COLORS)]))
        ax.annotate(reg.label, (b, hi), fontsize=8)
    ax.set_ylim(bottom - pad, top + pad)


def _save(fig: Any, path: Path) -> Path:
    fig.savefig(path, dpi=100)
    _plt().close(fig)
    return path


def fig_paths(traces: list[Any], values: list[float], regs: Sequence[Region],
              channels: tuple[str, str], path: Path, title: str) -> Path:
    """Fig. 1: every evaluation's path in the plane of ``channels``, darker = later,
    the best in red, over the regions."""
    plt = _plt()
    cx, cy = channels
    fig, ax = plt.subplots(figsize=(6, 5), layout="constrained")
    draw_regions(ax, regs, channels)
    cmap = plt.get_cmap("Blues")
    n = len(traces)
    best = int(np.argmax(values))
    for i, tr in enumerate(traces):
        ax.plot(tr[cx], tr[cy], color=cmap(0.25 + 0.75 * i / max(1, n - 1)), lw=0.8)
    ax.plot(traces[best][cx], traces[best][cy], color="red", lw=2,
            label=f"best (evaluation {best + 1})")
    ax.set_xlabel(cx)
    ax.set_ylabel(cy)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8, loc="lower left")
    ax.set_title(title, fontsize=9)
    return _save(fig, path)


def fig_channel_in_time(traces: list[Any], values: list[float], regs: Sequence[Region],
                        channel: str, path: Path, title: str) -> Path:
    """Fig. 1 for a specification of one channel: every evaluation's channel over time
    against the regions' windows, darker = later, the best in red."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    cmap = plt.get_cmap("Blues")
    n = len(traces)
    best = int(np.argmax(values))
    for i, tr in enumerate(traces):
        ax.plot(tr.t, tr[channel], color=cmap(0.25 + 0.75 * i / max(1, n - 1)), lw=0.8)
    ax.plot(traces[best].t, traces[best][channel], color="red", lw=2,
            label=f"best (evaluation {best + 1})")
    draw_windows(ax, regs, channel)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(channel)
    ax.legend(fontsize=8, loc="best")
    ax.set_title(title, fontsize=9)
    return _save(fig, path)


def fig_planes(task: Task, shown: Sequence[Plane], params: np.ndarray,
               values: Sequence[float], regs: Sequence[Region], path: Path,
               title: str) -> Path:
    """Fig. 2: the metric's value at each point the optimiser tried, one panel per
    pair of parameters, over the regions where the pair is a position."""
    plt = _plt()
    cols = min(len(shown), 3)
    rows = math.ceil(len(shown) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3.6 * rows + 0.4),
                             layout="constrained", squeeze=False)
    for ax in axes.flat[len(shown):]:
        ax.set_visible(False)
    names = list(task.param_names)
    vmin, vmax = float(np.min(values)), float(np.max(values))
    sc = None
    for ax, pl in zip(axes.flat, shown, strict=False):
        xi, yi = names.index(pl.a), names.index(pl.b)
        if pl.channels is not None:
            draw_regions(ax, regs, pl.channels, label="name")
        sc = ax.scatter(params[:, xi], params[:, yi], c=values, cmap="viridis", vmin=vmin,
                        vmax=vmax, s=18, edgecolors="k", linewidths=0.3)
        ax.set_xlabel(pl.a)
        ax.set_ylabel(pl.b)
        ax.set_title(pl.title, fontsize=9)
        ax.set_xlim(task.lower[xi], task.upper[xi])
        ax.set_ylim(task.lower[yi], task.upper[yi])
    fig.colorbar(sc, ax=axes.ravel().tolist(), label="robustness")
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def fig_surrogate(task: Task, shown: Sequence[Plane], X: np.ndarray, Y: np.ndarray,
                  regs: Sequence[Region], path: Path, title: str) -> Plane:
    """Fig. 3: a GP fitted to a run's evaluations (as BO fits one at the end of a
    run), over the pair of ``shown`` across which its mean varies most, the other
    parameters at the best evaluation. Returns that pair."""
    from ..optim.gp import fit_gp

    plt = _plt()
    model = fit_gp(X, Y)
    names = list(task.param_names)
    g = np.linspace(0, 1, 60)
    U, V = np.meshgrid(g, g)
    base = X[int(np.argmax(Y))]
    slices = []
    for n, pl in enumerate(shown):
        xi, yi = names.index(pl.a), names.index(pl.b)
        grid = np.tile(base, (U.size, 1))
        grid[:, xi], grid[:, yi] = U.ravel(), V.ravel()
        mu, var = model.predict(grid)
        mean, std = mu.reshape(U.shape), np.sqrt(var).reshape(U.shape)
        slices.append((float(np.ptp(mean)), -n, pl, xi, yi, mean, std))
    _, _, pl, xi, yi, mean, std = max(slices, key=lambda s: s[:2])  # the first on a tie
    gx = task.lower[xi] + U * (task.upper[xi] - task.lower[xi])
    gy = task.lower[yi] + V * (task.upper[yi] - task.lower[yi])
    phys = task.from_unit(X)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4), layout="constrained")
    for ax, data, label, cmap in ((axes[0], -mean, "GP mean of the cost (-robustness)",
                                   "viridis"), (axes[1], std, "GP standard deviation", "magma")):
        im = ax.contourf(gx, gy, data, levels=30, cmap=cmap)
        fig.colorbar(im, ax=ax, label=label)
        if pl.channels is not None:
            draw_regions(ax, regs, pl.channels, label="name")
        ax.scatter(phys[:, xi], phys[:, yi], s=8, c="w", edgecolors="k", linewidths=0.3)
        ax.set_xlabel(pl.a)
        ax.set_ylabel(pl.b)
    i = np.unravel_index(np.argmin(-mean), mean.shape)
    axes[0].plot(gx[i], gy[i], "o", color="lime", ms=8, label="minimum of the mean cost")
    axes[0].legend(fontsize=8, loc="lower left")
    fig.suptitle(f"{title}, over {pl.title}", fontsize=10)
    _save(fig, path)
    return pl


def _in_window(trace: Any, region: Region) -> np.ndarray:
    """Each sample's distance outside the region during its time window."""
    t = trace.t
    k = (t >= region.window[0] - 1e-9) & (t <= region.window[1] + 1e-9)
    return region.outside({ch: np.asarray(trace[ch])[k] for ch in region.box})


def box_distance(trace: Any, region: Region) -> float:
    """Smallest distance of the path to the region (box or disc) during its time
    window (in the channels' units)."""
    d = _in_window(trace, region)
    return float(d.min()) if d.size else math.inf


def box_excursion(trace: Any, region: Region) -> float:
    """Largest distance of the path outside the region during its time window: 0 for a
    path that stayed inside (what a region to stay inside asks)."""
    d = _in_window(trace, region)
    return float(d.max()) if d.size else math.inf


def fig_distance(series: dict[str, list[float]], path: Path, title: str, ylabel: str) -> Path:
    """Fig. 4: distance to (or out of) a region during its window, per evaluation, one
    line per run."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4), layout="constrained")
    for label, d in series.items():
        ax.plot(np.arange(1, len(d) + 1), d, lw=1.2, label=label, marker=".", ms=3)
    ax.set_xlabel("evaluation")
    ax.set_ylabel(ylabel)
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


def fig_convergence(curves: dict[tuple[str, str], np.ndarray], path: Path,
                    title: str = "") -> Path:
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
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def fig_ts_ecdf(ts: dict[tuple[str, str], list[int | None]], budget: int, path: Path,
                title: str = "") -> Path:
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
    if title:
        fig.suptitle(title, fontsize=10)
    return _save(fig, path)
