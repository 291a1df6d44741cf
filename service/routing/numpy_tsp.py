"""A pure-numpy tour solver: nearest neighbour, then 2-opt and or-opt until neither improves.

The fallback behind the same protocol as ``LKHSolver`` (for tests, and for a machine where the
native solver is unavailable). The closed tour from the depot is improved as the path
``depot, stops.., depot`` with both ends fixed, by the same best-improvement 2-opt / or-opt
as the search's polishing (``path_opt``), so the result is deterministic. It is a few percent
longer than LKH on random tours of 50-200 stops and much slower on large ones (each move costs
O(N^2)); LKH stays the serving solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.errors import InvalidParameterError
from .exact import closed_form_order
from .matrix import matrix_closed_form_order, nearest_neighbour_order
from .path_opt import improve_path
from .protocol import OrderEachTour
from .unit_frame import as_tour_arrays, unit_frame


def distance_matrix(nodes: np.ndarray) -> np.ndarray:
    delta = nodes[:, None, :] - nodes[None, :, :]
    return np.hypot(delta[..., 0], delta[..., 1])


def nearest_neighbour_tour(distances: np.ndarray) -> np.ndarray:
    """Greedy tour from node 0: always go to the closest unvisited node (lowest index on ties)."""
    size = len(distances)
    tour = np.empty(size, dtype=np.int64)
    visited = np.zeros(size, dtype=bool)
    current = 0
    for position in range(size):
        tour[position] = current
        visited[current] = True
        if position + 1 < size:
            row = np.where(visited, np.inf, distances[current])
            current = int(np.argmin(row))
    return tour


@dataclass(frozen=True)
class TwoOptSolver(OrderEachTour):
    """Nearest neighbour + best-improvement 2-opt + or-opt (segments of 1-3 stops)."""

    max_moves_per_stop: int = 50  # a safety bound; local optima come long before it
    name: str = "two-opt"

    def __post_init__(self) -> None:
        if self.max_moves_per_stop < 1:
            raise InvalidParameterError("max_moves_per_stop must be positive")

    def order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray:
        depot, stops = as_tour_arrays(depot, stops)
        tiny = closed_form_order(depot, stops)
        if tiny is not None:
            return tiny
        unit = unit_frame(depot, stops)
        if unit is None:  # all stops on the depot: every order is optimal (length 0)
            return np.arange(len(stops))
        distances = distance_matrix(unit)
        tour = nearest_neighbour_tour(distances)
        path = np.concatenate([tour, [0]])  # the closed tour as a path with fixed ends
        block = distances[np.ix_(path, path)]
        rounds = self.max_moves_per_stop * len(unit)
        improved = path[improve_path(np.arange(len(path)), block, max_rounds=rounds)]
        return improved[1:-1] - 1

    def order_matrix(self, block: np.ndarray) -> np.ndarray:
        """The same on a cost block (node 0 the depot); forward moves only when asymmetric."""
        tiny = matrix_closed_form_order(block)
        if tiny is not None:
            return tiny
        order = nearest_neighbour_order(block)
        path = np.concatenate([[0], order + 1, [0]])
        rounds = self.max_moves_per_stop * len(block)
        symmetric = bool(np.array_equal(block, block.T))
        sub_block = block[np.ix_(path, path)]
        improved = improve_path(np.arange(len(path)), sub_block, None, rounds, symmetric)
        return path[improved][1:-1] - 1
