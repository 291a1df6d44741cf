"""Schema <-> core mapping: limits, duplicate ids, pointers, and ids echoed in route order."""

from __future__ import annotations

import numpy as np
import pytest

from service.api.errors import ApiError
from service.api.mapping import (
    Limits,
    check_limits,
    to_problem,
    to_response,
    to_solve_options,
    unassigned_tasks,
)
from service.api.schemas import AllocateRequest, ModelInfo
from service.core.feasibility import Unassigned, UnassignedCode
from service.core.solution import Solution
from service.solver import SolveResult

LIMITS = Limits(max_tasks=3, max_robots=2, max_time_limit_ms=100, max_samples=4)


def request(num_tasks=2, num_robots=1, **options):
    return AllocateRequest.model_validate(
        {
            "robots": [{"id": f"r{j}", "depot": [0.0, float(j)]} for j in range(num_robots)],
            "tasks": [{"id": f"t{i}", "location": [1.0, float(i)]} for i in range(num_tasks)],
            "options": options,
        }
    )


def test_limits_pass_at_the_limit():
    """Exactly max_tasks, max_robots, the time cap and the samples cap are accepted."""
    check_limits(request(3, 2, time_limit_ms=100, samples=4), LIMITS)


@pytest.mark.parametrize(
    ("req", "status", "code", "limit"),
    [(request(4, 1), 413, "too_many_tasks", 3), (request(1, 3), 413, "too_many_robots", 2)],
)
def test_size_limits_are_413(req, status, code, limit):
    """Too many tasks or robots: 413 with the limit."""
    with pytest.raises(ApiError) as caught:
        check_limits(req, LIMITS)
    assert (caught.value.status, caught.value.code, caught.value.limit) == (status, code, limit)


def test_option_caps_are_422_naming_the_cap():
    """Both caps are reported at once, each with its pointer and the cap in the message."""
    with pytest.raises(ApiError) as caught:
        check_limits(request(time_limit_ms=101, samples=5), LIMITS)
    error = caught.value
    assert error.status == 422
    assert [(e["pointer"], e["code"]) for e in error.errors] == [
        ("/options/time_limit_ms", "above_cap"),
        ("/options/samples", "above_cap"),
    ]
    assert "100 ms" in error.errors[0]["detail"] and "4 samples" in error.errors[1]["detail"]


def test_duplicates_point_at_the_repeat_and_the_original():
    """A repeated id is reported where it repeats, naming where it was first used."""
    body = request(3, 2).model_dump()
    body["tasks"][2]["id"] = "t0"
    body["robots"][1]["id"] = "r0"
    with pytest.raises(ApiError) as caught:
        to_problem(AllocateRequest.model_validate(body))
    assert [e["pointer"] for e in caught.value.errors] == ["/robots/1/id", "/tasks/2/id"]
    assert "/tasks/0/id" in caught.value.errors[1]["detail"]


def test_to_problem_keeps_request_order():
    """Depots and tasks of the core problem are in request order."""
    problem = to_problem(request(3, 2))
    np.testing.assert_array_equal(problem.depots, [[0, 0], [0, 1]])
    np.testing.assert_array_equal(problem.tasks, [[1, 0], [1, 1], [1, 2]])


def test_options_map_one_to_one():
    """Seed, samples, max_iterations and the weight reach SolveOptions unchanged."""
    req = request(time_limit_ms=50, seed=9, samples=2, max_iterations=7)
    options = to_solve_options(req, time_limit_ms=40)
    assert (options.time_limit_ms, options.seed, options.samples, options.max_iterations) == (
        40,
        9,
        2,
        7,
    )
    assert options.makespan_weight == 0.9


