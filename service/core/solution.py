"""A solution: one ordered task list per robot, each route from its start through its tasks to
its end (its depot, unless the problem gives it another end or an open tour)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import InvalidSolutionError
from .objective import Objective, makespan, mean_length
from .problem import Problem
from .segments import LoadSegment, Schedule, load_profile, route_load_segment, route_schedule
from .travel import TravelCosts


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

    def validate(self, problem: Problem, *, allow_unassigned: bool = False) -> None:
        """Raise ``InvalidSolutionError`` unless every task is visited exactly once (eq. 3-4);
        with ``allow_unassigned``, at most once (the rest is reported as unassigned)."""
        if len(self.routes) != problem.num_robots:
            raise InvalidSolutionError(f"{len(self.routes)} routes for {problem.num_robots} robots")
        seen = np.zeros(problem.num_tasks, dtype=np.int64)
        for robot, route in enumerate(self.routes):
            for task in route:
                if not (isinstance(task, (int, np.integer)) and 0 <= task < problem.num_tasks):
                    raise InvalidSolutionError(f"robot {robot} visits unknown task {task!r}")
                seen[task] += 1
        missing = [] if allow_unassigned else np.flatnonzero(seen == 0).tolist()
        repeated = np.flatnonzero(seen > 1).tolist()
        if missing or repeated:
            raise InvalidSolutionError(
                f"every task must be visited exactly once; missing {missing[:10]}, "
                f"repeated {repeated[:10]}"
            )
        if problem.constraints.loaded:
            broken = self.load_violations(problem)
            if broken:
                raise InvalidSolutionError("; ".join(broken[:5]))

    def load_violations(self, problem: Problem) -> list[str]:
        """What the routes break of the shipments and capacities, one line per rule broken: a
        pickup or delivery without its other half on the same route, a delivery before its
        pickup, a load outside ``[0, capacity]`` somewhere on a route (empty: none)."""
        rules = problem.constraints
        found: list[str] = []
        if rules.has_pairs:
            robot_of = self.assignment(problem.num_tasks)
            position = np.full(problem.num_tasks, -1, dtype=np.int64)
            for route in self.routes:
                position[list(route)] = np.arange(len(route))
            paired = np.flatnonzero((rules.pair >= 0) & (robot_of >= 0))
            partner = rules.pair[paired]
            half = paired[robot_of[partner] != robot_of[paired]]
            if len(half):
                found.append(f"tasks {half[:10].tolist()} are on another route than their pair")
            pickups = paired[(rules.role[paired] == 1) & (robot_of[partner] == robot_of[paired])]
            backwards = pickups[position[rules.pair[pickups]] < position[pickups]]
            if len(backwards):
                found.append(
                    f"the deliveries of pickups {backwards[:10].tolist()} come before them"
                )
        if rules.num_dimensions:
            for robot, segment in enumerate(self.load_segments(problem)):
                if not segment.fits(rules.capacity[robot]):
                    found.append(
                        f"robot {robot} carries up to {segment.load.tolist()}, beyond its "
                        f"capacity {rules.capacity[robot].tolist()}"
                    )
        return found

    def load_segments(self, problem: Problem) -> list[LoadSegment]:
        """Each route's load segment (``core.segments.LoadSegment``): what it carries."""
        rules = problem.constraints
        return [
            route_load_segment(
                rules.delivery[list(route)],
                rules.pickup[list(route)],
                rules.amount[list(route)],
                rules.role[list(route)],
                rules.start_reserve[robot],
            )
            for robot, route in enumerate(self.routes)
        ]

    def loads(self, problem: Problem) -> list[np.ndarray]:
        """Per route, ``(len(route) + 1, D)``: what is on board at its start and after each
        stop (``core.segments.load_profile``; ``D = 0`` without loads)."""
        rules = problem.constraints
        return [
            load_profile(
                rules.delivery[list(route)],
                rules.pickup[list(route)],
                rules.amount[list(route)],
                rules.role[list(route)],
            )
            for route in self.routes
        ]

    def assignment(self, num_tasks: int) -> np.ndarray:
        """``assignment[i]`` = the robot that visits task ``i`` (-1 if none)."""
        result = np.full(num_tasks, -1, dtype=np.int64)
        for robot, route in enumerate(self.routes):
            result[list(route)] = robot
        return result

    def unassigned(self, num_tasks: int) -> np.ndarray:
        """The tasks no route visits, in index order."""
        return np.flatnonzero(self.assignment(num_tasks) < 0)

    def lengths(self, problem: Problem) -> np.ndarray:
        """Per-robot route lengths, start to end: from the distances matrix when the problem
        has one, else its travel costs (a matrix, or unrounded Euclidean)."""
        if problem.distances is not None:
            return self._matrix_sums(problem, problem.distances)
        return self.travel(problem)

    def _matrix_sums(self, problem: Problem, costs: TravelCosts) -> np.ndarray:
        n = problem.num_tasks
        return np.array(
            [
                costs.route_length(n + robot, np.asarray(route, dtype=np.int64))
                for robot, route in enumerate(self.routes)
            ],
            dtype=np.float64,
        )

    def travel(self, problem: Problem) -> np.ndarray:
        """Per-robot travel cost start to end on the problem's travel costs (what tours are
        ordered on; equal to ``lengths`` unless a separate distances matrix is given)."""
        if problem.free_ends and problem.costs is None:
            n = problem.num_tasks
            lengths = []
            for robot, route in enumerate(self.routes):
                path = np.array([n + robot, *route, n + robot], dtype=np.int64)
                lengths.append(float(problem.node_distances(path[:-1], path[1:]).sum()))
            return np.array(lengths, dtype=np.float64)
        if problem.costs is not None:
            return self._matrix_sums(problem, problem.costs)
        return np.array(
            [
                tour_length(problem.depots[robot], problem.tasks[list(route)])
                for robot, route in enumerate(self.routes)
            ],
            dtype=np.float64,
        )

    def durations(self, problem: Problem) -> np.ndarray:
        """Per-robot route durations: travel / speed + the service times of its tasks (equal
        to the lengths when speeds are 1, service times 0 and there is one metric); with
        windows or shifts, end time - start time of the schedule (waiting included)."""
        rules = problem.constraints
        if rules.timed:
            return np.array([s.duration for s in self.schedules(problem)], dtype=np.float64)
        if rules.trivial:
            return self.travel(problem)
        service = np.array(
            [rules.service_time[list(route)].sum() for route in self.routes], dtype=np.float64
        )
        return np.asarray(self.travel(problem) / rules.speed + service)

    def arrival_times(self, problem: Problem) -> list[np.ndarray]:
        """For each route, the time each task is reached (time 0: the route's start), before
        its own service (one cost lookup for all routes: this runs on every answer)."""
        rules = problem.constraints
        n = problem.num_tasks
        sizes = np.array([len(route) for route in self.routes], dtype=np.int64)
        if sizes.sum() == 0:
            return [np.zeros(0, dtype=np.float64) for _ in self.routes]
        tasks = np.fromiter((t for route in self.routes for t in route), dtype=np.int64)
        owner = np.repeat(np.arange(len(self.routes)), sizes)
        first = np.concatenate([[0], np.cumsum(sizes)[:-1]])  # each route's first leg
        previous = np.concatenate([[0], tasks[:-1]])
        is_first = np.zeros(len(tasks), dtype=bool)
        is_first[first[sizes > 0]] = True
        previous = np.where(is_first, n + owner, previous)
        legs = problem.node_distances(previous, tasks) / rules.speed[owner]
        # the service of the task before each leg (none before a route's first task)
        waits = np.where(is_first, 0.0, rules.service_time[previous.clip(max=max(n - 1, 0))])
        along = np.cumsum(legs + waits)
        at = first.clip(max=len(tasks) - 1)  # an empty route's entry is repeated 0 times
        start = np.repeat(along[at] - (legs + waits)[at], sizes)
        times = along - start
        bounds = np.cumsum(sizes)[:-1]
        return [np.asarray(part) for part in np.split(times, bounds)]

    def schedules(self, problem: Problem) -> list[Schedule]:
        """Each route's exact schedule under the windows and shifts (``core.segments``)."""
        rules = problem.constraints
        n = problem.num_tasks
        result = []
        for robot, route in enumerate(self.routes):
            path = np.array([n + robot, *route, n + robot], dtype=np.int64)
            legs = problem.node_distances(path[:-1], path[1:]) * rules.inverse_speed[robot]
            result.append(
                route_schedule(
                    legs,
                    rules.service_time[list(route)],
                    rules.time_windows,
                    np.asarray(route, dtype=np.int64),
                    float(rules.shift[robot, 0]),
                    float(rules.shift[robot, 1]),
                )
            )
        return result

    def values(self, problem: Problem) -> np.ndarray:
        """What the objective is on, per route: the durations, or with windows or shifts the
        end times (the fleet is done when its last robot is; equal to the durations when
        every robot starts at 0 and nothing waits)."""
        if not problem.constraints.timed:
            return self.durations(problem)
        return np.array([s.end_time for s in self.schedules(problem)], dtype=np.float64)

    def makespan(self, problem: Problem) -> float:
        """The latest route end (the longest duration without windows or shifts)."""
        return makespan(self.values(problem))

    def mean_length(self, problem: Problem) -> float:
        return mean_length(self.lengths(problem))

    def objective(self, problem: Problem, objective: Objective | None = None) -> float:
        """Eq. 10 on the route values (durations; end times with windows or shifts)."""
        return (objective or Objective())(self.values(problem))
