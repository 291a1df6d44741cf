"""Tests of OR-Tools with a real fleet's rules: the validator passes its plans on every
constrained kind; open tours, chargers, speeds, range limits and skills are honoured."""

import numpy as np
import pytest

from service.bench.constrained_sets import CONSTRAINED_KINDS, constrained_instance
from service.bench.validator import check
from service.core import Problem, instance_set
from service.core.constraints import Constraints

ortools_mtsp = pytest.importorskip("service.bench.ortools_mtsp")

LINE = [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]

#: OR-Tools stops after this many solutions: the plans below are the same on a loaded machine.
SOLUTIONS = 50
#: The time limit: never reached; it only stops a search that hangs.
HANG_GUARD_MS = 120_000


def solve(problem):
    """OR-Tools limited by solutions, not by time (the verdicts must not depend on speed)."""
    return ortools_mtsp.solve_ortools(problem, HANG_GUARD_MS, solution_limit=SOLUTIONS)


@pytest.mark.parametrize("kind", CONSTRAINED_KINDS)
def test_plans_on_every_constrained_kind_pass_the_validator(kind):
    """A 30-task, 3-robot instance of each kind, 50 solutions: the plan breaks no rule and
    serves every task (each kind has a plan that does)."""
    problem = constrained_instance(kind, np.random.default_rng(5), 30, 3).problem
    outcome = solve(problem)
    verdict = check(problem, outcome.solution, require_all=True)
    assert verdict.passed, verdict.violations
    assert outcome.seconds > 0  # measured, model building included


def test_an_open_tour_ends_at_its_last_task():
    """Depot at 0, tasks at 1, 2, 3 on a line, open tour: 0 -> 1 -> 2 -> 3, length 3 (the
    closed tour would be 6)."""
    problem = Problem([[0.0, 0.0]], LINE, open_tour=np.array([True]))
    solution = solve(problem).solution
    assert solution.routes == ((0, 1, 2),)
    assert check(problem, solution).measured.lengths == pytest.approx((3.0,))


def test_a_route_ends_at_its_robots_charger():
    """Start at 0, charger at 4: the path 0 -> 1 -> 2 -> 3 -> 4 of length 4; the other robot
    stays at its start and end, (0, 1)."""
    problem = Problem([[0.0, 0.0], [0.0, 1.0]], LINE, ends=[[4.0, 0.0], [0.0, 1.0]])
    solution = solve(problem).solution
    assert solution.routes == ((0, 1, 2), ())
    assert check(problem, solution).measured.lengths == pytest.approx((4.0, 0.0))


def test_speeds_and_service_times_are_minimised_as_durations():
    """Two robots at the origin, tasks at (1, 0) and (-1, 0) with service 0.25; robot 0 four
    times as fast: it serves both in 4 / 4 + 2 x 0.25 = 1.5, where any split leaves the slow
    robot 2 + 0.25."""
    rules = Constraints(2, 2, speed=[4.0, 1.0], service_time=[0.25, 0.25])
    problem = Problem([[0.0, 0.0]] * 2, [[1.0, 0.0], [-1.0, 0.0]], constraints=rules)
    solution = solve(problem).solution
    verdict = check(problem, solution, require_all=True)
    assert verdict.passed
    assert sorted(solution.routes[0]) == [0, 1] and solution.routes[1] == ()
    assert verdict.measured.durations == pytest.approx((1.5, 0.0))


def test_a_duration_limit_moves_a_task_to_the_slow_robot():
    """The same two tasks with max_duration 1.2 on the fast robot: serving both (1.5) is over
    it, so each robot takes one: 2 / 4 + 0.25 = 0.75 and 2 + 0.25 = 2.25."""
    rules = Constraints(
        2, 2, speed=[4.0, 1.0], service_time=[0.25, 0.25], max_duration=[1.2, np.inf]
    )
    problem = Problem([[0.0, 0.0]] * 2, [[1.0, 0.0], [-1.0, 0.0]], constraints=rules)
    solution = solve(problem).solution
    verdict = check(problem, solution, require_all=True)
    assert verdict.passed, verdict.violations
    assert verdict.measured.durations == pytest.approx((0.75, 2.25))


def test_range_limits_are_kept_exactly():
    """Tasks at 1, 2, 3 on a line; robot 0 may travel 4.5, robot 1 6.5: task 2 (at 3, a
    round trip of 6) can only ride with robot 1, and each route stays within its limit in
    real numbers despite OR-Tools' integer scaling."""
    rules = Constraints(2, 3, max_distance=[4.5, 6.5])
    problem = Problem([[0.0, 0.0]] * 2, LINE, constraints=rules)
    solution = solve(problem).solution
    verdict = check(problem, solution, require_all=True)
    assert verdict.passed, verdict.violations
    assert 2 in solution.routes[1]
    lengths = verdict.measured.lengths
    assert lengths[0] <= 4.5 and lengths[1] <= 6.5


def test_a_limit_that_forces_tasks_out_leaves_the_low_priority_one():
    """One robot with max_distance 4.2 can reach (2, 0) or (0, 2) and come back, not both; it
    keeps the task of priority 5 and leaves the other unassigned."""
    rules = Constraints(1, 2, max_distance=[4.2], priority=[0, 5])
    problem = Problem([[0.0, 0.0]], [[2.0, 0.0], [0.0, 2.0]], constraints=rules)
    solution = solve(problem).solution
    verdict = check(problem, solution)
    assert verdict.passed and solution.routes == ((1,),)
    assert verdict.measured.unassigned == (0,)


def test_skills_send_tasks_to_skilled_robots_and_drop_what_nobody_can_do():
    """Task 0 needs skill 0 (robot 1 only), task 1 skill 1 (nobody): task 0 rides with robot 1
    although robot 0 sits on it, task 1 is left out."""
    rules = Constraints(
        2,
        3,
        robot_skills=[[False, False], [True, False]],
        task_skills=[[True, False], [False, True], [False, False]],
    )
    tasks = [[1.0, 0.1], [0.5, 0.5], [1.0, 0.2]]
    problem = Problem([[1.0, 0.0], [0.0, 5.0]], tasks, constraints=rules)
    solution = solve(problem).solution
    verdict = check(problem, solution)
    assert verdict.passed, verdict.violations
    assert 0 in solution.routes[1] and 2 in solution.routes[0] + solution.routes[1]
    assert solution.routes[0] in ((), (2,))
    assert verdict.measured.unassigned == (1,)


def test_the_paper_problem_keeps_the_unconstrained_model(monkeypatch):
    """A problem without rules never reaches the constrained model (its results stay as they
    were); any rule, or another end, does."""
    reached = []
    real = ortools_mtsp._solve_constrained

    def spy(problem, *limits):
        reached.append(problem)
        return real(problem, *limits)

    monkeypatch.setattr(ortools_mtsp, "_solve_constrained", spy)
    plain = instance_set(10, 2, 1, seed=3)[0]
    solve(plain)
    assert reached == []
    open_tour = Problem(plain.depots, plain.tasks, open_tour=np.array([True, False]))
    solve(open_tour)
    assert reached == [open_tour]
