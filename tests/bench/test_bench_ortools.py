"""Tests of the OR-Tools peer: valid min-max solutions for every kind of fleet."""

import numpy as np
import pytest

from service.bench.ortools_mtsp import solve_ortools
from service.core import Problem, instance_set


@pytest.mark.parametrize("fleet", ["single", "multi", "mixed"])
def test_ortools_visits_every_task_once_from_own_depots(fleet):
    """Each vehicle starts and ends at its robot's depot and every task is served once."""
    problem = instance_set(15, 3, 1, seed=7, fleet=fleet)[0]
    outcome = solve_ortools(problem, time_limit_ms=200)
    assert outcome.solution is not None
    outcome.solution.validate(problem)
    assert len(outcome.solution.routes) == 3
    assert outcome.seconds < 5.0


def test_ortools_balances_tours_for_min_max():
    """The global span cost spreads the tasks: far from one robot doing all the work."""
    problem = instance_set(30, 3, 1, seed=11)[0]
    solution = solve_ortools(problem, time_limit_ms=500).solution
    lengths = solution.lengths(problem)
    assert (lengths > 0).sum() >= 2
    assert lengths.max() < 0.8 * lengths.sum()


def test_ortools_handles_no_tasks_and_fewer_tasks_than_robots():
    """n = 0 gives empty routes; n < m leaves some robots idle."""
    empty = Problem(np.zeros((2, 2)), np.zeros((0, 2)))
    assert solve_ortools(empty, 100).solution.routes == ((), ())
    few = Problem(np.repeat([[0.5, 0.5]], 4, axis=0), [[0.1, 0.1], [0.9, 0.9]])
    solution = solve_ortools(few, 200).solution
    solution.validate(few)
    assert sum(len(r) for r in solution.routes) == 2