def test_routes_echo_ids_in_the_solution_order():
    """Route k is robot k; task_ids follow the solution's visiting order."""
    req = request(3, 2)
    problem = to_problem(req)
    solution = Solution.from_lists([[2, 0], [1]])
    lengths = solution.lengths(problem)
    result = SolveResult(
        solution,
        lengths,
        1.0,
        "x",
        {"inference_ms": 1.0, "total_ms": 2.0},
        durations=solution.durations(problem),
        arrival_times=tuple(solution.arrival_times(problem)),
    )
    model = ModelInfo(name="gnpn", version="v", sha256="s")
    response = to_response(req, result, model, queue_ms=0.5)
    assert [(r.robot_id, r.task_ids) for r in response.routes] == [
        ("r0", ["t2", "t0"]),
        ("r1", ["t1"]),
    ]
    assert response.routes[0].length == pytest.approx(lengths[0])
    assert response.routes[0].arrival_times == pytest.approx([np.hypot(1, 2), np.hypot(1, 2) + 2])
    assert response.unassigned == []
    assert response.computing_times.queue_ms == 0.5
    assert response.computing_times.routing_ms == 0.0  # missing stages read as 0


def _fleet(robots, tasks, matrices=None):
    body = {"robots": robots, "tasks": tasks}
    if matrices is not None:
        body["matrices"] = matrices
    return AllocateRequest.model_validate(body)


def test_a_request_without_fleet_fields_maps_to_the_papers_problem():
    """No new field: default constraints, every robot ends at its start, no open tour."""
    problem = to_problem(request(3, 2))
    assert problem.constraints.trivial and not problem.constraints.constrained
    assert not problem.free_ends and not problem.open_tour.any()


def test_fleet_fields_map_to_constraints_and_ends():
    """Speeds, limits (absent: inf), service times, priorities, skills as columns of the
    tasks' skill names (a robot's other skills dropped), starts as depots, ends and open
    tours."""
    req = _fleet(
        [
            {"id": "a", "start": [1.0, 1.0], "depot": [0.0, 0.0], "speed": 2.0, "skills": ["x"]},
            {"id": "b", "depot": [0.0, 0.0], "end": [5.0, 5.0], "max_distance": 40.0},
            {"id": "c", "start": [2.0, 2.0], "open_tour": True, "skills": ["y", "z", "x"]},
        ],
        [
            {"id": "t0", "location": [1.0, 0.0], "service_time": 3.0, "skills": ["y", "x"]},
            {"id": "t1", "location": [0.0, 1.0], "priority": 100},
        ],
    )
    problem = to_problem(req)
    rules = problem.constraints
    np.testing.assert_array_equal(problem.depots, [[1, 1], [0, 0], [2, 2]])
    np.testing.assert_array_equal(problem.ends[:2], [[0, 0], [5, 5]])  # a ends at its depot
    np.testing.assert_array_equal(problem.open_tour, [False, False, True])
    np.testing.assert_array_equal(rules.speed, [2, 1, 1])
    np.testing.assert_array_equal(rules.max_distance, [np.inf, 40, np.inf])
    np.testing.assert_array_equal(rules.max_duration, [np.inf] * 3)
    np.testing.assert_array_equal(rules.service_time, [3, 0])
    np.testing.assert_array_equal(rules.priority, [0, 100])
    np.testing.assert_array_equal(rules.task_skills, [[True, True], [False, False]])  # y, x
    np.testing.assert_array_equal(rules.robot_skills, [[False, True], [False, False], [1, 1]])
    np.testing.assert_array_equal(rules.allowed, [[False, False, True], [True, True, True]])


def test_matrix_starts_ends_and_open_tours_become_arrivals():
    """start_index / end_index / open_tour: the node locations are the starts, the arrivals
    the ends (-1 for an open tour); a robot with only start_index ends there."""
    matrix = np.arange(16, dtype=float).reshape(4, 4).tolist()
    req = _fleet(
        [
            {"id": "a", "depot_index": 0, "start_index": 1},
            {"id": "b", "start_index": 2},
            {"id": "c", "depot_index": 3, "open_tour": True},
            {"id": "d", "depot_index": 0, "end_index": 2},
        ],
        [{"id": "t", "location_index": 3}],
        {"distances": matrix},
    )
    costs = to_problem(req).costs
    np.testing.assert_array_equal(costs.locations, [3, 1, 2, 3, 0])
    np.testing.assert_array_equal(costs.arrivals, [3, 0, 2, -1, 2])


