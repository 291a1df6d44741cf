"""Routes of real fleets: start -> tasks -> end (or an open end), durations, arrival times."""

import numpy as np
import pytest

from service.core import Problem, Solution, TravelCosts
from service.core.constraints import Constraints
from service.core.errors import InvalidProblemError


def charger_problem(**rules):
    """Robot 0 starts at (0,0) and ends at a charger at (0,4); robot 1 has an open tour."""
    return Problem(
        [[0.0, 0.0], [0.0, 0.0]],
        [[3.0, 0.0], [3.0, 4.0], [6.0, 0.0]],
        ends=[[0.0, 4.0], [0.0, 0.0]],
        open_tour=np.array([False, True]),
        constraints=Constraints(2, 3, **rules),
    )


def test_lengths_run_from_the_start_to_the_end_or_stop_at_the_last_task():
    """(0,0)->(3,0)->(3,4)->charger (0,4) is 3+4+3 = 10; the open tour to (6,0) is 6."""
    problem = charger_problem()
    assert problem.free_ends
    solution = Solution(((0, 1), (2,)))
    assert solution.lengths(problem).tolist() == pytest.approx([10.0, 6.0])


def test_an_empty_route_still_pays_its_start_to_end_leg():
    """A robot with no task whose end differs from its start travels that leg; open: nothing."""
    problem = charger_problem()
    assert Solution(((), (0, 1, 2))).lengths(problem)[0] == pytest.approx(4.0)
    assert Solution(((0, 1, 2), ())).lengths(problem)[1] == 0.0


def test_durations_and_arrival_times_add_speed_and_service():
    """Speed 2 halves travel times; each task's service delays the next arrival."""
    problem = charger_problem(speed=[2.0, 1.0], service_time=[1.0, 0.5, 2.0])
    solution = Solution(((0, 1), (2,)))
    assert solution.durations(problem).tolist() == pytest.approx([10 / 2 + 1.5, 6 + 2.0])
    arrivals = solution.arrival_times(problem)
    assert arrivals[0].tolist() == pytest.approx([1.5, 1.5 + 1.0 + 2.0])
    assert arrivals[1].tolist() == pytest.approx([6.0])
    assert solution.makespan(problem) == pytest.approx(8.0)


def test_node_distances_are_directional_at_depot_nodes_only():
    """Leaving robot 0's node costs from its start, entering it costs to its charger."""
    problem = charger_problem()
    n = problem.num_tasks
    assert problem.node_distances(n, 1) == pytest.approx(5.0)  # start (0,0) -> (3,4)
    assert problem.node_distances(1, n) == pytest.approx(3.0)  # (3,4) -> charger (0,4)
    assert problem.node_distances(0, n + 1) == 0.0  # into an open end
    assert problem.node_distances(0, 1) == problem.node_distances(1, 0) == pytest.approx(4.0)


def test_matrix_arrivals_give_the_same_routes_as_coordinates():
    """A Euclidean matrix with arrival locations reproduces the coordinate lengths exactly."""
    coordinate = charger_problem()
    points = np.array([[3.0, 0.0], [3.0, 4.0], [6.0, 0.0], [0.0, 0.0], [0.0, 4.0]])
    matrix = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    costs = TravelCosts(matrix, np.array([0, 1, 2, 3, 3]), arrivals=np.array([0, 1, 2, 4, -1]))
    assert costs.free_ends
    problem = Problem(coordinate.depots, coordinate.tasks, costs)
    for routes in (((0, 1), (2,)), ((), (0, 1, 2)), ((2, 0, 1), ())):
        assert Solution(routes).lengths(problem) == pytest.approx(
            Solution(routes).lengths(coordinate)
        )


def test_transformed_copies_keep_ends_and_scale_the_rules():
    """Shift, scale, rotate: ends move with the map and lengths, limits, durations scale."""
    problem = charger_problem(max_distance=[12.0, 7.0], service_time=[1.0, 0.0, 0.0])
    moved = problem.transformed(shift=(5.0, -2.0), scale=2.0, angle=0.7)
    solution = Solution(((0, 1), (2,)))
    assert solution.lengths(moved) == pytest.approx(2.0 * solution.lengths(problem))
    assert solution.durations(moved) == pytest.approx(2.0 * solution.durations(problem))
    assert moved.constraints.max_distance.tolist() == [24.0, 14.0]


def test_ends_and_open_flags_are_validated():
    """One end per robot, open_tour booleans, constraints of the right size."""
    with pytest.raises(InvalidProblemError, match="one point per robot"):
        Problem([[0, 0], [1, 1]], [], ends=[[0, 0]])
    with pytest.raises(InvalidProblemError, match="booleans"):
        Problem([[0, 0]], [], open_tour=np.array([1]))
    with pytest.raises(InvalidProblemError, match="constraints are for"):
        Problem([[0, 0]], [[1, 1]], constraints=Constraints(1, 2))


def test_unassigned_tasks_are_allowed_only_when_asked():
    """validate: a missing task is an error unless allow_unassigned; a repeat always is."""
    problem = charger_problem()
    partial = Solution(((0,), (2,)))
    partial.validate(problem, allow_unassigned=True)
    assert partial.unassigned(3).tolist() == [1]
    with pytest.raises(ValueError, match="missing"):
        partial.validate(problem)
    with pytest.raises(ValueError, match="repeated"):
        Solution(((0, 0), ())).validate(problem, allow_unassigned=True)


def test_a_limit_below_the_robots_own_start_to_end_leg_is_refused():
    """Start (0,0), charger (0,4): a range of 3 or a time of 1.5 at speed 2 can never hold."""
    with pytest.raises(InvalidProblemError) as caught:
        charger_problem(max_distance=[3.0, np.inf])
    assert caught.value.field == "/max_distance/0"
    with pytest.raises(InvalidProblemError) as caught:
        charger_problem(speed=[2.0, 1.0], max_duration=[1.5, 1.0])
    assert caught.value.field == "/max_duration/0"
    assert charger_problem(max_distance=[4.0, 0.1]).constraints.max_distance[0] == 4.0


def test_arrival_times_with_empty_routes_first_and_last():
    """Empty routes around a busy one: no arrival times for them, the busy one's are exact."""
    problem = Problem(
        [[0.0, 0.0]] * 3,
        [[3.0, 0.0], [3.0, 4.0]],
        constraints=Constraints(3, 2, speed=[1.0, 2.0, 1.0], service_time=[1.0, 0.0]),
    )
    times = Solution(((), (0, 1), ())).arrival_times(problem)
    assert [t.tolist() for t in times] == [[], pytest.approx([1.5, 1.5 + 1.0 + 2.0]), []]
