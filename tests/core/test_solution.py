"""Solution: the paper's constraints (eq. 3-8) and per-robot tour lengths."""

import numpy as np
import pytest

from service.core import InvalidSolutionError, Objective, Problem, Solution, tour_length


@pytest.fixture
def problem():
    # Robot 0 at the origin, robot 1 at (10, 0); a 3-4-5 triangle of tasks near the origin.
    return Problem([[0, 0], [10, 0]], [[3, 0], [3, 4], [10, 1]])


def test_valid_solution_passes(problem):
    """Every task exactly once, one route per robot: validate() accepts it."""
    Solution.from_lists([[0, 1], [2]]).validate(problem)
    Solution.from_lists([[2, 1, 0], []]).validate(problem)  # an idle robot is fine


def test_missing_task_is_rejected(problem):
    """A task nobody visits violates eq. 3 and is named in the error."""
    with pytest.raises(InvalidSolutionError, match=r"missing \[1\]"):
        Solution.from_lists([[0], [2]]).validate(problem)


def test_duplicate_task_is_rejected(problem):
    """A task visited twice (by one robot or by two) violates eq. 4."""
    with pytest.raises(InvalidSolutionError, match=r"repeated \[0\]"):
        Solution.from_lists([[0, 1, 0], [2]]).validate(problem)
    with pytest.raises(InvalidSolutionError, match=r"repeated \[2\]"):
        Solution.from_lists([[0, 1, 2], [2]]).validate(problem)


@pytest.mark.parametrize("unknown", [3, -1, 1.5, "0"])
def test_unknown_task_is_rejected(problem, unknown):
    """An index outside 0..n-1 (or not an integer) is an unknown task."""
    solution = Solution(((0, 1), (2, unknown)))
    with pytest.raises(InvalidSolutionError, match="unknown task"):
        solution.validate(problem)


@pytest.mark.parametrize("routes", [[[0, 1, 2]], [[0], [1], [2]]])
def test_wrong_route_count_is_rejected(problem, routes):
    """There must be exactly one route per robot."""
    with pytest.raises(InvalidSolutionError, match="routes for 2 robots"):
        Solution.from_lists(routes).validate(problem)


def test_lengths_are_closed_tours_from_each_robots_own_depot(problem):
    """Robot 0: 0->(3,0)->(3,4)->0 = 3+4+5; robot 1: (10,0)->(10,1)->(10,0) = 2."""
    solution = Solution.from_lists([[0, 1], [2]])
    np.testing.assert_allclose(solution.lengths(problem), [12.0, 2.0], rtol=1e-15)
    # The same tasks in the other direction: the same closed tour.
    np.testing.assert_allclose(Solution.from_lists([[1, 0], [2]]).lengths(problem), [12.0, 2.0])
    # Swapping robots changes the depots, and with them the lengths.
    swapped = Solution.from_lists([[2], [0, 1]]).lengths(problem)
    np.testing.assert_allclose(swapped, [2 * np.hypot(10, 1), 7 + 4 + np.hypot(7, 4)])


def test_objectives_of_a_solution(problem):
    """makespan (eq. 1), mean (eq. 2) and eq. 10 with lengths (12, 2)."""
    solution = Solution.from_lists([[0, 1], [2]])
    assert solution.makespan(problem) == pytest.approx(12.0)
    assert solution.mean_length(problem) == pytest.approx(7.0)
    assert solution.objective(problem) == pytest.approx(0.9 * 12 + 0.1 * 7)
    assert solution.objective(problem, Objective(0.5)) == pytest.approx(9.5)


def test_idle_robot_has_length_zero(problem):
    """A robot with no task stays home: length 0."""
    lengths = Solution.from_lists([[0, 1, 2], []]).lengths(problem)
    assert lengths[1] == 0.0
    assert tour_length(np.array([1.0, 1.0]), np.zeros((0, 2))) == 0.0


def test_assignment_round_trip(problem):
    """assignment() inverts from_assignment_order(), which lists tasks in index order."""
    solution = Solution.from_assignment_order(np.array([1, 0, 1]), 2)
    assert solution.routes == ((1,), (0, 2))
    assert solution.assignment(3).tolist() == [1, 0, 1]
    assert Solution.from_lists([[0], []]).assignment(3).tolist() == [0, -1, -1]
