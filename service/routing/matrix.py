"""Ordering one robot's stops on an explicit cost matrix (possibly asymmetric).

A tour on a matrix is given as its cost block: ``block[i, j]`` is the cost from node ``i``
to node ``j``, node 0 the depot and nodes ``1..k`` the stops; the answer is the order of the
stops (a permutation of ``range(k)``), the tour being depot -> stops -> depot. Every tour
solver offers this as ``order_many_matrices``; ``route_assignment`` uses it whenever the
problem has travel costs, so no Euclidean shortcut is taken anywhere on that path.
"""

from __future__ import annotations

import itertools
from functools import lru_cache

import numpy as np

from .exact import EXACT_MAX_STOPS

#: LKH works on integer costs: each block is scaled so its largest entry is this (relative
#: rounding error ~1e-6; times LKH's PRECISION of 100 far from overflow).
MATRIX_RANGE = 1_000_000.0


@lru_cache(maxsize=EXACT_MAX_STOPS + 1)
def _all_tours(num_stops: int) -> np.ndarray:
    """Every tour depot -> stops -> depot as node rows (both directions: costs may differ)."""
    rows = [(0, *(s + 1 for s in perm), 0) for perm in itertools.permutations(range(num_stops))]
    tours = np.array(rows, dtype=np.int64).reshape(-1, num_stops + 2)
    tours.setflags(write=False)
    return tours


def matrix_closed_form_order(block: np.ndarray) -> np.ndarray | None:
    """The optimal order of tiny tours (at most ``EXACT_MAX_STOPS`` stops), else None.

    One stop: nothing to order. Up to ``EXACT_MAX_STOPS``: every order (720 at 6 stops,
    about 50 us) compared exactly; ties go to the lexicographically first.
    """
    k = len(block) - 1
    if k <= 1:
        return np.arange(max(k, 0))
    if k > EXACT_MAX_STOPS:
        return None
    tours = _all_tours(k)
    lengths = block[tours[:, :-1], tours[:, 1:]].sum(axis=1)
    return tours[int(np.argmin(lengths)), 1:-1] - 1


def explicit_problem(block: np.ndarray) -> str:
    """The block as a TSPLIB problem of integer costs (ATSP when it is not symmetric)."""
    largest = float(block.max())
    scaled = np.rint(block * (MATRIX_RANGE / largest)) if largest > 0 else np.zeros_like(block)
    kind = "TSP" if np.array_equal(scaled, scaled.T) else "ATSP"
    rows = "\n".join(" ".join(str(int(v)) for v in row) for row in scaled.tolist())
    return (
        f"TYPE : {kind}\nDIMENSION : {len(block)}\nEDGE_WEIGHT_TYPE : EXPLICIT\n"
        f"EDGE_WEIGHT_FORMAT : FULL_MATRIX\nEDGE_WEIGHT_SECTION\n{rows}\n"
    )


def tour_cost(block: np.ndarray, order: np.ndarray) -> float:
    """Cost of depot -> stops in ``order`` -> depot on the block."""
    path = np.concatenate([[0], np.asarray(order, dtype=np.int64) + 1, [0]])
    return float(block[path[:-1], path[1:]].sum())


def nearest_neighbour_order(block: np.ndarray) -> np.ndarray:
    """From the depot, always to the cheapest unvisited stop (lowest index on ties)."""
    size = len(block)
    visited = np.zeros(size, dtype=bool)
    visited[0] = True
    order = np.empty(size - 1, dtype=np.int64)
    current = 0
    for position in range(size - 1):
        row = np.where(visited, np.inf, block[current])
        current = int(np.argmin(row))
        visited[current] = True
        order[position] = current - 1
    return order
