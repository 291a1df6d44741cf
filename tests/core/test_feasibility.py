"""Feasibility: what a plan breaks, which robot could serve a task alone, why a task is out."""

import numpy as np

from service.core import Problem, Solution
from service.core.constraints import Constraints
from service.core.feasibility import (
    UnassignedCode,
    solo_feasible,
    unassigned_reasons,
    violations,
)


def line_problem(**rules):
    """Two robots at the origin, tasks on the x axis at 1, 2 and 10."""
    return Problem(
        [[0.0, 0.0], [0.0, 0.0]],
        [[1.0, 0.0], [2.0, 0.0], [10.0, 0.0]],
        constraints=Constraints(2, 3, **rules),
    )


def test_solo_feasible_uses_the_round_trip_speed_and_service():
    """Robot 0 (range 5) reaches tasks at 1 and 2, not 10; robot 1's time limit rules out 2."""
    problem = line_problem(
        max_distance=[5.0, 30.0],
        max_duration=[np.inf, 2.5],
        speed=[1.0, 2.0],
        service_time=[0.5, 0.5, 0.0],
    )
    # robot 1: tasks at 1, 2, 10 take 2/2+0.5 = 1.5, 4/2+0.5 = 2.5, 20/2 = 10
    assert solo_feasible(problem).tolist() == [[True, True], [True, True], [False, False]]


def test_violations_name_each_broken_rule():
    """A route over its range, one over its time and a task without its skill are reported."""
    problem = line_problem(
        max_distance=[3.5, np.inf],
        max_duration=[np.inf, 5.0],
        robot_skills=[[True], [False]],
        task_skills=[[False], [True], [False]],
    )
    broken = violations(problem, Solution(((1,), (0, 2))))
    assert broken == [
        "robot 0 travels 4 > max_distance 3.5",
        "robot 1 needs 20 > max_duration 5",
    ]
    assert violations(problem, Solution(((0,), ()))) == []
    assert any(
        "lacks skills for tasks [1]" in line for line in violations(problem, Solution(((0,), (1,))))
    )


def test_each_reason_code_is_the_one_that_applies():
    """No skilled robot, out of every robot's range, or only no room left: three codes."""
    problem = line_problem(
        max_distance=[5.0, 5.0],
        robot_skills=[[True, False], [True, False]],
        task_skills=[[False, True], [False, False], [False, False]],
    )
    reasons = {r.task: r for r in unassigned_reasons(problem, np.array([0, 1, 2]))}
    assert reasons[0].code is UnassignedCode.NO_SKILLED_ROBOT
    assert reasons[1].code is UnassignedCode.CAPACITY_EXHAUSTED
    assert reasons[2].code is UnassignedCode.UNREACHABLE
    assert "distance 20" in reasons[2].detail and "limits are 5" in reasons[2].detail