def test_both_matrices_carry_distances_along_the_same_starts_and_ends():
    """Distances and durations: the problem's travel costs are the durations, its distances
    the distances matrix, both with the robots' starts and ends."""
    distances = [[0.0, 1.0, 2.0], [1.0, 0.0, 3.0], [2.0, 3.0, 0.0]]
    durations = [[0.0, 5.0, 6.0], [5.0, 0.0, 7.0], [6.0, 7.0, 0.0]]
    req = _fleet(
        [{"id": "a", "depot_index": 0, "end_index": 2, "max_distance": 10.0}],
        [{"id": "t", "location_index": 1}],
        {"distances": distances, "durations": durations},
    )
    problem = to_problem(req)
    assert problem.costs.matrix[0, 1] == 5.0 and problem.distances.matrix[0, 1] == 1.0
    np.testing.assert_array_equal(problem.distances.arrivals, problem.costs.arrivals)
    np.testing.assert_array_equal(problem.costs.arrivals, [1, 2])
    assert req.matrices.distances is None and req.matrices.durations is None  # lists dropped
    assert not req.matrices.decoded  # and the request's decoded copies


def test_allow_unassigned_reaches_solve_options():
    """options.allow_unassigned maps one to one (default true)."""
    assert to_solve_options(request(), 0).allow_unassigned is True
    assert to_solve_options(request(allow_unassigned=False), 0).allow_unassigned is False


def test_unassigned_tasks_name_tasks_and_robots_by_id():
    """A core reason becomes task_id / code / detail, the robot index in its detail the id."""
    req = request(3, 2)
    entries = unassigned_tasks(
        req,
        [
            Unassigned(2, UnassignedCode.UNREACHABLE, "the closest skilled robot, index 1, needs"),
            Unassigned(0, UnassignedCode.NO_SKILLED_ROBOT, "no robot has every skill it needs"),
        ],
    )
    assert entries == [
        {
            "task_id": "t2",
            "code": "unreachable",
            "detail": 'the closest skilled robot, "r1", needs',
        },
        {
            "task_id": "t0",
            "code": "no_skilled_robot",
            "detail": "no robot has every skill it needs",
        },
    ]


@pytest.mark.parametrize(
    ("robot", "pointer", "code"),
    [
        (
            {"start": [0.0, 0.0], "end": [3.0, 4.0], "max_distance": 4.0},
            "/robots/0/max_distance",
            "below_start_end_leg",
        ),
        (
            {"start": [0.0, 0.0], "end": [3.0, 4.0], "speed": 2.0, "max_duration": 2.4},
            "/robots/0/max_duration",
            "below_start_end_leg",
        ),
        (
            {"depot": [0.0, 0.0], "open_tour": True, "end": [1.0, 1.0]},
            "/robots/0/end",
            "end_with_open_tour",
        ),
    ],
)
def test_fleet_rules_between_fields_are_422_at_the_field(robot, pointer, code):
    """A limit below the robot's own leg, or an end beside an open tour: 422 at the field."""
    with pytest.raises(ApiError) as caught:
        to_problem(_fleet([{"id": "r", **robot}], []))
    assert [(e["pointer"], e["code"]) for e in caught.value.errors] == [(pointer, code)]


def test_limits_at_exactly_the_leg_are_accepted():
    """max_distance equal to the start -> end leg (5) is valid: the robot can go to its end."""
    robot = {"id": "r", "start": [0.0, 0.0], "end": [3.0, 4.0], "max_distance": 5.0}
    assert to_problem(_fleet([robot], [])).constraints.max_distance[0] == 5.0
