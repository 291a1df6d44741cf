"""The routing protocol: order one robot's tasks into a closed tour from its depot."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from ..core.errors import RoutingError
from ..core.problem import Problem
from ..core.solution import Solution


@runtime_checkable
class TourSolver(Protocol):
    """Orders the stops of one robot; ``order(depot, stops)`` is a permutation of ``range(k)``.

    The tour is depot -> stops[order[0]] -> ... -> stops[order[-1]] -> depot.
    """

    name: str

    def order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray: ...

    def order_many(self, tours: Sequence[tuple[np.ndarray, np.ndarray]]) -> list[np.ndarray]: ...


class OrderEachTour:
    """``order_many`` for solvers that order one tour at a time in this process."""

    def order_many(self, tours) -> list[np.ndarray]:
        return [self.order(depot, stops) for depot, stops in tours]


def route_assignment(problem: Problem, assignment: np.ndarray, solver: TourSolver) -> Solution:
    """One TSP per robot: ``assignment[i]`` is the robot of task ``i``."""
    assignment = np.asarray(assignment, dtype=np.int64)
    members = [np.flatnonzero(assignment == robot) for robot in range(problem.num_robots)]
    # One call for all tours, so an out-of-process solver pays one round trip per allocation.
    orders = solver.order_many(
        [(problem.depots[robot], problem.tasks[tasks]) for robot, tasks in enumerate(members)]
    )
    if len(orders) != len(members):
        raise RoutingError(f"{solver.name} returned {len(orders)} tours for {len(members)} robots")
    routes = []
    for tasks, order in zip(members, orders, strict=True):
        order = np.asarray(order, dtype=np.int64)
        if len(order) != len(tasks) or not np.array_equal(np.sort(order), np.arange(len(tasks))):
            raise RoutingError(f"{solver.name} returned an order that is not a permutation")
        routes.append(tuple(int(t) for t in tasks[order]))
    return Solution(tuple(routes))
