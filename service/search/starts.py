"""Starts for the search that cost routing time: the balanced sweep.

The equal-count sweep gives every robot n/m tasks, so a sector far from the depot gets a tour
much longer than one next to it: on 500 and 1000 uniform tasks (10 robots) its longest tour
is 15-20 % above the mean. The balanced sweep keeps the angular order but moves the sector
boundaries: each round routes the sectors (LKH), charges every task its sector's length per
task, and cuts the order again into sectors of equal total charge (half the old charge, half
the new, against oscillation). Four to six rounds bring the longest tour within a few percent
of the mean; the best round is kept. It costs one routing per round, so it is built only where
the time allows (``search.parallel`` gives it to a helper as its own start).
"""

from __future__ import annotations

import time

import numpy as np

from ..core.problem import Problem
from ..core.solution import Solution
from ..heuristics.allocators import charged_sectors
from ..routing.protocol import TourSolver, route_assignment

#: Rounds of re-cutting at most.
BALANCE_ROUNDS = 6
#: Weight of the newest per-task charge (the rest is the previous charge).
BALANCE_STEP = 0.5


def sweep_applies(problem: Problem) -> bool:
    """One depot for every robot, closed tours, coordinates, no fleet rules: the sweep's case."""
    return (
        problem.costs is None
        and not problem.free_ends
        and problem.constraints.trivial
        and problem.num_tasks > problem.num_robots > 1
        and bool((problem.depots == problem.depots[0]).all())
    )


def balanced_sweep(
    problem: Problem, tour_solver: TourSolver, deadline: float, rounds: int = BALANCE_ROUNDS
) -> Solution | None:
    """The balanced sweep's best round, or None where the sweep does not apply or not even one
    round fits before ``deadline`` (a ``time.perf_counter`` value)."""
    found = balanced_charges(problem, tour_solver, deadline, rounds)
    return None if found is None else found[0]


def balanced_charges(
    problem: Problem, tour_solver: TourSolver, deadline: float, rounds: int = BALANCE_ROUNDS
) -> tuple[Solution, np.ndarray] | None:
    """The balanced sweep's best round and the per-task charge (mean 1) that cut its sectors
    (``charged_sectors``); None as for ``balanced_sweep``. The charges are what the policy's
    sector head learns to predict (training.teacher)."""
    if not sweep_applies(problem):
        return None
    n, m = problem.num_tasks, problem.num_robots
    charge = np.ones(n)
    best: tuple[Solution, np.ndarray] | None = None
    best_makespan = np.inf
    round_seconds = 0.0
    for _ in range(rounds):
        if time.perf_counter() + 1.5 * round_seconds > deadline:
            break
        began = time.perf_counter()
        assignment = charged_sectors(problem.depots[0], problem.tasks, m, charge)
        solution = route_assignment(problem, assignment, tour_solver)
        lengths = solution.lengths(problem)
        if lengths.max() < best_makespan:
            best, best_makespan = (solution, charge / charge.mean()), float(lengths.max())
        counts = np.bincount(assignment, minlength=m)
        per_task = lengths / np.maximum(counts, 1)
        new_charge = per_task[assignment] / max(float(per_task.mean()), 1e-12)
        # A task of a zero-length sector (all at the depot) keeps a small positive charge.
        new_charge = np.maximum(new_charge, 1e-6)
        charge = (1.0 - BALANCE_STEP) * charge + BALANCE_STEP * new_charge
        round_seconds = time.perf_counter() - began
    return best
