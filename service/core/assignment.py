"""Minimum-cost perfect matching of a square cost matrix (the Hungarian method).

Used to compare allocations up to a relabelling of interchangeable robots: robots sharing a
depot can swap their task sets without changing the solution, so an imitation target is
matched to the prediction before it is scored. Fleets are small (a shared depot holds at
most a few hundred robots), so the O(k^3) shortest-augmenting-path form with potentials
(Jonker-Volgenant style, as in Kuhn-Munkres textbooks) is plenty; rows are relaxed with numpy.
"""

from __future__ import annotations

import numpy as np


def linear_assignment(cost: np.ndarray) -> np.ndarray:
    """``column[r]`` for every row ``r`` of the square ``cost`` so that the sum of
    ``cost[r, column[r]]`` is minimal (ties: any optimal matching)."""
    cost = np.asarray(cost, dtype=np.float64)
    if cost.ndim != 2 or cost.shape[0] != cost.shape[1]:
        raise ValueError(f"need a square cost matrix, got shape {cost.shape}")
    if not np.all(np.isfinite(cost)):
        raise ValueError("costs must be finite")
    size = cost.shape[0]
    # 1-based arrays with a virtual column 0, as in the classical formulation.
    row_potential = np.zeros(size + 1)
    column_potential = np.zeros(size + 1)
    row_of_column = np.zeros(size + 1, dtype=np.int64)  # 0 = free
    way = np.zeros(size + 1, dtype=np.int64)
    for row in range(1, size + 1):
        row_of_column[0] = row
        column = 0
        slack = np.full(size + 1, np.inf)
        used = np.zeros(size + 1, dtype=bool)
        while True:
            used[column] = True
            current = row_of_column[column]
            reduced = cost[current - 1] - row_potential[current] - column_potential[1:]
            free = ~used[1:]
            better = free & (reduced < slack[1:])
            slack[1:][better] = reduced[better]
            way[1:][better] = column
            candidates = np.where(free, slack[1:], np.inf)
            nxt = int(np.argmin(candidates)) + 1
            delta = candidates[nxt - 1]
            seen = np.flatnonzero(used)
            row_potential[row_of_column[seen]] += delta
            column_potential[seen] -= delta
            slack[1:][free] -= delta
            column = nxt
            if row_of_column[column] == 0:
                break
        while column:
            previous = way[column]
            row_of_column[column] = row_of_column[previous]
            column = previous
    result = np.empty(size, dtype=np.int64)
    for column in range(1, size + 1):
        result[row_of_column[column] - 1] = column - 1
    return result
