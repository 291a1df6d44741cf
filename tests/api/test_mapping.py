"""Schema <-> core mapping: limits, duplicate ids, pointers, and ids echoed in route order."""

from __future__ import annotations

import numpy as np
import pytest

from service.api.errors import ApiError
from service.api.mapping import Limits, check_limits, to_problem, to_response, to_solve_options
from service.api.schemas import AllocateRequest, ModelInfo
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
    result = SolveResult(solution, lengths, 1.0, "x", {"inference_ms": 1.0, "total_ms": 2.0})
    model = ModelInfo(name="gnpn", version="v", sha256="s")
    response = to_response(req, result, model, queue_ms=0.5)
    assert [(r.robot_id, r.task_ids) for r in response.routes] == [
        ("r0", ["t2", "t0"]),
        ("r1", ["t1"]),
    ]
    assert response.routes[0].length == pytest.approx(lengths[0])
    assert response.computing_times.queue_ms == 0.5
    assert response.computing_times.routing_ms == 0.0  # missing stages read as 0
