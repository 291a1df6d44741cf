"""Problem: validated once at construction, immutable, one type for every fleet."""

import math

import numpy as np
import pytest

from service.core import InvalidProblemError, Problem
from service.core.problem import MAX_ABS_COORDINATE


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_task_is_rejected_with_its_index(bad):
    """A NaN or infinite task coordinate is an error that names the task."""
    with pytest.raises(InvalidProblemError, match=r"tasks\[2\] is not finite") as caught:
        Problem([[0, 0]], [[0, 0], [1, 1], [bad, 0.5]])
    assert caught.value.field == "/tasks/2"
    assert caught.value.code == "invalid_problem"


def test_non_finite_depot_is_rejected_with_its_index():
    """A non-finite depot is an error that names the robot."""
    with pytest.raises(InvalidProblemError) as caught:
        Problem([[0, 0], [0, math.nan]], [[1, 1]])
    assert caught.value.field == "/depots/1"


@pytest.mark.parametrize(
    "tasks",
    [
        [[0, 0, 0]],  # three coordinates
        [0.0, 1.0],  # a flat pair, not a list of pairs
        [[[0, 0]]],  # one level too deep
        [[0, 0], [1]],  # ragged
        [["a", "b"]],  # not numeric
    ],
)
def test_wrong_task_shapes_are_rejected(tasks):
    """Anything but an (n, 2) array of numbers is an InvalidProblemError on /tasks."""
    with pytest.raises(InvalidProblemError) as caught:
        Problem([[0, 0]], tasks)
    assert caught.value.field == "/tasks"


def test_zero_robots_is_rejected():
    """m = 0 is not a problem: there is nobody to do the tasks."""
    with pytest.raises(InvalidProblemError, match="at least one robot"):
        Problem(np.zeros((0, 2)), [[1, 1]])
    with pytest.raises(InvalidProblemError):
        Problem([], [[1, 1]])


def test_coordinate_beyond_the_overflow_bound_is_rejected():
    """Coordinates beyond MAX_ABS_COORDINATE would overflow squared distances."""
    with pytest.raises(InvalidProblemError, match="exceeds") as caught:
        Problem([[0, 0]], [[0, 0], [2 * MAX_ABS_COORDINATE, 0]])
    assert caught.value.field == "/tasks/1"


@pytest.mark.parametrize(
    ("depots", "tasks", "m", "n"),
    [
        ([[0.5, 0.5]], [], 1, 0),  # no task at all
        ([[0, 0]] * 4, [[1, 1], [2, 2]], 4, 2),  # fewer tasks than robots
        ([[0, 0]], [[1, 1], [2, 2], [3, 3]], 1, 3),  # one robot
        ([[0, 0]] * 2, [[1, 1], [1, 1], [1, 1]], 2, 3),  # duplicate tasks
        ([[3, 3]] * 2, [[3, 3]] * 5, 2, 5),  # everything at one point
    ],
)
def test_unusual_but_valid_problems(depots, tasks, m, n):
    """n = 0, n < m, m = 1, duplicates and all-coincident points are valid problems."""
    problem = Problem(depots, tasks)
    assert (problem.num_robots, problem.num_tasks) == (m, n)
    assert problem.tasks.shape == (n, 2)
    assert problem.points.shape == (n + m, 2)


def test_problem_is_immutable_and_owns_its_data():
    """Changing the input afterwards does not change the problem, and its arrays are read-only."""
    depots = np.array([[0.0, 0.0]])
    tasks = np.array([[1.0, 2.0]])
    problem = Problem(depots, tasks)
    tasks[0, 0] = 99.0
    assert problem.tasks[0, 0] == 1.0
    with pytest.raises(ValueError):
        problem.tasks[0, 0] = 5.0
    with pytest.raises(AttributeError):
        problem.tasks = np.zeros((1, 2))


def test_points_are_tasks_then_depots():
    """``points`` follows the paper's node order: tasks 0..n-1, then one node per robot."""
    problem = Problem([[9, 9], [8, 8]], [[1, 1], [2, 2], [3, 3]])
    assert problem.points.tolist() == [[1, 1], [2, 2], [3, 3], [9, 9], [8, 8]]


def test_transformed_rotates_scales_then_shifts():
    """transformed(angle=pi/2, scale=2, shift=(1, 0)) maps (1, 0) to (1, 2)."""
    problem = Problem([[0, 0]], [[1, 0]]).transformed(shift=(1, 0), scale=2.0, angle=math.pi / 2)
    np.testing.assert_allclose(problem.tasks, [[1.0, 2.0]], atol=1e-12)
    np.testing.assert_allclose(problem.depots, [[1.0, 0.0]], atol=1e-12)
