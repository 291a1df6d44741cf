"""Repair: a proposal made feasible with as little change as possible; insertion construction."""

import numpy as np
import pytest

from service.core import Objective, Problem, Solution
from service.core.constraints import Constraints
from service.core.feasibility import violations
from service.search.repair import construct, repair


def test_a_task_on_a_robot_without_its_skill_moves_to_one_that_has_it():
    """The welding task proposed for robot 0 (no welder) ends on robot 1, nothing else moves."""
    rules = Constraints(
        2, 3, robot_skills=[[False], [True]], task_skills=[[False], [True], [False]]
    )
    problem = Problem(
        [[0.0, 0.0], [1.0, 0.0]], [[0.1, 0.0], [0.2, 0.0], [0.9, 0.0]], constraints=rules
    )
    repaired = repair(problem, Solution(((0, 1), (2,))), Objective(0.9))
    assert repaired.assignment(3).tolist() == [0, 1, 1]
    assert violations(problem, repaired) == []


def test_an_overlong_route_sheds_its_lowest_priority_task_first():
    """Over its range, the route gives up the priority-0 task, not the closer priority-9 one."""
    rules = Constraints(1, 3, max_distance=[5.5], priority=[9, 0, 9])
    problem = Problem([[0.0, 0.0]], [[1.0, 0.0], [2.0, 0.0], [0.0, 2.0]], constraints=rules)
    repaired = repair(problem, Solution(((0, 1, 2),)), Objective(0.9))
    assert sorted(repaired.routes[0]) == [0, 2]
    assert repaired.unassigned(3).tolist() == [1]
    assert repaired.lengths(problem)[0] == pytest.approx(3.0 + np.sqrt(5.0))


def test_shed_tasks_go_to_another_robot_with_room():
    """Robot 0 cannot keep both far tasks within its range; robot 1 (long range) takes one."""
    rules = Constraints(2, 2, max_distance=[5.0, 100.0])
    problem = Problem([[0.0, 0.0], [0.0, 0.0]], [[2.0, 0.0], [0.0, 2.0]], constraints=rules)
    repaired = repair(problem, Solution(((0, 1), ())), Objective(0.9))
    assert repaired.unassigned(2).tolist() == []
    assert sorted(len(r) for r in repaired.routes) == [1, 1]
    assert violations(problem, repaired) == []


def test_construction_is_feasible_and_serves_what_fits():
    """Cheapest insertion from empty routes: no rule broken, only out-of-range tasks left out."""
    rng = np.random.default_rng(2)
    n, m = 60, 4
    tasks = rng.random((n, 2))
    tasks[:3] = [[9.0, 9.0], [8.0, 9.0], [9.0, 8.0]]  # out of every robot's range
    rules = Constraints(
        m,
        n,
        max_distance=np.full(m, 3.0),
        speed=[0.5, 1.0, 1.5, 2.0],
        service_time=rng.uniform(0, 0.05, n),
    )
    problem = Problem(np.repeat([[0.5, 0.5]], m, axis=0), tasks, constraints=rules)
    solution = construct(problem, Objective(0.9))
    assert violations(problem, solution) == []
    assert solution.unassigned(n).tolist() == [0, 1, 2]
    durations = solution.durations(problem)
    # durations, not lengths, are balanced: the fastest robot travels farthest
    lengths = solution.lengths(problem)
    assert lengths[3] > lengths[0]
    assert durations.max() < 1.6 * durations.min() + 1e-9


@pytest.mark.parametrize("seed", range(4))
def test_repair_of_random_proposals_never_breaks_a_rule(seed):
    """Random allocations on random fleets: the repaired plan is valid, every task once at most."""
    rng = np.random.default_rng(seed)
    n, m = 40, 4
    rules = Constraints(
        m,
        n,
        speed=rng.uniform(0.5, 2, m),
        max_distance=rng.uniform(1.0, 3.0, m),
        max_duration=rng.uniform(1.5, 4.0, m),
        service_time=rng.uniform(0, 0.1, n),
        robot_skills=rng.random((m, 2)) < 0.5,
        task_skills=rng.random((n, 2)) < 0.2,
        priority=rng.integers(0, 3, n),
    )
    problem = Problem(
        rng.random((m, 2)), rng.random((n, 2)), ends=rng.random((m, 2)), constraints=rules
    )
    proposal = Solution.from_assignment_order(rng.integers(0, m, n), m)
    repaired = repair(problem, proposal, Objective(0.9))
    repaired.validate(problem, allow_unassigned=True)
    assert violations(problem, repaired) == []
