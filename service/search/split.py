"""Route first, cluster second: one LKH tour over every task, split optimally for the min-max.

The giant tour (LKH over the depot and all tasks) is a cycle of the tasks; cutting it into at
most ``m`` arcs of consecutive tasks, each served as depot -> arc -> depot, gives an
allocation whose tours follow the giant tour. The best cut for the makespan, over every
rotation of the cycle at once, is found by bisection on the makespan ``L``:

- an arc from position ``i`` to ``j`` costs ``d0[i] + P[j] - P[i] + d0[j]`` (``P``: the
  prefix sums of the giant tour's legs, ``d0``: the depot distances). With the triangle
  inequality ``P[j] + d0[j]`` never decreases in ``j``, so the longest arc from ``i`` within
  ``L`` is one ``searchsorted`` for every ``i`` at once;
- greedy arcs are optimal for one rotation (an arc that ends later never hurts the next one),
  so ``L`` is feasible when ``m`` greedy jumps from some start cover the whole cycle: ``m``
  vectorised pointer steps over all ``n`` starts.

The split's arcs are then routed with the tour solver (each arc's own LKH tour), so the start
is a routed solution like every other. It applies where the sweep does (one depot, closed
tours, coordinates, no fleet rules) and is one start for the search (``search.starts``), a
different basin from the sweep's sectors (HGA's split, Mahmoudinazlou & Kwon).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..core.problem import Problem
from ..core.solution import Solution
from ..routing.lkh import LKHSolver
from ..routing.protocol import TourSolver, route_assignment
from .starts import sweep_applies

#: Bisection steps on the makespan (each halves the interval; 40 reach ~1e-12 of it).
BISECTION_STEPS = 40
#: The giant tour skips LKH's subgradient ascent beyond this many stops (Delaunay candidates):
#: at n = 1000 it takes about half the time for a tour 0.2 % longer (docs/search-at-scale.md).
GIANT_TOUR_ASCENT_STOPS = 100
#: The split start is built only where the time left is at least this many seconds per task
#: (its giant tour and routing cost about a millisecond per task at n = 1000).
SECONDS_PER_TASK = 0.004


def _cover(jumps: np.ndarray, n: int, m: int) -> np.ndarray:
    """Where ``m`` greedy arcs from each start ``0..n-1`` end (indices into the doubled
    cycle); start ``r`` is covered when it reaches ``r + n``."""
    position = np.arange(n)
    for _ in range(m):
        position = jumps[np.minimum(position, 2 * n - 1)]
    return position


def _jumps(depot_distance: np.ndarray, prefix: np.ndarray, limit: float) -> np.ndarray:
    """``jumps[i]``: one past the last position of the longest arc from ``i`` costing at most
    ``limit`` (``i`` itself where even the single task's round trip is longer)."""
    # non-decreasing along the doubled cycle with exact arithmetic (triangle inequality);
    # the running maximum keeps searchsorted's precondition under rounding
    reach = np.maximum.accumulate(prefix + depot_distance)
    # arc(i, j) <= limit  <=>  reach[j] <= limit - d0[i] + P[i]
    ends = np.searchsorted(reach, limit - depot_distance + prefix, side="right")
    return np.asarray(np.maximum(ends, np.arange(len(prefix))))


def split_cycle(
    depot: np.ndarray, tasks: np.ndarray, cycle: np.ndarray, num_robots: int
) -> tuple[np.ndarray, float]:
    """The best cut of ``cycle`` (a cyclic order of the task indices) into at most
    ``num_robots`` arcs for the makespan: (the robot of each task, the longest arc's tour)."""
    n = len(cycle)
    if n == 0:
        return np.zeros(0, dtype=np.int64), 0.0
    doubled = np.concatenate([cycle, cycle])
    points = tasks[doubled]
    legs = np.hypot(*np.diff(points, axis=0).T)
    prefix = np.concatenate([[0.0], np.cumsum(legs)])
    depot_distance = np.hypot(*(points - depot).T)
    low = float(2.0 * depot_distance.max())  # every task's own round trip
    high = float(2.0 * depot_distance.max() + prefix[n - 1]) * (1.0 + 1e-12)
    best_limit = high
    for _ in range(BISECTION_STEPS):
        middle = 0.5 * (low + high)
        covered = _cover(_jumps(depot_distance, prefix, middle), n, num_robots)
        if (covered >= np.arange(n) + n).any():
            high = best_limit = middle
        else:
            low = middle
        if high - low <= 1e-12 * high:
            break
    jumps = _jumps(depot_distance, prefix, best_limit)
    covered = _cover(jumps, n, num_robots)
    start = int(np.flatnonzero(covered >= np.arange(n) + n)[0])
    assignment = np.zeros(len(tasks), dtype=np.int64)
    position, robot = start, 0
    longest = 0.0
    while position < start + n:
        end = min(int(jumps[position]), start + n)
        assignment[doubled[position:end]] = robot
        arc = depot_distance[position] + prefix[end - 1] - prefix[position]
        longest = max(longest, float(arc + depot_distance[end - 1]))
        position, robot = end, robot + 1
    return assignment, longest


def giant_tour(problem: Problem, tour_solver: TourSolver) -> np.ndarray:
    """One tour over the first depot and every task: the task indices in its order (LKH
    without its ascent on large maps: the split needs a good order, not the best one)."""
    if isinstance(tour_solver, LKHSolver):
        stops = tour_solver.large_tour_stops
        cheaper = GIANT_TOUR_ASCENT_STOPS if stops is None else min(stops, GIANT_TOUR_ASCENT_STOPS)
        tour_solver = replace(tour_solver, large_tour_stops=cheaper)
    order = tour_solver.order(problem.depots[0], problem.tasks)
    return np.asarray(order, dtype=np.int64)


def split_wanted(problem: Problem, seconds_left: float, reproducible: bool) -> bool:
    """The split start applies (the sweep's case) and fits in the time left; a reproducible
    run (fixed iterations) builds it whatever the clock says."""
    if not sweep_applies(problem):
        return False
    return reproducible or seconds_left >= SECONDS_PER_TASK * problem.num_tasks


def split_start(problem: Problem, tour_solver: TourSolver) -> Solution:
    """The giant tour's best split into the robots' tours, each routed by ``tour_solver``."""
    cycle = giant_tour(problem, tour_solver)
    assignment, _ = split_cycle(problem.depots[0], problem.tasks, cycle, problem.num_robots)
    return route_assignment(problem, assignment, tour_solver)
