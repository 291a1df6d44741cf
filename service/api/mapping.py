"""Schema <-> core: the request becomes a ``core.Problem`` and ``SolveOptions``, a
``SolveResult`` becomes the response. The deployment's limits are checked here, before any
solving."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.errors import InvalidProblemError
from ..core.problem import Problem
from ..core.solution import Solution
from ..core.travel import TravelCosts
from ..solver import SolveOptions, SolveResult
from .errors import ApiError, field_error, invalid_input
from .matrices import (
    check_location_limit,
    check_no_indices,
    to_matrix_problem,
    validate_matrix_request,
)
from .schemas import (
    ABSOLUTE_MAX_SAMPLES,
    ABSOLUTE_MAX_TIME_LIMIT_MS,
    AllocateRequest,
    AllocateResponse,
    ComputingTimes,
    ModelInfo,
    Route,
    Summary,
)


@dataclass(frozen=True)
class Limits:
    max_tasks: int
    max_robots: int
    max_time_limit_ms: int
    max_samples: int
    max_locations: int = 2000


def spec_with_limits(spec: dict[str, Any], limits: Limits) -> dict[str, Any]:
    """The deployment's caps in the spec (in place): ``tasks`` and ``robots`` get ``maxItems``,
    ``time_limit_ms`` and ``samples`` their ``maximum``, so a client generated from a server's
    /openapi.json never sends what that server refuses."""
    schemas = spec.get("components", {}).get("schemas", {})
    request = schemas.get("AllocateRequest", {}).get("properties", {})
    if "tasks" in request:
        request["tasks"]["maxItems"] = limits.max_tasks
    if "robots" in request:
        request["robots"]["maxItems"] = limits.max_robots
    options = schemas.get("AllocateOptions", {}).get("properties", {})
    if "time_limit_ms" in options:
        options["time_limit_ms"]["maximum"] = min(
            limits.max_time_limit_ms, ABSOLUTE_MAX_TIME_LIMIT_MS
        )
    if "samples" in options:
        options["samples"]["maximum"] = min(limits.max_samples, ABSOLUTE_MAX_SAMPLES)
    return spec


def check_limits(request: AllocateRequest, limits: Limits) -> None:
    """413 for a problem larger than this deployment serves, 422 for an option above its cap."""
    if len(request.tasks) > limits.max_tasks:
        raise ApiError(
            413,
            "too_many_tasks",
            f"{len(request.tasks)} tasks exceed this server's limit of {limits.max_tasks}",
            limit=limits.max_tasks,
        )
    if len(request.robots) > limits.max_robots:
        raise ApiError(
            413,
            "too_many_robots",
            f"{len(request.robots)} robots exceed this server's limit of {limits.max_robots}",
            limit=limits.max_robots,
        )
    if request.matrices is not None:
        check_location_limit(request.matrices, limits.max_locations)
    errors = []
    options = request.options
    if options.time_limit_ms > limits.max_time_limit_ms:
        errors.append(
            field_error(
                "/options/time_limit_ms",
                f"{options.time_limit_ms} exceeds this server's cap of "
                f"{limits.max_time_limit_ms} ms",
                "above_cap",
            )
        )
    if options.samples > limits.max_samples:
        errors.append(
            field_error(
                "/options/samples",
                f"{options.samples} exceeds this server's cap of {limits.max_samples} samples",
                "above_cap",
            )
        )
    if errors:
        raise invalid_input(errors)


def _duplicates(kind: str, ids: list[str]) -> list[dict[str, str]]:
    first_index: dict[str, int] = {}
    errors = []
    for index, identifier in enumerate(ids):
        if identifier in first_index:
            errors.append(
                field_error(
                    f"/{kind}/{index}/id",
                    f"duplicate id, already used by /{kind}/{first_index[identifier]}/id",
                    "duplicate_id",
                )
            )
        else:
            first_index[identifier] = index
    return errors


# The core names its fields after its own arrays; the request names them per item.
_CORE_FIELD = re.compile(r"^/(depots|tasks)/(\d+)$")


def _request_pointer(core_field: str) -> str:
    match = _CORE_FIELD.match(core_field)
    if match is None:
        return {"/depots": "/robots", "/tasks": "/tasks"}.get(core_field, core_field)
    kind, index = match.groups()
    return f"/robots/{index}/depot" if kind == "depots" else f"/tasks/{index}/location"


def to_problem(request: AllocateRequest) -> Problem:
    errors = _duplicates("robots", [r.id for r in request.robots])
    errors += _duplicates("tasks", [t.id for t in request.tasks])
    if request.matrices is None:
        errors += check_no_indices(request)
    if errors:
        raise invalid_input(errors)
    if request.matrices is not None:
        parsed = validate_matrix_request(request)
        problem = to_matrix_problem(request, parsed)
        if parsed.distances is not None and parsed.durations is not None:
            request._report_distances = parsed.distances  # lengths, while durations optimise
        # The arrays now hold the matrices: drop the request's lists of Python floats (about
        # four times the array's memory) instead of keeping them alive for the whole solve.
        request.matrices.distances = request.matrices.durations = None
        return problem
    try:
        return Problem(
            [robot.depot for robot in request.robots], [task.location for task in request.tasks]
        )
    except InvalidProblemError as exc:
        # The schema already holds these rules; this is the core's own check agreeing.
        raise invalid_input([field_error(_request_pointer(exc.field), str(exc), exc.code)]) from exc


def to_solve_options(request: AllocateRequest, time_limit_ms: int) -> SolveOptions:
    options = request.options
    return SolveOptions(
        time_limit_ms=time_limit_ms,
        seed=options.seed,
        makespan_weight=request.objective.makespan_weight,
        samples=options.samples,
        max_iterations=options.max_iterations,
    )


def to_response(
    request: AllocateRequest, result: SolveResult, model: ModelInfo, queue_ms: float
) -> AllocateResponse:
    task_ids = [task.id for task in request.tasks]
    durations = result.lengths  # the objective's metric: durations when the request has them
    lengths = durations
    if request._report_distances is not None:
        lengths = distance_lengths(result.solution, request._report_distances, request)
    routes = [
        Route(
            robot_id=robot.id,
            task_ids=[task_ids[t] for t in result.solution.routes[index]],
            length=float(lengths[index]),
            duration=float(durations[index]),
        )
        for index, robot in enumerate(request.robots)
    ]
    timings = result.timings_ms
    return AllocateResponse(
        routes=routes,
        summary=Summary(
            makespan=result.makespan,
            total_length=float(lengths.sum()),
            mean_length=float(lengths.mean()),
            total_duration=float(durations.sum()),
            objective=float(result.objective),
        ),
        model=model,
        computing_times=ComputingTimes(
            inference_ms=timings.get("inference_ms", 0.0),
            routing_ms=timings.get("routing_ms", 0.0),
            search_ms=timings.get("search_ms", 0.0),
            total_ms=timings.get("total_ms", 0.0),
            queue_ms=queue_ms,
        ),
    )


def distance_lengths(
    solution: Solution, distances: np.ndarray, request: AllocateRequest
) -> np.ndarray:
    """Route lengths on the distances matrix of a request whose objective ran on durations."""
    locations = [task.location_index for task in request.tasks] + [
        robot.depot_index for robot in request.robots
    ]
    costs = TravelCosts(distances, np.array(locations, dtype=np.int64))
    n = len(request.tasks)
    return np.array(
        [
            costs.route_length(n + j, np.asarray(route, dtype=np.int64))
            for j, route in enumerate(solution.routes)
        ]
    )
