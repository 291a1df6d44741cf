"""Tests of the OR-Tools peer: valid min-max solutions for every kind of fleet."""

import numpy as np
import pytest

from service.bench.ortools_mtsp import solve_ortools
from service.core import Problem, instance_set

#: OR-Tools stops after this many solutions: the answers below are the same on a loaded machine.
SOLUTIONS = 50
#: The time limit of those runs: never reached; it only stops a search that hangs.
HANG_GUARD_MS = 120_000


def solve(problem):
    """OR-Tools limited by solutions, not by time (the verdicts must not depend on speed)."""
    return solve_ortools(problem, HANG_GUARD_MS, solution_limit=SOLUTIONS)


@pytest.mark.parametrize("fleet", ["single", "multi", "mixed"])
def test_ortools_visits_every_task_once_from_own_depots(fleet):
    """Each vehicle starts and ends at its robot's depot and every task is served once."""
    problem = instance_set(15, 3, 1, seed=7, fleet=fleet)[0]
    outcome = solve(problem)
    assert outcome.solution is not None
    outcome.solution.validate(problem)
    assert len(outcome.solution.routes) == 3
    assert outcome.seconds > 0  # measured, model building included


def test_ortools_balances_tours_for_min_max():
    """The global span cost spreads the tasks: far from one robot doing all the work."""
    problem = instance_set(30, 3, 1, seed=11)[0]
    solution = solve(problem).solution
    lengths = solution.lengths(problem)
    assert (lengths > 0).sum() >= 2
    assert lengths.max() < 0.8 * lengths.sum()


def test_ortools_handles_no_tasks_and_fewer_tasks_than_robots():
    """n = 0 gives empty routes; n < m leaves some robots idle."""
    empty = Problem(np.zeros((2, 2)), np.zeros((0, 2)))
    assert solve(empty).solution.routes == ((), ())
    few = Problem(np.repeat([[0.5, 0.5]], 4, axis=0), [[0.1, 0.1], [0.9, 0.9]])
    solution = solve(few).solution
    solution.validate(few)
    assert sum(len(r) for r in solution.routes) == 2


def test_a_solution_limit_gives_the_same_answer_every_time():
    """With a solution limit (and a time limit never reached) OR-Tools answers the same plan
    on every run; a larger limit searches further and is no worse on the min-max cost."""
    problem = instance_set(40, 4, 1, seed=5)[0]
    first, again = solve(problem), solve(problem)
    assert first.solution == again.solution
    longer = solve_ortools(problem, HANG_GUARD_MS, solution_limit=4 * SOLUTIONS)
    assert longer.solution.lengths(problem).max() <= first.solution.lengths(problem).max() + 1e-9
    with pytest.raises(ValueError, match="solution_limit"):
        solve_ortools(problem, 100, solution_limit=0)


def test_a_time_limited_run_answers_or_says_it_found_none():
    """By time alone (the benchmark's rows): a valid plan, or None where the machine was too
    slow for a first solution; either way it stops (the bound only catches a hang)."""
    problem = instance_set(30, 3, 1, seed=2)[0]
    outcome = solve_ortools(problem, time_limit_ms=100)
    if outcome.solution is not None:
        outcome.solution.validate(problem)
    assert outcome.seconds < 60
