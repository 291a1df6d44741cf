"""The route-first split start: the best cut of a giant tour, and the refiner's use of it."""

import itertools
import time

import numpy as np
import pytest

from service.core import Objective, Problem, instance_set
from service.routing import LKHSolver
from service.search import LocalSearchRefiner, SearchParams
from service.search.split import split_cycle, split_start, split_wanted

LKH = LKHSolver()


def _arc_length(depot, tasks, arc):
    path = np.vstack([depot, tasks[list(arc)], depot])
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def brute_force_split(depot, tasks, cycle, m):
    """Every rotation and every cut into at most m arcs of consecutive tasks."""
    n = len(cycle)
    best = np.inf
    for rotation in range(n):
        order = list(cycle[rotation:]) + list(cycle[:rotation])
        for arcs in range(1, min(m, n) + 1):
            for cuts in itertools.combinations(range(1, n), arcs - 1):
                bounds = [0, *cuts, n]
                longest = max(
                    _arc_length(depot, tasks, order[a:b]) for a, b in itertools.pairwise(bounds)
                )
                best = min(best, longest)
    return best


@pytest.mark.parametrize(
    ("seed", "n", "m"), [(0, 5, 2), (1, 7, 3), (2, 8, 2), (3, 6, 4), (4, 3, 5)]
)
def test_the_split_is_the_best_cut_over_every_rotation(seed, n, m):
    """The bisection finds the brute-force optimum, and its allocation realises it."""
    rng = np.random.default_rng(seed)
    tasks, depot = rng.random((n, 2)), rng.random(2)
    cycle = rng.permutation(n)
    assignment, longest = split_cycle(depot, tasks, cycle, m)
    assert longest == pytest.approx(brute_force_split(depot, tasks, cycle, m), rel=1e-9)
    assert assignment.max() < m and len(assignment) == n
    # every robot's tasks form one arc of the cycle, whose tour is at most the split's value
    for robot in np.unique(assignment):
        positions = np.sort(np.flatnonzero(assignment[cycle] == robot))
        gaps = np.flatnonzero(np.diff(np.append(positions, positions[0] + n)) != 1)
        assert len(gaps) <= 1  # one arc (the seam of the cycle may fall inside it)
        first = (gaps[0] + 1) % len(positions) if len(gaps) else 0
        arc = [cycle[p] for p in np.roll(positions, -first)]
        assert _arc_length(depot, tasks, arc) <= longest * (1 + 1e-9)


def test_split_start_serves_every_task_once_and_is_routed():
    """The start is a valid solution of the problem, every route LKH-ordered."""
    problem = instance_set(120, 6, 1, seed=9)[0]
    solution = split_start(problem, LKH)
    solution.validate(problem)
    assert sum(1 for route in solution.routes if route) <= 6


def test_the_split_start_applies_where_the_sweep_does():
    """One depot and closed tours; a reproducible run builds it whatever the time left."""
    single = instance_set(50, 5, 1, seed=3)[0]
    assert split_wanted(single, 10.0, reproducible=False)
    assert not split_wanted(single, 0.0, reproducible=False)
    assert split_wanted(single, 0.0, reproducible=True)
    multi = Problem(
        np.random.default_rng(1).random((3, 2)), np.random.default_rng(2).random((9, 2))
    )
    assert not split_wanted(multi, 10.0, reproducible=True)


def test_refiner_with_the_split_start_is_reproducible():
    """With a fixed iteration count the same seed gives the same answer, split start on."""
    problem = instance_set(80, 4, 1, seed=5)[0]
    start = split_start(problem, LKH)  # any routed start
    refiner = LocalSearchRefiner(tour_solver=LKH, params=SearchParams(split_start=True))

    def run():
        deadline = time.perf_counter() + 300.0  # never reached: 20 iterations end it
        return refiner.refine(problem, [start], Objective(0.9), deadline, 7, 20).solution

    first, second = run(), run()
    assert first == second
    first.validate(problem)
