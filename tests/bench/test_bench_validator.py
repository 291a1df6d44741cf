"""Tests of the independent validator: numbers checked by hand, and each kind of broken plan."""

import numpy as np
import pytest

from service.bench.instances import catalogue, with_count
from service.bench.validator import check, measure
from service.core import Problem, Solution
from service.core.constraints import Constraints


def _three_tasks() -> Problem:
    """Two robots at (0, 0); tasks (3, 0), (3, 4), (0, 4). Robot 0: speed 2, closed tour,
    max_distance 12, no skill; robot 1: speed 1, open tour, max_distance 10, skill 0, which
    task 2 needs. Service times 1, 0.5, 0.25."""
    rules = Constraints(
        2,
        3,
        speed=[2.0, 1.0],
        max_distance=[12.0, 10.0],
        service_time=[1.0, 0.5, 0.25],
        robot_skills=[[False], [True]],
        task_skills=[[False], [False], [True]],
    )
    return Problem(
        [[0.0, 0.0], [0.0, 0.0]],
        [[3.0, 0.0], [3.0, 4.0], [0.0, 4.0]],
        open_tour=np.array([False, True]),
        constraints=rules,
    )


GOOD = Solution.from_lists([[0, 1], [2]])


def test_a_correct_plan_passes_with_the_numbers_worked_out_by_hand():
    """Robot 0: legs 3 + 4 + 5 = 12, duration 12 / 2 + 1 + 0.5 = 7.5, tasks reached at 1.5 and
    1.5 + 1 + 4 / 2 = 4.5; robot 1 (open): leg 4, no way back, duration 4 + 0.25 = 4.25."""
    problem = _three_tasks()
    verdict = check(
        problem,
        GOOD,
        lengths=[12.0, 4.0],
        durations=[7.5, 4.25],
        arrival_times=[[1.5, 4.5], [4.0]],
    )
    assert verdict.passed and verdict.violations == ()
    measured = verdict.measured
    assert measured.lengths == pytest.approx((12.0, 4.0), abs=1e-12)
    assert measured.durations == pytest.approx((7.5, 4.25), abs=1e-12)
    assert measured.arrivals[0] == pytest.approx((1.5, 4.5), abs=1e-12)
    assert measured.arrivals[1] == pytest.approx((4.0,), abs=1e-12)
    assert measured.makespan == pytest.approx(7.5)
    assert measured.unassigned == ()
    # robot 0 is exactly at its limit of 12: that is within it


def test_a_route_over_its_range_is_caught():
    """Robot 1 on 2 -> 1 -> 0 travels 4 + 3 + 4 = 11 > its max_distance 10."""
    verdict = check(_three_tasks(), Solution.from_lists([[], [2, 1, 0]]))
    assert len(verdict.violations) == 1
    assert "robot 1 travels 11 > max_distance 10" in verdict.violations[0]
    assert verdict.measured.lengths == pytest.approx((0.0, 11.0))


def test_a_duration_limit_is_caught():
    """With max_duration 7 robot 0's 7.5 is over; 7.5 itself would pass."""
    problem = _three_tasks()
    rules = problem.constraints
    limited = problem.with_constraints(
        Constraints(
            2,
            3,
            speed=rules.speed,
            max_distance=rules.max_distance,
            max_duration=[7.0, np.inf],
            service_time=rules.service_time,
            robot_skills=rules.robot_skills,
            task_skills=rules.task_skills,
        )
    )
    verdict = check(limited, GOOD)
    assert verdict.violations == ("robot 0 needs 7.5 > max_duration 7",)


def test_a_task_on_a_robot_without_its_skill_is_caught():
    """Task 2 needs skill 0, which robot 0 lacks (distances are within limits: 8 and 7)."""
    verdict = check(_three_tasks(), Solution.from_lists([[2], [0, 1]]))
    assert verdict.violations == ("robot 0 lacks skills for tasks [2]",)
    assert verdict.measured.lengths == pytest.approx((8.0, 7.0))


def test_a_task_visited_twice_is_caught():
    """Task 0 on both robots (robot 1: 4 + 5 = 9, within its range)."""
    verdict = check(_three_tasks(), Solution.from_lists([[0, 1], [2, 0]]))
    assert verdict.violations == ("task 0 is visited 2 times (robots [0, 1])",)


def test_a_wrong_arrival_time_and_a_wrong_duration_are_caught():
    """A claim that forgets task 0's service (4.0 instead of 4.5, 6.5 instead of 7.5)."""
    verdict = check(_three_tasks(), GOOD, durations=[6.5, 4.25], arrival_times=[[1.5, 4.0], [4.0]])
    assert verdict.violations == (
        "robot 0: claimed duration 6.5, recomputed 7.5",
        "robot 0: claimed arrival 4 at stop 1, recomputed 4.5 (1 stops wrong)",
    )


def test_malformed_routes_are_reported_without_measuring():
    """An unknown task index or a missing route leaves nothing to measure."""
    problem = _three_tasks()
    unknown = check(problem, Solution.from_lists([[0, 7], [2]]))
    assert unknown.measured is None
    assert unknown.violations == ("robot 0 visits unknown task 7",)
    short = check(problem, Solution.from_lists([[0, 1, 2]]))
    assert short.violations == ("1 routes for 2 robots",) and short.measured is None


def test_a_dropped_task_is_caught_where_nothing_can_force_it_out():
    """Without limits and skills every task must be served; with them, leaving one out is
    allowed (it is counted as unassigned)."""
    plain = Problem([[0.0, 0.0]], [[1.0, 0.0], [2.0, 0.0]])
    dropped = Solution.from_lists([[0]])
    assert check(plain, dropped).violations == ("1 tasks are not visited: [1]",)
    verdict = check(_three_tasks(), Solution.from_lists([[0, 1], []]))
    assert verdict.passed and verdict.measured.unassigned == (2,)


@pytest.mark.parametrize("name", ["open-100x5", "start-end-100x5", "warehouse-oneway-100x5"])
def test_recomputed_lengths_agree_with_the_core(name):
    """On open tours, chargers and an asymmetric matrix the plain-Python lengths, durations and
    arrival times equal the core's to 1e-12."""
    problem = with_count(catalogue()[name], 1).problems()[0]
    m = problem.num_robots
    solution = Solution.from_lists([list(range(k, problem.num_tasks, m)) for k in range(m)])
    measured = measure(problem, solution)
    np.testing.assert_allclose(measured.lengths, solution.lengths(problem), rtol=1e-12)
    np.testing.assert_allclose(measured.durations, solution.durations(problem), rtol=1e-12)
    for mine, core in zip(measured.arrivals, solution.arrival_times(problem), strict=True):
        np.testing.assert_allclose(mine, core, rtol=1e-12)
    if name == "open-100x5":  # no way back: shorter than the closed tours
        closed = Problem(problem.depots, problem.tasks)
        assert (np.array(measured.lengths) < solution.lengths(closed)).all()
