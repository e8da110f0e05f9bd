"""The picture of one episode: the x-y path over the regions, and x(t), y(t)
against the regions' time windows (the ``--plot`` of ``stlopt simulate``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..tasks.regions import regions
from ..trace import Trace

__all__ = ["plot_episode"]

COLORS = ("tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


def plot_episode(trace: Trace, formula: Any, path: str | Path, *, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    regs = regions(formula)
    t = trace.t
    x, y = np.asarray(trace["x"]), np.asarray(trace["y"])
    fig = plt.figure(figsize=(11, 4.6), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.3))
    ax = fig.add_subplot(grid[:, 0])
    for reg, color in zip(regs, COLORS, strict=False):
        (x0, x1), (y0, y1) = reg.box.get("x", (np.nan, np.nan)), reg.box.get("y", (np.nan, np.nan))
        if np.isfinite([x0, x1, y0, y1]).all():
            ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, color=color, alpha=0.35))
            ax.annotate(f"{reg.label} [{reg.window[0]:g}, {reg.window[1]:g}] s",
                        (x1, y1), fontsize=8, ha="left", va="bottom")
    ax.plot(x, y, color="tab:blue", lw=1.5)
    ax.plot(x[0], y[0], "ko", ms=4, label="start")
    for reg, color in zip(regs, COLORS, strict=False):  # where the path is in each window
        k = (t >= reg.window[0]) & (t <= reg.window[1])
        ax.plot(x[k], y[k], color=color, lw=3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title or "end-effector path")
    ax.legend(loc="best", fontsize=8)
    for row, (ch, values) in enumerate((("x", x), ("y", y))):
        axc = fig.add_subplot(grid[row, 1])
        axc.plot(t, values, color="tab:blue", lw=1.2)
        for reg, color in zip(regs, COLORS, strict=False):
            if ch in reg.box:
                lo, hi = reg.box[ch]
                a, b = reg.window
                axc.add_patch(Rectangle((a, lo), b - a, hi - lo, color=color, alpha=0.35))
                axc.annotate(reg.label, (b, hi), fontsize=8)
        axc.set_ylabel(f"{ch} [m]")
        if row == 1:
            axc.set_xlabel("t [s]")
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
