"""Schema <-> core: the request becomes a ``core.Problem`` and ``SolveOptions``, a
``SolveResult`` becomes the response. The deployment's limits are checked here, before any
solving."""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.constraints import Constraints
from ..core.errors import InvalidProblemError
from ..core.feasibility import Unassigned
from ..core.problem import Problem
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
    MAX_DISTINCT_TASK_SKILLS,
    AllocateRequest,
    AllocateResponse,
    ComputingTimes,
    ModelInfo,
    Route,
    Summary,
    UnassignedTask,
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
_CORE_FIELD = re.compile(r"^/(\w+)/(\d+)$")
_ITEM_FIELD = {
    "depots": ("robots", "start"),
    "ends": ("robots", "end"),
    "speed": ("robots", "speed"),
    "max_distance": ("robots", "max_distance"),
    "max_duration": ("robots", "max_duration"),
    "tasks": ("tasks", "location"),
    "service_time": ("tasks", "service_time"),
    "priority": ("tasks", "priority"),
}


def _request_pointer(core_field: str, request: AllocateRequest | None = None) -> str:
    match = _CORE_FIELD.match(core_field)
    if match is None or match.group(1) not in _ITEM_FIELD:
        return {"/depots": "/robots", "/tasks": "/tasks", "/ends": "/robots"}.get(
            core_field, core_field
        )
    name, index = match.groups()
    kind, field = _ITEM_FIELD[name]
    if name == "depots" and (request is None or request.robots[int(index)].start is None):
        field = "depot"  # the robot starts at its depot
    return f"/{kind}/{index}/{field}"


def check_fleet_fields(request: AllocateRequest) -> list[dict[str, str]]:
    """Rules between fields: an open tour has no end, a distance limit needs distances (not a
    durations matrix alone), and the tasks name a bounded number of skills."""
    errors = []
    matrices = request.matrices
    for index, robot in enumerate(request.robots):
        pointer = f"/robots/{index}"
        if robot.open_tour:
            for field in ("end", "end_index"):
                if getattr(robot, field) is not None:
                    errors.append(
                        field_error(
                            f"{pointer}/{field}",
                            "an open tour ends at its last task: give either open_tour true "
                            f"or {field}, not both",
                            "end_with_open_tour",
                        )
                    )
        if (
            robot.max_distance is not None
            and matrices is not None
            and matrices.given("durations")
            and not matrices.given("distances")
        ):
            errors.append(
                field_error(
                    f"{pointer}/max_distance",
                    "with only a durations matrix there is no distance to limit: give the "
                    "limit as max_duration, or send the distances matrix too",
                    "no_distance_metric",
                )
            )
    seen: set[str] = set()
    for index, task in enumerate(request.tasks):
        for position, skill in enumerate(task.skills):
            if skill in seen:
                continue
            if len(seen) == MAX_DISTINCT_TASK_SKILLS:
                errors.append(
                    field_error(
                        f"/tasks/{index}/skills/{position}",
                        f"the tasks name more than {MAX_DISTINCT_TASK_SKILLS} different skills",
                        "too_many_skills",
                    )
                )
                return errors
            seen.add(skill)
    return errors


def to_constraints(request: AllocateRequest) -> Constraints | None:
    """Speeds, limits, service times, skills and priorities (None: every value at its default,
    the paper's problem). Skills become bool columns over the skill names the tasks need (a
    robot's other skills cannot matter)."""
    robots, tasks = request.robots, request.tasks
    m, n = len(robots), len(tasks)
    vocabulary: dict[str, int] = {}
    for task in tasks:
        for skill in task.skills:
            vocabulary.setdefault(skill, len(vocabulary))
    plain_robots = all(
        r.speed == 1.0 and r.max_distance is None and r.max_duration is None for r in robots
    )
    plain_tasks = all(t.service_time == 0.0 and t.priority == 0 for t in tasks)
    if not vocabulary and plain_robots and plain_tasks:
        return None
    task_skills = np.zeros((n, len(vocabulary)), dtype=bool)
    for i, task in enumerate(tasks):
        task_skills[i, [vocabulary[skill] for skill in task.skills]] = True
    robot_skills = np.zeros((m, len(vocabulary)), dtype=bool)
    for j, robot in enumerate(robots):
        robot_skills[j, [vocabulary[s] for s in robot.skills if s in vocabulary]] = True
    unlimited = float("inf")
    return Constraints(
        m,
        n,
        speed=[robot.speed for robot in robots],
        max_distance=[unlimited if r.max_distance is None else r.max_distance for r in robots],
        max_duration=[unlimited if r.max_duration is None else r.max_duration for r in robots],
        robot_skills=robot_skills,
        service_time=[task.service_time for task in tasks],
        task_skills=task_skills,
        priority=np.array([task.priority for task in tasks], dtype=np.int64),
    )


