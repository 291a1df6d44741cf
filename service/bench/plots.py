"""Figures of a benchmark run (the only module that imports matplotlib, Agg backend).

* route drawings of the mTSPLib maps, like the paper's Figure 7: one colour per robot, arrows
  for the direction of travel, the depot as a black square; one row per map, one column per
  method;
* the quality-versus-time curve: mean max tour length against mean wall time per instance;
* warehouse routes on the aisle graph: aisles light grey (one-way aisles with arrows), docks,
  tasks in their robot's colour, each route drawn along the shortest paths it drives.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")  # files only, never a display

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..core import Problem  # noqa: E402
from ..core.warehouse import WarehouseMap, shortest_path_nodes  # noqa: E402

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
            if not np.allclose(a, b):
                _arrow(axis, a, b, colour, scale=9)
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


def _arrow(axis: Axes, a: np.ndarray, b: np.ndarray, colour: Any, scale: float) -> None:
    """An arrow head at the middle of segment a -> b."""
    middle, step = (a + b) / 2, (b - a) * 0.01
    axis.annotate(
        "",
        xy=middle + step,
        xytext=middle - step,
        arrowprops={
            "arrowstyle": "-|>",
            "color": colour,
            "lw": 0,
            "mutation_scale": scale,
            "shrinkA": 0,
            "shrinkB": 0,
        },
    )


def _draw_aisles(axis: Axes, site: WarehouseMap) -> None:
    """Every edge light grey; one-way edges (no reverse edge) a wide amber band with arrow
    heads in their direction."""
    edges = set(site.edges)
    xy = site.coordinates
    for u, v in edges:
        if u > v and (v, u) in edges:
            continue  # a two-way edge: drawn once
        one_way = (v, u) not in edges
        axis.plot(
            xy[[u, v], 0],
            xy[[u, v], 1],
            "-",
            color="#f5d49a" if one_way else "#d9d9d9",
            linewidth=6.0 if one_way else 1.6,
            zorder=1,
            solid_capstyle="butt",
        )
        if one_way and u % 2 == 0:
            _arrow(axis, xy[u], xy[v], "#b86e00", 11)


def _draw_warehouse(axis: Axes, panel: dict[str, Any]) -> None:
    problem: Problem = panel["problem"]
    site: WarehouseMap = panel["site"]
    routes: list[list[int]] = panel["routes"]
    if problem.costs is None:
        raise ValueError("a warehouse panel needs a problem with travel costs")
    locations = problem.costs.locations
    n, m = problem.num_tasks, problem.num_robots
    _draw_aisles(axis, site)
    colours = plt.get_cmap("tab10" if m <= 10 else "tab20")
    spread = 0.09 * float(np.ptp(site.coordinates[:, 1]) / max(1, len(site.coordinates)) ** 0.5)
    spread = max(spread, 0.08)
    for robot, route in enumerate(routes):
        if not route:
            continue
        colour = colours(robot % colours.N)
        stops = [int(locations[n + robot])] + [int(locations[t]) for t in route]
        stops.append(stops[0])
        nodes = [stops[0]]
        legs = []
        for a, b in zip(stops[:-1], stops[1:], strict=True):
            if a == b:
                continue
            path = shortest_path_nodes(site, a, b)
            legs.append(path)
            nodes += path[1:]
        # Robots drive the same cross-aisles: a small offset per robot keeps each line visible.
        offset = (robot - (m - 1) / 2) * spread
        points = site.coordinates[nodes] + offset
        axis.plot(points[:, 0], points[:, 1], "-", color=colour, linewidth=1.3, zorder=2)
        for path in legs[:: max(1, len(legs) // 6)]:
            middle = len(path) // 2
            a, b = site.coordinates[path[middle - 1]], site.coordinates[path[middle]]
            _arrow(axis, a + offset, b + offset, colour, 10)
        tasks = site.coordinates[locations[np.asarray(route)]]
        axis.plot(
            tasks[:, 0],
            tasks[:, 1],
            "o",
            color=colour,
            markersize=4.5,
            markeredgecolor="black",
            markeredgewidth=0.4,
            zorder=3,
        )
    docks = site.coordinates[site.dock_nodes]
    axis.plot(docks[:, 0], docks[:, 1], "ks", markersize=8, zorder=4, label="dock")
    axis.set_aspect("equal")
    axis.set_xticks([])
    axis.set_yticks([])
    for side in axis.spines.values():
        side.set_visible(False)


def warehouse_figure(path: Path, panels: list[dict[str, Any]]) -> Path:
    """One panel per {problem, site, routes, title}: routes drawn on the aisle graph."""
    figure, axes = plt.subplots(1, len(panels), figsize=(6.4 * len(panels), 6.0), squeeze=False)
    for axis, panel in zip(axes[0], panels, strict=True):
        _draw_warehouse(axis, panel)
        axis.set_title(panel["title"], fontsize=9)
    figure.text(
        0.5,
        0.01,
        "light grey: two-way aisles and cross-aisles; amber with arrows: one-way aisles; "
        "black squares: docks; dots: tasks, coloured by robot; lines: each robot's tour along "
        "the aisles (arrows: direction of travel)",
        ha="center",
        fontsize=8,
        wrap=True,
    )
    figure.tight_layout(rect=(0, 0.03, 1, 1))
    figure.savefig(path, dpi=120, bbox_inches="tight")  # two-line titles stay on the page
    plt.close(figure)
    return path
