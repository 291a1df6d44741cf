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

from ..core.commitments import reduce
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
    AnswerModel,
    ComputingTimes,
    ModelInfo,
    PlanWarning,
    Route,
    SearchStatistics,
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


def spec_with_limits(
    spec: dict[str, Any],
    limits: Limits,
    *,
    request_schema: str = "AllocateRequest",
    options_schema: str = "AllocateOptions",
) -> dict[str, Any]:
    """The deployment's caps in the spec (in place): ``tasks`` and ``robots`` get ``maxItems``,
    ``time_limit_ms`` and ``samples`` their ``maximum``, so a client generated from a server's
    /openapi.json never sends what that server refuses. The schema names let the job request
    (declared apart for its own time cap) state its caps the same way."""
    schemas = spec.get("components", {}).get("schemas", {})
    request = schemas.get(request_schema, {}).get("properties", {})
    if "tasks" in request:
        request["tasks"]["maxItems"] = limits.max_tasks
    if "robots" in request:
        request["robots"]["maxItems"] = limits.max_robots
    options = schemas.get(options_schema, {}).get("properties", {})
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


# Core fields one level deeper: (core name, request list, request field).
_NESTED_FIELD = re.compile(r"^/(time_windows|committed)/(\d+)(/\d+)?$")
_NESTED = {"time_windows": ("tasks", "time_windows"), "committed": ("robots", "committed")}


def _request_pointer(core_field: str, request: AllocateRequest | None = None) -> str:
    nested = _NESTED_FIELD.match(core_field)
    if nested is not None:
        kind, field = _NESTED[nested.group(1)]
        return f"/{kind}/{nested.group(2)}/{field}{nested.group(3) or ''}"
    shift = re.match(r"^/shift/(\d+)$", core_field)
    if shift is not None:
        return f"/robots/{shift.group(1)}/time_window"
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
    untimed = all(r.time_window is None for r in robots) and all(
        t.time_windows is None for t in tasks
    )
    previous_robot, _ = previous_plan(request)
    replanned = request.options.reassignment_cost > 0 and bool((previous_robot >= 0).any())
    if not vocabulary and plain_robots and plain_tasks and untimed and not replanned:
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
        time_windows=None if untimed else [task.time_windows for task in tasks],
        shift=None
        if untimed
        else [r.time_window if r.time_window is not None else [0.0, unlimited] for r in robots],
        previous_robot=previous_robot if replanned else None,
        reassignment_cost=request.options.reassignment_cost if replanned else 0.0,
    )


def committed_tasks(request: AllocateRequest) -> tuple[tuple[int, ...], ...]:
    """Each robot's committed task indices, in order; unknown ids and a task committed twice
    are 422s at their pointer (a robot lacking the skills is the core's check)."""
    index = {task.id: k for k, task in enumerate(request.tasks)}
    errors = []
    owner: dict[str, str] = {}
    chains: list[tuple[int, ...]] = []
    for j, robot in enumerate(request.robots):
        chain = []
        for k, task_id in enumerate(robot.committed):
            pointer = f"/robots/{j}/committed/{k}"
            if task_id not in index:
                errors.append(field_error(pointer, f"no task has id {task_id!r}", "unknown_task"))
                continue
            if task_id in owner:
                errors.append(
                    field_error(
                        pointer,
                        f"task {task_id!r} is already committed at {owner[task_id]}",
                        "committed_twice",
                    )
                )
                continue
            owner[task_id] = pointer
            chain.append(index[task_id])
        chains.append(tuple(chain))
    if errors:
        raise invalid_input(errors)
    return tuple(chains) if any(chains) else ()


def previous_plan(request: AllocateRequest) -> tuple[np.ndarray, list[dict[str, str]]]:
    """``(previous robot per task (-1: none), warnings)`` from ``previous_routes``: ids no
    longer in the request are skipped with a warning; a task in two previous routes keeps
    the first."""
    tasks = {task.id: k for k, task in enumerate(request.tasks)}
    robots = {robot.id: j for j, robot in enumerate(request.robots)}
    previous = np.full(len(request.tasks), -1, dtype=np.int64)
    warnings = []
    for r, route in enumerate(request.previous_routes):
        if route.robot_id not in robots:
            warnings.append(
                {
                    "code": "unknown_robot",
                    "pointer": f"/previous_routes/{r}/robot_id",
                    "detail": f"no robot has id {route.robot_id!r}: its route is skipped",
                }
            )
            continue
        for k, task_id in enumerate(route.task_ids):
            if task_id not in tasks:
                warnings.append(
                    {
                        "code": "unknown_task",
                        "pointer": f"/previous_routes/{r}/task_ids/{k}",
                        "detail": f"no task has id {task_id!r} (finished?): skipped",
                    }
                )
            elif previous[tasks[task_id]] < 0:
                previous[tasks[task_id]] = robots[route.robot_id]
    return previous, warnings


