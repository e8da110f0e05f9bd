"""The picture of one episode: the path in the plane of the specification's regions
(`tasks.regions.plane`), and each of those channels over time against the regions'
time windows (the ``--plot`` of ``stlopt simulate``). A specification of one channel
gets only its channel over time."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..stl.transforms import channels as formula_channels
from ..tasks.regions import plane, regions
from ..trace import Trace
from .figures import COLORS

__all__ = ["plot_episode"]



def plot_episode(trace: Trace, formula: Any, path: str | Path, *, title: str = "",
                 spec: str | None = None) -> Path:
    """``spec``: the specification's text, to name the regions after its definitions."""
    try:
        import matplotlib
    except ModuleNotFoundError as exc:  # named from Python as from the CLI
        from ..extras import missing_extra

        raise missing_extra(exc, "plot_episode") from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .figures import draw_regions, draw_windows

    regs = regions(formula, spec)
    pair = plane(formula, regs)
    t = trace.t
    shown = list(pair) if pair else (sorted(formula_channels(formula)) or list(trace.channels))[:1]
    fig = plt.figure(figsize=(11, 4.6) if pair else (7, 3.6), layout="constrained")
    grid = fig.add_gridspec(len(shown), 2 if pair else 1,
                            width_ratios=(1.0, 1.3) if pair else None)
    if pair:
        cx, cy = pair
        x, y = np.asarray(trace[cx]), np.asarray(trace[cy])
        ax = fig.add_subplot(grid[:, 0])
        draw_regions(ax, regs, pair)
        ax.plot(x, y, color="tab:blue", lw=1.5)
        ax.plot(x[0], y[0], "ko", ms=4, label="start")
        for i, reg in enumerate(regs):  # where the path is in each window of a target
            if reg.reach and reg.bounds(cx) is not None and reg.bounds(cy) is not None:
                k = (t >= reg.window[0]) & (t <= reg.window[1])
                ax.plot(x[k], y[k], color=COLORS[i % len(COLORS)], lw=3)
        ax.set_xlabel(cx)
        ax.set_ylabel(cy)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(title or "path")
        ax.legend(loc="best", fontsize=8)
    for row, ch in enumerate(shown):
        axc = fig.add_subplot(grid[row, 1] if pair else grid[row, 0])
        axc.plot(t, np.asarray(trace[ch]), color="tab:blue", lw=1.2)
        draw_windows(axc, regs, ch)
        axc.set_ylabel(ch)
        if row == len(shown) - 1:
            axc.set_xlabel("t [s]")
        if not pair and row == 0:
            axc.set_title(title or ch)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
