"""Figures of a benchmark run (the only module that imports matplotlib, Agg backend).

* route drawings of the mTSPLib maps, like the paper's Figure 7: one colour per robot, arrows
  for the direction of travel, the depot as a black square; one row per map, one column per
  method;
* the quality-versus-time curve: mean max tour length against mean wall time per instance.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")  # files only, never a display

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core import Problem  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.axes import Axes


def _draw_routes(axis: Axes, problem: Problem, routes: list[list[int]]) -> None:
    colours = plt.get_cmap("tab10" if len(routes) <= 10 else "tab20")
    for robot, route in enumerate(routes):
        if not route:
            continue
        depot = problem.depots[robot]
        path = np.concatenate([depot[None], problem.tasks[route], depot[None]])
        colour = colours(robot % colours.N)
        axis.plot(path[:, 0], path[:, 1], "-", color=colour, linewidth=1.0)
        # One arrow head per leg, at its middle, sized in points so it reads on any map scale.
        for a, b in zip(path[:-1], path[1:], strict=True):
            if np.allclose(a, b):
                continue
            middle, step = (a + b) / 2, (b - a) * 0.01
            axis.annotate(
                "",
                xy=middle + step,
                xytext=middle - step,
                arrowprops={
                    "arrowstyle": "-|>",
                    "color": colour,
                    "lw": 0,
                    "mutation_scale": 9,
                    "shrinkA": 0,
                    "shrinkB": 0,
                },
            )
        axis.plot(
            problem.tasks[route, 0], problem.tasks[route, 1], "o", color=colour, markersize=2.5
        )
    axis.plot(problem.depots[:, 0], problem.depots[:, 1], "ks", markersize=6)
    axis.set_aspect("equal")
    axis.set_xticks([])
    axis.set_yticks([])


def route_figure(path: Path, panels: list[list[dict[str, Any]]]) -> Path:
    """``panels[row][col]`` = {problem, routes, title}; rows are maps, columns methods."""
    rows = len(panels)
    cols = max(len(row) for row in panels)
    figure, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.2 * rows), squeeze=False)
    for r, row in enumerate(panels):
        for c in range(cols):
            axis = axes[r][c]
            if c >= len(row):
                axis.axis("off")
                continue
            panel = row[c]
            _draw_routes(axis, panel["problem"], panel["routes"])
            axis.set_title(panel["title"], fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


def curve_figure(path: Path, curve: dict[str, Any]) -> Path:
    """Mean max tour length against mean wall time, one line per series."""
    figure, axis = plt.subplots(figsize=(6.0, 4.0))
    for series in dict.fromkeys(p["series"] for p in curve["points"]):
        points = sorted(
            (p for p in curve["points"] if p["series"] == series and p["mean_max_length"]),
            key=lambda p: p["mean_seconds"],
        )
        if not points:
            continue
        seconds = [max(p["mean_seconds"], 1e-4) for p in points]
        axis.plot(seconds, [p["mean_max_length"] for p in points], "o-", label=series)
        for p, x in zip(points, seconds, strict=True):
            axis.annotate(
                f"{p['budget_ms']} ms",
                (x, p["mean_max_length"]),
                fontsize=7,
                textcoords="offset points",
                xytext=(3, 3),
            )
    axis.set_xscale("log")
    axis.set_xlabel("mean wall time per instance (s, log scale)")
    axis.set_ylabel("mean max tour length")
    axis.set_title(
        f"Quality versus time, {curve['set']} (first {curve['instances']} instances)", fontsize=9
    )
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path