def previous_routes(request: AllocateRequest) -> tuple[tuple[int, ...], ...]:
    """Per robot, its previous route's tasks still in the request, in order (() for none)."""
    if not request.previous_routes:
        return ()
    tasks = {task.id: k for k, task in enumerate(request.tasks)}
    robots = {robot.id: j for j, robot in enumerate(request.robots)}
    routes: list[list[int]] = [[] for _ in request.robots]
    taken: set[int] = set()
    for route in request.previous_routes:
        if route.robot_id not in robots:
            continue
        for task_id in route.task_ids:
            k = tasks.get(task_id)
            if k is not None and k not in taken:
                taken.add(k)
                routes[robots[route.robot_id]].append(k)
    return tuple(tuple(r) for r in routes) if taken else ()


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
        committed = committed_tasks(request)
        if committed:
            reduce(problem, committed)  # a chain that cannot be driven: 422 at its pointer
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
        committed=committed_tasks(request),
        previous_routes=previous_routes(request),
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


def _reassigned(request: AllocateRequest, result: SolveResult) -> int:
    """Tasks the answer gives to another robot than ``previous_routes`` did."""
    if not request.previous_routes:
        return 0
    previous, _ = previous_plan(request)
    now = result.solution.assignment(len(request.tasks))
    return int(((previous >= 0) & (now >= 0) & (now != previous)).sum())


def to_response(
    request: AllocateRequest, result: SolveResult, model: ModelInfo, queue_ms: float
) -> AllocateResponse:
    task_ids = [task.id for task in request.tasks]
    lengths = result.lengths  # on distances when given (also beside durations)
    durations = result.durations
    live = live_fleet(request)
    routes = []
    for index, robot in enumerate(request.robots):
        route = Route(
            robot_id=robot.id,
            task_ids=[task_ids[t] for t in result.solution.routes[index]],
            length=float(lengths[index]),
            duration=float(durations[index]),
            arrival_times=[float(t) for t in result.arrival_times[index]],
        )
        if live:  # set only here: a request without the new fields gets none of them
            route.start_time = _at(result.start_times, index, 0.0)
            route.end_time = _at(result.end_times, index, float(durations[index]))
            starts = result.service_starts[index] if result.service_starts else None
            route.service_starts = (
                list(route.arrival_times) if starts is None else [float(t) for t in starts]
            )
            route.waiting_time = _at(result.waiting, index, 0.0)
        routes.append(route)
    timings = result.timings_ms
    stats = result.search_stats
    search_stats = None
    if stats is not None:
        per_iteration = stats.seconds_per_iteration
        search_stats = SearchStatistics(
            iterations=stats.iterations,
            improvements=stats.improvements,
            search_seconds=stats.seconds,
            ms_per_iteration=None if per_iteration is None else per_iteration * 1e3,
            lkh_calls=stats.lkh_calls,
            helpers=stats.helpers,
            helper_won=stats.helper_won,
        )
    response = AllocateResponse(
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
        model=AnswerModel(
            **model.model_dump(), allocated_by=result.allocated_by or result.allocator
        ),
        computing_times=ComputingTimes(
            inference_ms=timings.get("inference_ms", 0.0),
            routing_ms=timings.get("routing_ms", 0.0),
            search_ms=timings.get("search_ms", 0.0),
            total_ms=timings.get("total_ms", 0.0),
            queue_ms=queue_ms,
        ),
        search_stats=search_stats,
    )
    if live:
        response.summary.reassigned = _reassigned(request, result)
        response.warnings = [PlanWarning.model_validate(w) for w in previous_plan(request)[1]]
    return response


def live_fleet(request: AllocateRequest) -> bool:
    """The request uses windows, shifts, committed tasks or previous routes: its answer has
    the schedule fields (``start_time`` ...), ``summary.reassigned`` and ``warnings``; any
    other request is answered exactly as before those fields existed."""
    return bool(
        request.previous_routes
        or request.options.reassignment_cost > 0
        or any(r.time_window is not None or r.committed for r in request.robots)
        or any(t.time_windows is not None for t in request.tasks)
    )


def _at(values: np.ndarray, index: int, default: float) -> float:
    return float(values[index]) if len(values) > index else default
