"""A solution: one ordered task list per robot, each tour leaving and returning to its own depot."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import InvalidSolutionError
from .objective import Objective, makespan, mean_length
from .problem import Problem


def tour_length(depot: np.ndarray, stops: np.ndarray) -> float:
    """Length of the closed tour depot -> stops[0] -> ... -> stops[-1] -> depot."""
    if len(stops) == 0:
        return 0.0
    path = np.concatenate([depot[None, :], stops, depot[None, :]], axis=0)
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


@dataclass(frozen=True)
class Solution:
    """``routes[j]`` lists the task indices robot ``j`` visits, in order.

    The representation itself encodes eq. 5-8 of the paper: a robot's tour is the closed walk
    from its own depot through its tasks and back, so it cannot visit another robot's depot or
    contain a sub-tour; ``validate`` checks what the representation cannot (eq. 3-4).
    """

    routes: tuple[tuple[int, ...], ...]

    @classmethod
    def from_lists(cls, routes: Sequence[Sequence[int]]) -> Solution:
        return cls(tuple(tuple(int(t) for t in route) for route in routes))

    @classmethod
    def from_assignment_order(cls, assignment: np.ndarray, num_robots: int) -> Solution:
        """Routes in task-index order from ``assignment[i] = robot of task i`` (not yet routed)."""
        routes: list[list[int]] = [[] for _ in range(num_robots)]
        for task, robot in enumerate(np.asarray(assignment, dtype=np.int64).tolist()):
            routes[robot].append(task)
        return cls.from_lists(routes)

    def validate(self, problem: Problem) -> None:
        """Raise ``InvalidSolutionError`` unless every task is visited exactly once (eq. 3-4)."""
        if len(self.routes) != problem.num_robots:
            raise InvalidSolutionError(f"{len(self.routes)} routes for {problem.num_robots} robots")
        seen = np.zeros(problem.num_tasks, dtype=np.int64)
        for robot, route in enumerate(self.routes):
            for task in route:
                if not (isinstance(task, (int, np.integer)) and 0 <= task < problem.num_tasks):
                    raise InvalidSolutionError(f"robot {robot} visits unknown task {task!r}")
                seen[task] += 1
        if (seen != 1).any():
            missing = np.flatnonzero(seen == 0).tolist()
            repeated = np.flatnonzero(seen > 1).tolist()
            raise InvalidSolutionError(
                f"every task must be visited exactly once; missing {missing[:10]}, "
                f"repeated {repeated[:10]}"
            )

    def assignment(self, num_tasks: int) -> np.ndarray:
        """``assignment[i]`` = the robot that visits task ``i`` (-1 if none)."""
        result = np.full(num_tasks, -1, dtype=np.int64)
        for robot, route in enumerate(self.routes):
            result[list(route)] = robot
        return result

    def lengths(self, problem: Problem) -> np.ndarray:
        """Per-robot tour lengths: from the travel-cost matrix when the problem has one, else
        unrounded Euclidean."""
        if problem.costs is not None:
            n = problem.num_tasks
            return np.array(
                [
                    problem.costs.route_length(n + robot, np.asarray(route, dtype=np.int64))
                    for robot, route in enumerate(self.routes)
                ],
                dtype=np.float64,
            )
        return np.array(
            [
                tour_length(problem.depots[robot], problem.tasks[list(route)])
                for robot, route in enumerate(self.routes)
            ],
            dtype=np.float64,
        )

    def makespan(self, problem: Problem) -> float:
        return makespan(self.lengths(problem))

    def mean_length(self, problem: Problem) -> float:
        return mean_length(self.lengths(problem))

    def objective(self, problem: Problem, objective: Objective | None = None) -> float:
        return (objective or Objective())(self.lengths(problem))
