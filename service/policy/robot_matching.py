"""Which robot of a shared depot takes which of the sector cut's task sets.

The sector cut (``decoding.sector_allocation``) gives a depot's k-th sector to its k-th robot:
right when the robots are interchangeable (the paper's problem), blind when they are not. A
robot that ends at a charger on the far side of the depot, drives twice as fast or has an
open tour makes some sectors cheap and others dear for it. ``FleetEstimates.matched`` hands
the sets to the robots by a min-max matching on an estimate of each robot's duration on each
set: the set's closed tour from the depot (nearest neighbour + 2-opt, ``batched_two_opt``),
its return leg replaced by the best last leg to the robot's end (none on an open tour),
divided by the robot's speed, plus the set's service times. The sets themselves are the
network's; only their owners change, and robots that are alike keep the cut's order, so the
paper's problem is decoded exactly as before. ``FleetEstimates.durations`` is the estimate the
decoder's arbiter ranks a fleet's candidates by (a path to a robot's end measured as such).
Numpy only; the problem's own frame (the matching is the same on a shifted, scaled or
rotated copy).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..core.assignment import linear_assignment
from ..core.problem import Problem
from ..heuristics.allocators import depot_groups
from ..routing.batched_two_opt import indexed_two_opt_lengths

# A measured tour: (depot node, end node or -1 for a closed tour, the members' bytes).
_TourKey = tuple[int, int, bytes]


def _robot_traits(problem: Problem) -> np.ndarray:
    """(M, F) what makes a robot's route cost differ from another's at the same depot."""
    rules = problem.constraints
    columns = [
        problem.ends,
        problem.open_tour.astype(np.float64),
        rules.speed,
        rules.max_distance,
        rules.max_duration,
    ]
    if rules.has_skills:
        columns.append(np.asarray(rules.robot_skills, dtype=np.float64))
    return np.column_stack(columns)


def _groups(problem: Problem) -> list[np.ndarray]:
    """The robots of every start location two or more robots share and that differ."""
    traits = _robot_traits(problem)
    _, members = depot_groups(np.asarray(problem.depots, dtype=np.float64))
    return [
        robots
        for robots in members
        if len(robots) >= 2 and not (traits[robots] == traits[robots[0]]).all()
    ]


class FleetEstimates:
    """Estimated durations of a fleet's robots on task sets, with every closed tour computed
    once per decoding (a set keeps its tour when the matching hands it to another robot of
    its depot, and the arbiter judges the sets the matching just measured)."""

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.tasks = np.asarray(problem.tasks, dtype=np.float64)
        self.depots = np.asarray(problem.depots, dtype=np.float64)
        self.ends = np.asarray(problem.ends, dtype=np.float64)
        self.points = np.vstack([self.tasks, self.depots, self.ends])
        differ = np.linalg.norm(self.ends - self.depots, axis=1) > 0
        self._ends_elsewhere = differ & ~problem.open_tour
        # robots standing at one place share one depot node (the first of them)
        _, first, place = np.unique(self.depots, axis=0, return_index=True, return_inverse=True)
        self.depot_node = problem.num_tasks + first[place.reshape(-1)]
        self.groups = _groups(problem)
        self._closed: dict[_TourKey, float] = {}

    def closed_lengths(self, allocations: np.ndarray, through_ends: bool = False) -> np.ndarray:
        """(C, M) each robot's closed tour over its tasks from its start, nearest neighbour +
        2-opt (``routing.batched_two_opt``). ``through_ends``: a robot that ends elsewhere
        (not on an open tour) gets its path from its start through its tasks to its end."""
        n, m = self.problem.num_tasks, self.problem.num_robots
        elsewhere = self._ends_elsewhere if through_ends else np.zeros(m, dtype=bool)
        wanted: dict[_TourKey, np.ndarray] = {}
        keys = []
        for allocation in allocations:
            order = np.argsort(allocation, kind="stable")
            bounds = np.searchsorted(allocation[order], np.arange(m + 1))
            for robot in range(m):
                members = order[bounds[robot] : bounds[robot + 1]]
                end = n + m + robot if elsewhere[robot] else -1
                key = (int(self.depot_node[robot]), end, members.tobytes())
                keys.append(key)
                wanted[key] = members
        self._measure(wanted)
        return np.array([self._closed[k] for k in keys]).reshape(len(allocations), m)

    def _measure(self, wanted: dict[_TourKey, np.ndarray]) -> None:
        """The tours of ``wanted`` (key: depot node, end node or -1, the members' bytes; value:
        the members, ascending) not measured yet, in one batched 2-opt."""
        missing = {key: members for key, members in wanted.items() if key not in self._closed}
        if not missing:
            return
        width = max(len(members) for members in missing.values()) + 2
        nodes = np.empty((len(missing), width), dtype=np.int64)
        sizes = np.empty(len(missing), dtype=np.int64)
        path_ends = np.zeros(len(missing), dtype=np.int64)
        for row, ((depot, end, _), members) in enumerate(missing.items()):
            stops = members if end < 0 else np.append(members, end)
            nodes[row] = depot
            nodes[row, 1 : len(stops) + 1] = stops
            sizes[row] = len(stops)
            if end >= 0:  # a path that ends there: the way back home is free
                path_ends[row] = len(stops)
        lengths = indexed_two_opt_lengths(self.points, nodes, sizes, path_ends)
        self._closed.update(zip(missing, lengths.tolist()))

    def _end_change(self, members: np.ndarray, robots: np.ndarray) -> np.ndarray:
        """(K,) per robot the cheapest change of the last leg of a closed tour over
        ``members`` from its start: home replaced by its end (none on an open tour)."""
        if len(members) == 0:
            legs = np.linalg.norm(self.ends[robots] - self.depots[robots], axis=1)
            return np.where(self.problem.open_tour[robots], 0.0, legs)
        points = self.tasks[members]
        back = np.linalg.norm(points[:, None, :] - self.depots[robots][None], axis=2)
        to_end = np.linalg.norm(points[:, None, :] - self.ends[robots][None], axis=2)
        change = (to_end - back).min(axis=0)
        return np.where(self.problem.open_tour[robots], -back.max(axis=0), change)

    def durations(self, candidates: Sequence[np.ndarray]) -> np.ndarray:
        """(C, M) each candidate allocation's estimated duration per robot: its tasks' closed
        tour from the robot's start, the way home replaced by the cheapest last leg to its
        end (none on an open tour), over its speed, plus their service times. What the
        decoder's arbiter ranks a fleet's candidates by (``decoding.decode_greedy``)."""
        m = self.problem.num_robots
        allocations = np.asarray(candidates, dtype=np.int64).reshape(len(candidates), -1)
        paths = self.closed_lengths(allocations, through_ends=True)
        rules = self.problem.constraints
        robots = np.arange(m)
        opened = self.problem.open_tour
        result = np.empty_like(paths)
        for c, allocation in enumerate(allocations):
            change = np.zeros(m)
            for r in np.flatnonzero(opened):  # an open tour does not drive its way home
                change[r] = self._end_change(np.flatnonzero(allocation == r), robots[r : r + 1])[0]
            service = np.bincount(allocation, weights=rules.service_time, minlength=m)
            result[c] = (paths[c] + change) / rules.speed + service
        return result

    def set_durations(self, robots: np.ndarray, held: list[np.ndarray]) -> np.ndarray:
        """(K, K) the estimated duration of robot ``robots[b]`` serving ``held[a]`` from their
        shared depot."""
        rules = self.problem.constraints
        lengths = self._set_lengths(robots, held)
        cost = np.stack([lengths[a] + self._end_change(h, robots) for a, h in enumerate(held)])
        service = np.array([float(rules.service_time[h].sum()) for h in held])
        return cost / rules.speed[robots][None, :] + service[:, None]

    def _set_lengths(self, robots: np.ndarray, held: list[np.ndarray]) -> np.ndarray:
        """(K,) the closed tour of each set from the robots' shared depot (cached)."""
        depot = int(self.depot_node[robots[0]])
        wanted = {(depot, -1, np.sort(h).tobytes()): np.sort(h) for h in held}
        self._measure(wanted)
        return np.array([self._closed[(depot, -1, np.sort(h).tobytes())] for h in held])

    def matched(self, allocation: np.ndarray) -> np.ndarray:
        """``allocation`` with each shared depot's task sets handed to the robots that fit
        them (the module's docstring); unchanged where the depot's robots are alike."""
        return self.relabelling(allocation)[np.asarray(allocation, dtype=np.int64)]

    def relabelling(self, allocation: np.ndarray) -> np.ndarray:
        """(M,) the robot each robot's set of ``allocation`` goes to (``matched``)."""
        result = np.arange(self.problem.num_robots)
        rules = self.problem.constraints
        for robots in self.groups:
            held = [np.flatnonzero(allocation == robot) for robot in robots]
            cost = self.set_durations(robots, held)
            if rules.has_skills:
                # a set's tasks that a robot may not serve weigh more than any duration: the
                # matching keeps the skills wherever the sets allow it (``compatible`` the rest)
                allowed = rules.allowed[:, robots]
                refused = np.stack([(~allowed[h]).sum(axis=0) for h in held])
                cost = cost + refused * (float(np.abs(cost).sum()) + 1.0)
            result[robots] = robots[min_max_matching(cost)]
        return result

    def prefetch(self, candidates: Sequence[np.ndarray]) -> None:
        """Compute the closed tours of every set of ``candidates`` from its depot in one
        batched call (what the matching reads)."""
        if len(candidates):
            self.closed_lengths(np.asarray(candidates, dtype=np.int64))


def min_max_matching(cost: np.ndarray) -> np.ndarray:
    """``column[r]`` for each row of the square ``cost``: the largest matched cost as small as
    possible, then the sum (Hungarian method with every cost above the bottleneck
    penalized)."""
    values = np.unique(cost)
    rows = np.arange(len(cost))
    penalty = float(np.abs(cost).sum()) + 1.0

    def under(threshold: float) -> np.ndarray | None:
        """The least-sum matching with no cost above ``threshold``, if there is one."""
        column = linear_assignment(np.where(cost > threshold, cost + penalty, cost))
        return column if cost[rows, column].max() <= threshold else None

    # every row and every column needs one entry under the threshold: the largest of their
    # least entries bounds it from below, and is most often the answer (one matching)
    bound = max(float(cost.min(axis=1).max()), float(cost.min(axis=0).max()))
    low, high = int(np.searchsorted(values, bound)), len(values) - 1
    best = under(values[low])
    if best is not None:
        return best
    found = linear_assignment(cost)  # under the largest value: any least-sum matching
    low += 1
    while low < high:  # the least threshold under which a perfect matching exists
        middle = (low + high) // 2
        column = under(values[middle])
        if column is None:
            low = middle + 1
        else:
            high, found = middle, column
    return found
