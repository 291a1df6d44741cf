"""Constraints: validated per robot and per task, with the paper's problem as the default."""

import numpy as np
import pytest

from service.core.constraints import Constraints
from service.core.errors import InvalidProblemError


def test_defaults_are_the_papers_problem():
    """No argument: unit speeds, no limit, no service, no skill, equal priorities (trivial)."""
    rules = Constraints(3, 4)
    assert rules.speed.tolist() == [1.0, 1.0, 1.0]
    assert np.isinf(rules.max_distance).all() and np.isinf(rules.max_duration).all()
    assert rules.service_time.tolist() == [0.0] * 4
    assert rules.allowed.all() and rules.allowed.shape == (4, 3)
    assert rules.trivial and not rules.constrained and not rules.has_priorities


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"speed": [1.0, 0.0]}, "/speed/1"),
        ({"speed": [1.0, float("inf")]}, "/speed/1"),
        ({"max_distance": [-1.0, 1.0]}, "/max_distance/0"),
        ({"max_duration": [1.0, float("nan")]}, "/max_duration/1"),
        ({"service_time": [0.0, -0.5, 0.0]}, "/service_time/1"),
        ({"priority": [0, 101, 3]}, "/priority/1"),
        ({"priority": [0.5, 1.0, 3.0]}, "/priority"),
        ({"speed": [1.0]}, "/speed"),
    ],
)
def test_each_bad_value_is_refused_with_its_field(kwargs, field):
    """A speed of 0, a negative limit or service time, priority 101: refused, field named."""
    with pytest.raises(InvalidProblemError) as caught:
        Constraints(2, 3, **kwargs)
    assert caught.value.field == field


def test_allowed_needs_every_skill_of_the_task():
    """A robot may take a task only if it has all of the task's skills."""
    robots = [[True, False], [True, True], [False, False]]
    tasks = [[False, False], [True, False], [True, True], [False, True]]
    rules = Constraints(3, 4, robot_skills=robots, task_skills=tasks)
    assert rules.allowed.tolist() == [
        [True, True, True],
        [True, True, False],
        [False, True, False],
        [False, True, False],
    ]
    assert rules.has_skills and rules.constrained and not rules.trivial


def test_skills_columns_must_agree():
    """Task skills over 2 columns against robot skills over 3 is an error, not a guess."""
    with pytest.raises(InvalidProblemError, match="skill columns"):
        Constraints(1, 1, robot_skills=[[True, False, True]], task_skills=[[True, False]])


def test_scaling_the_map_scales_limits_and_service_times():
    """A map scaled by 3 is the same problem: distance and time limits and services scale."""
    rules = Constraints(2, 1, speed=[2.0, 1.0], max_distance=[1.0, np.inf], service_time=[0.5])
    scaled = rules.scaled(3.0)
    assert scaled.speed.tolist() == [2.0, 1.0]
    assert scaled.max_distance.tolist() == [3.0, np.inf]
    assert scaled.service_time.tolist() == [1.5]
