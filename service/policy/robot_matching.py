"""Which robot of a shared depot takes which of the sector cut's task sets.

The sector cut (``decoding.sector_allocation``) gives a depot's k-th sector to its k-th robot:
right when the robots are interchangeable (the paper's problem), blind when they are not. A
robot that ends at a charger on the far side of the depot, drives twice as fast or has an
open tour makes some sectors cheap and others dear for it. ``matched_to_robots`` hands the
sets to the robots by a min-max matching on an estimate of each robot's duration on each
set: the set's closed tour from the depot (nearest neighbour + 2-opt, ``batched_two_opt``),
its return leg replaced by the best last leg to the robot's end (none on an open tour),
divided by the robot's speed, plus the set's service times. The sets themselves are the
network's; only their owners change, and robots that are alike keep the cut's order, so the
paper's problem is decoded exactly as before. Numpy only; the problem's own frame (the
matching is the same on a shifted, scaled or rotated copy).
"""

from __future__ import annotations

import numpy as np

from ..core.assignment import linear_assignment
from ..core.problem import Problem
from ..routing.batched_two_opt import indexed_two_opt_lengths

# Locations closer than this (relative to the map's extent) are one place.
_SAME_PLACE = 1e-9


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
    depots = np.asarray(problem.depots, dtype=np.float64)
    extent = float(np.ptp(np.vstack([depots, problem.tasks]), axis=0).max(initial=0.0)) or 1.0
    keys = np.round(depots / (extent * _SAME_PLACE)).astype(np.int64)
    _, place = np.unique(keys, axis=0, return_inverse=True)
    traits = _robot_traits(problem)
    groups = []
    for label in np.unique(place):
        robots = np.flatnonzero(place.reshape(-1) == label)
        if len(robots) >= 2 and not (traits[robots] == traits[robots[0]]).all():
            groups.append(robots)
    return groups


def set_durations(problem: Problem, robots: np.ndarray, held: list[np.ndarray]) -> np.ndarray:
    """(K, K) the estimated duration of robot ``robots[b]`` serving ``held[a]`` from their
    shared depot."""
    depot = np.asarray(problem.depots[robots[0]], dtype=np.float64)
    tasks = np.asarray(problem.tasks, dtype=np.float64)
    points = np.vstack([depot[None, :], tasks])
    width = max((len(h) for h in held), default=0) + 1
    nodes = np.zeros((len(held), width), dtype=np.int64)
    sizes = np.array([len(h) for h in held], dtype=np.int64)
    for a, h in enumerate(held):
        nodes[a, 1 : len(h) + 1] = h + 1
    closed = indexed_two_opt_lengths(points, nodes, sizes) if width > 1 else np.zeros(len(held))
    ends = np.asarray(problem.ends[robots], dtype=np.float64)
    rules = problem.constraints
    speed = rules.speed[robots]
    service = np.array([float(rules.service_time[h].sum()) for h in held])
    cost = np.zeros((len(held), len(robots)))
    for a, h in enumerate(held):
        if len(h) == 0:
            cost[a] = np.linalg.norm(ends - depot, axis=1)
            continue
        back = np.linalg.norm(tasks[h] - depot, axis=1)  # (|h|,)
        to_end = np.linalg.norm(tasks[h][:, None, :] - ends[None, :, :], axis=2)  # (|h|, K)
        # closed tour, its last leg home replaced by the cheapest last leg to the end
        change = (to_end - back[:, None]).min(axis=0)
        change[problem.open_tour[robots]] = -back.max()
        cost[a] = closed[a] + change
    return cost / speed[None, :] + service[:, None]


def min_max_matching(cost: np.ndarray) -> np.ndarray:
    """``column[r]`` for each row of the square ``cost``: the largest matched cost as small as
    possible, then the sum (Hungarian method under the bottleneck's threshold)."""
    values = np.unique(cost)
    low, high = 0, len(values) - 1
    while low < high:  # the least threshold under which a perfect matching exists
        middle = (low + high) // 2
        over = (cost > values[middle]).astype(np.float64)
        matched = linear_assignment(over)
        if over[np.arange(len(cost)), matched].sum() == 0:
            high = middle
        else:
            low = middle + 1
    penalty = float(np.abs(cost).sum()) + 1.0
    return linear_assignment(np.where(cost > values[low], cost + penalty, cost))


def matched_to_robots(problem: Problem, allocation: np.ndarray) -> np.ndarray:
    """``allocation`` with each shared depot's task sets handed to the robots that fit them
    (the module's docstring); unchanged where the depot's robots are alike."""
    result = np.asarray(allocation, dtype=np.int64).copy()
    for robots in _groups(problem):
        held = [np.flatnonzero(allocation == robot) for robot in robots]
        cost = set_durations(problem, robots, held)
        if problem.constraints.has_skills:
            # a set's tasks that a robot may not serve weigh more than any duration: the
            # matching keeps the skills wherever the sets allow it (``compatible`` the rest)
            allowed = problem.constraints.allowed[:, robots]
            refused = np.stack([(~allowed[h]).sum(axis=0) for h in held])
            cost = cost + refused * (float(np.abs(cost).sum()) + 1.0)
        owner = min_max_matching(cost)
        for tasks, target in zip(held, owner):
            result[tasks] = robots[target]
    return result
