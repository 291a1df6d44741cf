"""Explicit travel costs: a matrix over locations, for maps where robots do not fly.

``TravelCosts`` holds one square matrix over the request's locations (``0..L-1``; asymmetric
allowed: ``matrix[a, b]`` is the cost of going from ``a`` to ``b``, e.g. a one-way aisle; the
diagonal is taken as 0) and the location of every problem node. Problem nodes are numbered
as everywhere in the core: tasks ``0..n-1``, then robot ``j``'s depot as node ``n + j``.
Several nodes may share one location (several picks at one shelf), so the matrix is never
expanded to nodes: node costs are looked up through the location index (``between``), which
costs no copy of a 2,000 x 2,000 matrix.

A robot that ends elsewhere than it starts (a charger, or an open tour that ends at its last
task) has a depot node whose *arrival* location differs: ``arrivals[v]`` is the location
entered when a route goes into node ``v`` (``locations[v]`` when it leaves it), -1 for an open
tour's end, entered at cost 0.

The matrix is the objective's metric: tour lengths, the search's move gains and LKH's tours
all come from it. Coordinates, when a request has none, are an embedding of the matrix for
the policy (``service.core.embedding``) and never enter a length.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InvalidProblemError

#: Entries beyond this magnitude risk overflow when summed along a tour.
MAX_COST = 1e15


@dataclass(frozen=True, eq=False)
class TravelCosts:
    matrix: np.ndarray  # (L, L) float64, read-only
    locations: np.ndarray  # (n + m,) int64: location of each node (tasks, then depots)
    arrivals: np.ndarray  # (n + m,) int64: location entered at each node (-1: nowhere)
    symmetric: bool  # the matrix (so every cost between tasks) equals its transpose
    free_ends: bool  # some node is entered elsewhere than it is left

    def __init__(self, matrix: object, locations: object, arrivals: object = None) -> None:
        array = _as_matrix(matrix)
        index = _as_index("locations", locations, len(array), allow_none=False)
        if arrivals is None:
            entered = index
        else:
            entered = _as_index("arrivals", arrivals, len(array), allow_none=True)
            if entered.shape != index.shape:
                raise InvalidProblemError("arrivals must have one entry per node")
        object.__setattr__(self, "matrix", array)
        object.__setattr__(self, "locations", index)
        object.__setattr__(self, "arrivals", entered)
        object.__setattr__(self, "symmetric", bool(np.array_equal(array, array.T)))
        object.__setattr__(self, "free_ends", not np.array_equal(entered, index))

    @property
    def num_locations(self) -> int:
        return int(self.matrix.shape[0])

    def between(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """Costs from nodes ``a`` to nodes ``b`` (index arrays, broadcast together)."""
        size = self.num_locations
        if not self.free_ends:
            flat = self.locations[np.asarray(a)] * size + self.locations[np.asarray(b)]
            return np.asarray(self.matrix.ravel().take(flat))
        entered = self.arrivals[np.asarray(b)]
        flat = self.locations[np.asarray(a)] * size + np.maximum(entered, 0)
        return np.asarray(self.matrix.ravel().take(flat) * (entered >= 0))

    def node_block(self, nodes: np.ndarray) -> np.ndarray:
        """``block[i, j]`` = cost from ``nodes[i]`` to ``nodes[j]`` (a copy of that block only)."""
        nodes = np.asarray(nodes)
        where = self.locations[nodes]
        if not self.free_ends:
            return np.asarray(self.matrix[np.ix_(where, where)])
        entered = self.arrivals[nodes]
        block = self.matrix[np.ix_(where, np.maximum(entered, 0))]
        return np.asarray(block * (entered >= 0)[None, :])

    def route_length(self, depot_node: int, task_nodes: np.ndarray) -> float:
        """Cost of start -> tasks in order -> end (the start -> end leg for no task)."""
        path = np.concatenate([[depot_node], np.asarray(task_nodes, dtype=np.int64), [depot_node]])
        return float(self.between(path[:-1], path[1:]).sum())

    def scaled(self, factor: float) -> TravelCosts:
        return TravelCosts(self.matrix * factor, self.locations, self.arrivals)


def _as_index(name: str, values: object, size: int, *, allow_none: bool) -> np.ndarray:
    index = np.asarray(values)
    if index.ndim != 1 or not np.issubdtype(index.dtype, np.integer):
        raise InvalidProblemError(f"{name} must be a 1-d array of location indices")
    index = index.astype(np.int64)
    low = -1 if allow_none else 0
    bad = (index < low) | (index >= size)
    if bad.any():
        node = int(np.flatnonzero(bad)[0])
        raise InvalidProblemError(
            f"node {node} refers to location {int(index[node])}, outside 0..{size - 1}"
        )
    index.setflags(write=False)
    return index


def _as_matrix(values: object) -> np.ndarray:
    """The validated matrix; a float64 array is used as it is (no copy of a large matrix), made
    read-only, and copied only when its diagonal must be zeroed."""
    try:
        array = np.array(values, dtype=np.float64, copy=None)
    except (TypeError, ValueError) as exc:
        raise InvalidProblemError("the matrix must be numeric", field="/matrices") from exc
    if array.ndim != 2 or array.shape[0] != array.shape[1] or array.shape[0] == 0:
        raise InvalidProblemError(
            f"the matrix must be square and non-empty, got shape {array.shape}", field="/matrices"
        )
    bad = ~np.isfinite(array) | (array < 0) | (array > MAX_COST)
    if bad.any():
        row, column = (int(v) for v in np.argwhere(bad)[0])
        raise InvalidProblemError(
            f"matrix[{row}][{column}] = {array[row, column]!r} is not a finite cost in "
            f"[0, {MAX_COST:g}]",
            field=f"/matrices/{row}/{column}",
        )
    # Staying at a location costs nothing: several tasks at one shelf are visited in a row
    # for free, which is what lets the tour solvers merge them into one stop.
    if np.any(np.diagonal(array) != 0.0):
        array = array.copy()
        np.fill_diagonal(array, 0.0)
    array.setflags(write=False)
    return array
