"""The routing protocol: order one robot's tasks into a closed tour from its depot."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from ..core.problem import Problem
from ..core.solution import Solution


@runtime_checkable
class TourSolver(Protocol):
    """Orders the stops of one robot; ``order(depot, stops)`` is a permutation of ``range(k)``.

    The tour is depot -> stops[order[0]] -> ... -> stops[order[-1]] -> depot.
    """

    name: str

    def order(self, depot: np.ndarray, stops: np.ndarray) -> np.ndarray: ...

    def order_many(
        self, tours: Sequence[tuple[np.ndarray, np.ndarray]]
    ) -> list[np.ndarray]: ...


def closed_form_order(depot: np.ndarray, stops: np.ndarray) -> np.ndarray | None:
    """The optimal order of tiny tours (at most 3 stops), or None when the tour is larger.

    With 0, 1 or 2 stops every order has the same length; with 3 stops there are only three
    distinct tours, so we compare them exactly.
    """
    k = len(stops)
    if k <= 2:
        return np.arange(k)
    if k == 3:
        best, best_length = None, np.inf
        for candidate in ((0, 1, 2), (1, 0, 2), (0, 2, 1)):
            path = np.concatenate([depot[None], stops[list(candidate)], depot[None]])
            length = np.hypot(*np.diff(path, axis=0).T).sum()
            if length < best_length - 1e-15:
                best, best_length = candidate, length
        return np.array(best)
    return None


def route_assignment(problem: Problem, assignment: np.ndarray, solver: TourSolver) -> Solution:
    """One TSP per robot: ``assignment[i]`` is the robot of task ``i``."""
    assignment = np.asarray(assignment, dtype=np.int64)
    members = [np.flatnonzero(assignment == robot) for robot in range(problem.num_robots)]
    # One call for all tours, so an out-of-process solver pays one round trip per allocation.
    orders = solver.order_many(
        [(problem.depots[robot], problem.tasks[tasks]) for robot, tasks in enumerate(members)]
    )
    return Solution(tuple(tuple(int(t) for t in tasks[order]) for tasks, order in zip(members, orders)))
