"""The search's working copy of a solution: routes as arrays plus node-indexed views of them.

Nodes are numbered like the paper: tasks ``0..n-1``, then robot ``r``'s depot as node ``n + r``
(robots that share a depot location still get a node each). Every route is kept twice:

* ``sequences[r]``: the ordered tasks of robot ``r`` (an immutable-by-convention array, so a
  copy of the state only copies the list), used by intra-route optimisation and by ``apply``;
* node-indexed arrays (``route_of``, ``position``, ``successor``, ``predecessor``, ``prefix``),
  so that thousands of candidate moves can be scored with a handful of numpy gathers instead
  of a Python loop per move.

A depot node's successor is the route's first task and its predecessor the last task (itself
when the route is empty), so "insert after the depot" and "insert into an empty route" need no
special case. ``prefix[v]`` is the path length from the depot to ``v`` along its route.
"""

from __future__ import annotations

import numpy as np

from ..core.objective import Objective
from ..core.problem import Problem
from ..core.solution import Solution

# A full distance matrix up to this many nodes (8 bytes * N^2: 18 MB at 1500, built in tens of
# ms); above it, distances are computed from coordinates on demand (same np.hypot, so the
# same values, about three times slower per lookup).
FULL_MATRIX_NODES = 1500
#: Seconds per (node count)^2 that building the geometry and neighbour lists may take, at most
#: (measured 10-25 ns on one loaded core), used to decide whether a search can start at all.
SETUP_SECONDS_PER_PAIR = 4e-8
# Nodes per chunk when neighbour lists are built without a full matrix.
_NEIGHBOUR_CHUNK = 512