def _point_problem(request: AllocateRequest) -> Problem:
    """A problem on coordinates: each robot starts at ``start`` (default: its depot) and ends at
    ``end`` (default: its depot, else its start), or at its last task for an open tour."""
    robots = request.robots
    starts = [robot.start if robot.start is not None else robot.depot for robot in robots]
    ends = [
        robot.end if robot.end is not None else robot.depot if robot.depot is not None else start
        for robot, start in zip(robots, starts)
    ]
    open_tour = np.array([robot.open_tour for robot in robots], dtype=bool)
    free = open_tour.any() or ends != starts
    return Problem(
        starts,
        [task.location for task in request.tasks],
        ends=ends if free else None,
        open_tour=open_tour if free else None,
    )


def check_start_end_legs(problem: Problem, rules: Constraints) -> list[dict[str, str]]:
    """A robot whose own start -> end leg breaks its limit could not even go to its end (every
    such robot listed, by robot)."""
    if not rules.has_limits:
        return []
    return [
        field_error(
            f"/robots/{robot}/{name}",
            f"the robot {'travels' if name == 'max_distance' else 'needs'} {needed:.6g} from "
            f"its start to its end alone, above its {name} {limit:.6g}: raise the limit, or "
            "move its start or end",
            "below_start_end_leg",
        )
        for robot, name, needed, limit in problem.leg_excesses(rules)
    ]


def to_problem(request: AllocateRequest) -> Problem:
    errors = _duplicates("robots", [r.id for r in request.robots])
    errors += _duplicates("tasks", [t.id for t in request.tasks])
    if request.matrices is None:
        errors += check_no_indices(request)
    errors += check_fleet_fields(request)
    if errors:
        raise invalid_input(errors)
    try:
        constraints = to_constraints(request)
        # The geometry first: the limits are checked against each robot's own start -> end
        # leg (every offending robot reported) before the core gets them.
        if request.matrices is not None:
            parsed = validate_matrix_request(request)
            problem = to_matrix_problem(request, parsed)
        else:
            problem = _point_problem(request)
        if constraints is not None:
            legs = check_start_end_legs(problem, constraints)
            if legs:
                raise invalid_input(legs)
            problem = problem.with_constraints(constraints)
    except InvalidProblemError as exc:
        # The schema already holds these rules; this is the core's own check agreeing.
        pointer = _request_pointer(exc.field, request)
        raise invalid_input([field_error(pointer, str(exc), exc.code)]) from exc
    if request.matrices is not None:
        # The problem now holds the matrices: drop the request's copies (lists of Python floats
        # take about four times the array's memory) instead of keeping them for the whole solve.
        request.matrices.distances = request.matrices.durations = None
        request.matrices.decoded.clear()
    return problem


def to_solve_options(request: AllocateRequest, time_limit_ms: int) -> SolveOptions:
    options = request.options
    return SolveOptions(
        time_limit_ms=time_limit_ms,
        seed=options.seed,
        makespan_weight=request.objective.makespan_weight,
        samples=options.samples,
        max_iterations=options.max_iterations,
        allow_unassigned=options.allow_unassigned,
    )


# The core's reasons name robots by index; the API by id.
_ROBOT_INDEX = re.compile(r"\bindex (\d+)\b")


def unassigned_tasks(
    request: AllocateRequest, unassigned: Sequence[object]
) -> list[dict[str, str]]:
    """``task_id``, ``code`` and ``detail`` of each left-out task (``core.feasibility.Unassigned``
    entries, in task order)."""
    robot_ids = [robot.id for robot in request.robots]

    def robot_named(match: re.Match[str]) -> str:
        index = int(match.group(1))
        return json.dumps(robot_ids[index]) if index < len(robot_ids) else match.group(0)

    entries = []
    for entry in unassigned:
        assert isinstance(entry, Unassigned)
        entries.append(
            {
                "task_id": request.tasks[entry.task].id,
                "code": str(entry.code),
                "detail": _ROBOT_INDEX.sub(robot_named, entry.detail),
            }
        )
    return entries


def to_response(
    request: AllocateRequest, result: SolveResult, model: ModelInfo, queue_ms: float
) -> AllocateResponse:
    task_ids = [task.id for task in request.tasks]
    lengths = result.lengths  # on distances when given (also beside durations)
    durations = result.durations
    routes = [
        Route(
            robot_id=robot.id,
            task_ids=[task_ids[t] for t in result.solution.routes[index]],
            length=float(lengths[index]),
            duration=float(durations[index]),
            arrival_times=[float(t) for t in result.arrival_times[index]],
        )
        for index, robot in enumerate(request.robots)
    ]
    timings = result.timings_ms
    return AllocateResponse(
        routes=routes,
        unassigned=[
            UnassignedTask.model_validate(entry)
            for entry in unassigned_tasks(request, result.unassigned)
        ],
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
