"""Intra-route improvement in numpy: 2-opt and or-opt (segments of 1-3 tasks, both ways).

Everything works on a *path* ``p_0 .. p_L`` with fixed ends. A whole route is the path
``depot, t_1 .. t_k, depot``; a window of a long route is a sub-path whose ends stay put, so
the same code improves a 60-task route whole and a 2000-task route piece by piece (a full
``k x k`` delta matrix per round would be too slow and too large there).

The moves themselves live in ``service.routing.path_opt`` (shared with ``TwoOptSolver``);
this module picks the paths and windows to improve.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

import numpy as np

from ..routing.path_opt import TABLE_NODES
from ..routing.path_opt import improve_path as improve_path_block
from .state import Geometry

#: Paths up to this many nodes are optimised whole; longer routes in overlapping windows.
WINDOW_NODES = 160
#: Window around a changed spot of a long route (small enough for the move table).
FOCUS_NODES = 48


def improve_path(
    geometry: Geometry,
    path: np.ndarray,
    deadline: float | None = None,
    max_rounds: int = 10_000,
) -> np.ndarray:
    """2-opt / or-opt local optimum of the path of geometry nodes (its two ends stay fixed)."""
    if len(path) < 4:
        return path
    block = geometry.block(path)
    return improve_path_block(path, block, deadline, max_rounds, geometry.symmetric)


def improve_route(
    geometry: Geometry,
    depot: int,
    sequence: np.ndarray,
    deadline: float | None = None,
    focus: Iterable[int] | None = None,
) -> np.ndarray:
    """Improved order of ``sequence`` (a route of depot node ``depot``).

    Short routes are optimised whole. Long ones in windows: around the positions in ``focus``
    (1-based, where a move changed the route) windows of ``FOCUS_NODES`` nodes; without
    focus, windows of ``WINDOW_NODES`` sliding over the whole route with half overlap.
    """
    k = len(sequence)
    if k < 3:
        return sequence
    path = np.concatenate([[depot], sequence, [depot]])
    if k + 2 <= TABLE_NODES:
        return improve_path(geometry, path, deadline)[1:-1]
    if focus is None:
        if k + 2 <= WINDOW_NODES:
            return improve_path(geometry, path, deadline)[1:-1]
        window = WINDOW_NODES
        starts = list(range(0, k + 2 - window // 2, window // 2))
    else:
        window = FOCUS_NODES
        starts = sorted({int(min(max(p - window // 2, 0), k + 2 - window)) for p in focus})
    for start in starts:
        stop = min(start + window, k + 2)
        path[start:stop] = improve_path(geometry, path[start:stop], deadline)
        if deadline is not None and time.perf_counter() > deadline:
            break
    return path[1:-1]


def route_length(geometry: Geometry, depot: int, sequence: np.ndarray) -> float:
    """Travel cost start -> ``sequence`` -> end (the start -> end leg when empty)."""
    path = np.concatenate([[depot], np.asarray(sequence, dtype=np.int64), [depot]])
    return float(geometry.distance(path[:-1], path[1:]).sum())