class Geometry:
    """Coordinates of all nodes and the travel costs between them (unrounded).

    Costs are the problem's matrix when it has one (``symmetric`` False when some cost
    differs from its reverse: the moves that reverse a stretch of a route are then left
    out, since their gains would not be exact), else Euclidean distances.
    """

    def __init__(self, problem: Problem) -> None:
        self.num_tasks = problem.num_tasks
        self.num_robots = problem.num_robots
        points = np.concatenate([problem.tasks, problem.depots], axis=0)
        self.x = np.ascontiguousarray(points[:, 0])
        self.y = np.ascontiguousarray(points[:, 1])
        self.count = count = len(points)
        self.costs = problem.costs
        self.symmetric = self.costs is None or self.costs.symmetric
        self.matrix: np.ndarray | None = None
        if count <= FULL_MATRIX_NODES:
            if self.costs is not None:
                self.matrix = self.costs.node_block(np.arange(count))
            else:
                self.matrix = np.hypot(
                    self.x[:, None] - self.x[None, :], self.y[:, None] - self.y[None, :]
                )
            self._flat = self.matrix.ravel()

    def distance(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """Costs from node index arrays ``a`` to ``b`` (broadcast together)."""
        if self.matrix is not None:
            # a flat ``take`` is several times faster than 2-d fancy indexing
            return np.asarray(self._flat.take(np.asarray(a) * self.count + b))
        if self.costs is not None:  # large matrix problems: looked up by location
            return self.costs.between(a, b)
        return np.asarray(np.hypot(self.x[a] - self.x[b], self.y[a] - self.y[b]))

    def block(self, nodes: np.ndarray) -> np.ndarray:
        """The ``len(nodes) x len(nodes)`` cost matrix among ``nodes`` (row = from)."""
        if self.matrix is not None:
            return np.asarray(self.matrix[np.ix_(nodes, nodes)])
        if self.costs is not None:
            return self.costs.node_block(nodes)
        x, y = self.x[nodes], self.y[nodes]
        return np.asarray(np.hypot(x[:, None] - x[None, :], y[:, None] - y[None, :]))

    def task_neighbours(self, count: int) -> np.ndarray:
        """``(n, count)``: for each task, the ``count`` nearest other tasks, nearest first.

        Depots are left out on purpose: with hundreds of robots on one depot they would crowd
        out every task; insertions next to a depot are reached through the route's first and
        last tasks, and empty routes are handled separately.
        """
        n = self.num_tasks
        count = min(count, n - 1)
        if count <= 0:
            return np.zeros((n, 0), dtype=np.int64)
        result = np.empty((n, count), dtype=np.int64)
        for start in range(0, n, _NEIGHBOUR_CHUNK):
            rows = np.arange(start, min(n, start + _NEIGHBOUR_CHUNK))
            block = self.distance(rows[:, None], np.arange(n)[None, :]).copy()
            if not self.symmetric:  # near in either direction
                block += self.distance(np.arange(n)[None, :], rows[:, None])
            block[np.arange(len(rows)), rows] = np.inf  # not its own neighbour
            nearest = np.argpartition(block, count - 1, axis=1)[:, :count]
            order = np.argsort(np.take_along_axis(block, nearest, axis=1), axis=1, kind="stable")
            result[rows] = np.take_along_axis(nearest, order, axis=1)
        return result


class SearchState:
    """Routes of one solution with cached per-node values; see the module docstring."""

    def __init__(self, geometry: Geometry, objective: Objective, solution: Solution) -> None:
        self.geometry = geometry
        self.objective = objective
        n, m = geometry.num_tasks, geometry.num_robots
        self.num_tasks, self.num_robots = n, m
        size = n + m
        self.route_of = np.full(size, -1, dtype=np.int64)
        self.route_of[n:] = np.arange(m)
        self.position = np.zeros(size, dtype=np.int64)
        self.successor = np.arange(size, dtype=np.int64)
        self.predecessor = np.arange(size, dtype=np.int64)
        self.prefix = np.zeros(size, dtype=np.float64)
        self.lengths = np.zeros(m, dtype=np.float64)
        self.sizes = np.zeros(m, dtype=np.int64)
        self.sequences: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * m
        for robot, route in enumerate(solution.routes):
            self.set_route(robot, np.asarray(route, dtype=np.int64))

    # -- copying ---------------------------------------------------------------------------

    def copy(self) -> SearchState:
        twin = object.__new__(SearchState)
        twin.__dict__.update(self.__dict__)
        for name in (
            "route_of",
            "position",
            "successor",
            "predecessor",
            "prefix",
            "lengths",
            "sizes",
        ):
            setattr(twin, name, getattr(self, name).copy())
        twin.sequences = list(self.sequences)
        return twin

    def to_solution(self) -> Solution:
        return Solution(tuple(tuple(int(t) for t in seq) for seq in self.sequences))

    # -- updates ---------------------------------------------------------------------------

    def set_route(self, robot: int, sequence: np.ndarray) -> None:
        """Replace robot's route; the tasks it no longer visits must be re-homed by the caller
        (or marked unrouted with ``unroute``)."""
        sequence = np.asarray(sequence, dtype=np.int64)
        depot = self.num_tasks + robot
        self.sequences[robot] = sequence
        k = len(sequence)
        self.sizes[robot] = k
        if k == 0:
            self.successor[depot] = self.predecessor[depot] = depot
            self.lengths[robot] = 0.0
            return
        closed = np.empty(k + 2, dtype=np.int64)
        closed[0] = closed[-1] = depot
        closed[1:-1] = sequence
        edges = self.geometry.distance(closed[:-1], closed[1:])
        along = np.cumsum(edges)
        self.route_of[sequence] = robot
        self.position[sequence] = np.arange(1, k + 1)
        self.prefix[sequence] = along[:-1]
        self.successor[sequence] = closed[2:]
        self.predecessor[sequence] = closed[:-2]
        self.successor[depot] = sequence[0]
        self.predecessor[depot] = sequence[-1]
        self.lengths[robot] = along[-1]

    def unroute(self, tasks: np.ndarray) -> None:
        self.route_of[tasks] = -1

    # -- objective -------------------------------------------------------------------------

    def value(self) -> float:
        return self.objective(self.lengths)

    def key(self) -> tuple[float, tuple[float, ...]]:
        """Lexicographic rank: the objective, then the lengths longest first (plateaus)."""
        return self.value(), tuple(np.sort(self.lengths)[::-1].tolist())

    def top_three(self) -> tuple[np.ndarray, np.ndarray]:
        """Indices and lengths of the three longest routes (padded with -1 and 0)."""
        m = self.num_robots
        count = min(3, m)
        order = np.argsort(-self.lengths, kind="stable")[:count]
        indices = np.full(3, -1, dtype=np.int64)
        values = np.zeros(3, dtype=np.float64)
        indices[:count] = order
        values[:count] = self.lengths[order]
        return indices, values

    def values_after(self, route, new_length) -> np.ndarray:
        """Objective after one route takes a new length (arrays: one entry per candidate)."""
        lengths = self.lengths
        w = self.objective.makespan_weight
        total = lengths.sum() - lengths[route] + new_length
        others = np.where(np.argmax(lengths) == route, _second(lengths), lengths.max())
        return w * np.maximum(others, new_length) + (1.0 - w) * total / self.num_robots

    def pair_values(self, route_a, route_b, new_a, new_b) -> np.ndarray:
        """Objective after routes ``route_a`` and ``route_b`` (distinct) take lengths ``new_a``
        and ``new_b``; every argument may be an array (one entry per candidate move)."""
        indices, values = self.top_three()
        first_ok = (indices[0] != route_a) & (indices[0] != route_b)
        second_ok = (indices[1] != route_a) & (indices[1] != route_b)
        others = np.where(first_ok, values[0], np.where(second_ok, values[1], values[2]))
        new_max = np.maximum(np.maximum(new_a, new_b), others)
        total = self.lengths.sum() - self.lengths[route_a] - self.lengths[route_b] + new_a + new_b
        w = self.objective.makespan_weight
        return w * new_max + (1.0 - w) * total / self.num_robots


def _second(lengths: np.ndarray) -> float:
    """The second largest entry (0 with a single entry)."""
    if len(lengths) < 2:
        return 0.0
    return float(np.partition(lengths, len(lengths) - 2)[len(lengths) - 2])
