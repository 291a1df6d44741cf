"""The routing protocol: order one robot's tasks into a closed tour from its depot."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from ..core.errors import RoutingError
from ..core.problem import Problem
from ..core.solution import Solution
from .coincident import group_coincident, order_distinct


@runtime_checkable
class TourSolver(Protocol):
    """Orders the stops of one robot; ``order(depot, stops)`` is a permutation of ``range(k)``.

    The tour is depot -> stops[order[0]] -> ... -> stops[order[-1]] -> depot. On an explicit
    cost matrix a tour is its cost block instead (node 0 the depot, ``routing.matrix``):
    ``order_many_matrices``.
    """

    @property
    def name(self) -> str: ...

    def order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray: ...

    def order_many(self, tours: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]: ...

    def order_many_matrices(self, blocks: Sequence[np.ndarray]) -> list[np.ndarray]: ...


class OrderEachTour:
    """``order_many`` for solvers that order one tour at a time in this process; coincident
    stops are merged before ``order`` sees them (``routing.coincident``)."""

    name: str

    def order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def order_many(self, tours: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]:
        return [order_distinct(self.order, depot, stops) for depot, stops in tours]

    def order_matrix(self, block: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def order_many_matrices(self, blocks: Sequence[np.ndarray]) -> list[np.ndarray]:
        return [self.order_matrix(np.asarray(block, dtype=np.float64)) for block in blocks]


def order_tasks(
    problem: Problem, solver: TourSolver, tours: Sequence[tuple[int, np.ndarray]]
) -> list[np.ndarray]:
    """The order of each ``(robot, task indices)`` tour, in one solver call for all of them.

    On a travel-cost matrix the solver gets each tour's cost block, with tasks that share a
    location merged into one stop (visited in a row, for free: the diagonal is 0) and
    expanded afterwards; otherwise depot and stop coordinates.

    A robot that ends elsewhere than it starts (another end, or an open tour) has a path to
    order, not a closed tour. It is given as a cost block too, whose depot row holds the
    costs from the start and whose depot column the costs into the end (0 for an open tour):
    a closed tour on that block is exactly the path start -> stops -> end, an asymmetric TSP
    (LKH solves it through its symmetric 2N-node transform).

    Every order is checked to be a permutation of its tour's positions (``RoutingError``
    otherwise), so no caller sees a solver's malformed answer.
    """
    orders = _unchecked_orders(problem, solver, tours)
    if len(orders) != len(tours):
        raise RoutingError(f"{solver.name} returned {len(orders)} tours for {len(tours)}")
    checked = []
    for (_, tasks), order in zip(tours, orders, strict=True):
        order = np.asarray(order, dtype=np.int64)
        if len(order) != len(tasks) or not np.array_equal(np.sort(order), np.arange(len(tasks))):
            raise RoutingError(f"{solver.name} returned an order that is not a permutation")
        checked.append(order)
    return checked


def _unchecked_orders(
    problem: Problem, solver: TourSolver, tours: Sequence[tuple[int, np.ndarray]]
) -> list[np.ndarray]:
    if problem.costs is None:
        if not problem.free_ends:
            return solver.order_many(
                [(problem.depots[robot], problem.tasks[tasks]) for robot, tasks in tours]
            )
        closed = (~problem.open_tour) & (problem.ends == problem.depots).all(axis=1)
        paths = [k for k, (robot, _) in enumerate(tours) if not closed[robot]]
        loops = [k for k, (robot, _) in enumerate(tours) if closed[robot]]
        result: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * len(tours)
        if loops:
            loop_orders = solver.order_many(
                [(problem.depots[tours[k][0]], problem.tasks[tours[k][1]]) for k in loops]
            )
            for k, order in zip(loops, loop_orders, strict=True):
                result[k] = np.asarray(order, dtype=np.int64)
        if paths:
            path_orders = _order_blocks(problem, solver, [tours[k] for k in paths])
            for k, order in zip(paths, path_orders, strict=True):
                result[k] = order
        return result
    return _order_blocks(problem, solver, tours)


def _order_blocks(
    problem: Problem, solver: TourSolver, tours: Sequence[tuple[int, np.ndarray]]
) -> list[np.ndarray]:
    n = problem.num_tasks
    blocks, groups = [], []
    for robot, tasks in tours:
        tasks = np.asarray(tasks, dtype=np.int64)
        if problem.costs is not None:
            where = problem.costs.locations[tasks][:, None].astype(np.float64)
        else:
            where = problem.tasks[tasks]
        group = group_coincident(where)
        kept = tasks if group is None else tasks[group.representatives]
        nodes = np.concatenate([[n + robot], kept])
        blocks.append(problem.node_distances(nodes[:, None], nodes[None, :]))
        groups.append(group)
    orders = solver.order_many_matrices(blocks)
    if len(orders) != len(groups):
        raise RoutingError(f"{solver.name} returned {len(orders)} tours for {len(groups)}")
    return [
        np.asarray(order, dtype=np.int64) if group is None else group.expand(order)
        for order, group in zip(orders, groups, strict=True)
    ]


def route_assignment(problem: Problem, assignment: np.ndarray, solver: TourSolver) -> Solution:
    """One TSP per robot: ``assignment[i]`` is the robot of task ``i``."""
    assignment = np.asarray(assignment, dtype=np.int64)
    members = [np.flatnonzero(assignment == robot) for robot in range(problem.num_robots)]
    # One call for all tours, so an out-of-process solver pays one round trip per allocation.
    orders = order_tasks(problem, solver, list(enumerate(members)))
    return Solution(
        tuple(tuple(int(t) for t in tasks[order]) for tasks, order in zip(members, orders))
    )
