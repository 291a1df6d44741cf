"""Schema <-> core: the request becomes a ``core.Problem`` and ``SolveOptions``, a
``SolveResult`` becomes the response. The deployment's limits are checked here, before any
solving."""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..core.commitments import reduce
from ..core.constraints import Constraints
from ..core.errors import InvalidProblemError, InvalidSolutionError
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
    Shipment,
    ShipmentStop,
    Step,
    StepRef,
    Summary,
    Task,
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
    """The deployment's caps in the spec (in place): ``tasks``, ``robots`` and ``shipments`` get
    ``maxItems``, ``time_limit_ms`` and ``samples`` their ``maximum``, so a client generated
    from a server's /openapi.json never sends what that server refuses. The schema names let
    the job request (declared apart for its own time cap) state its caps the same way."""
    schemas = spec.get("components", {}).get("schemas", {})
    request = schemas.get(request_schema, {}).get("properties", {})
    if "tasks" in request:
        request["tasks"]["maxItems"] = limits.max_tasks
    if "robots" in request:
        request["robots"]["maxItems"] = limits.max_robots
    if "shipments" in request:  # two stops each, counted against the task cap
        request["shipments"]["maxItems"] = limits.max_tasks // 2
    options = schemas.get(options_schema, {}).get("properties", {})
    if "time_limit_ms" in options:
        options["time_limit_ms"]["maximum"] = min(
            limits.max_time_limit_ms, ABSOLUTE_MAX_TIME_LIMIT_MS
        )
    if "samples" in options:
        options["samples"]["maximum"] = min(limits.max_samples, ABSOLUTE_MAX_SAMPLES)
    return spec


def check_limits(request: AllocateRequest, limits: Limits) -> None:
    """413 for a problem larger than this deployment serves, 422 for an option above its cap.
    A shipment counts as two tasks (its pickup and its delivery)."""
    stops = len(request.tasks) + 2 * len(request.shipments)
    if stops > limits.max_tasks:
        what = f"{stops} tasks and shipment stops" if request.shipments else f"{stops} tasks"
        raise ApiError(
            413,
            "too_many_tasks",
            f"{what} exceed this server's limit of {limits.max_tasks}",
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


def _duplicates(*kinds: tuple[str, list[str]]) -> list[dict[str, str]]:
    """Each id used twice within the lists of ``kinds`` (one namespace for all of them)."""
    first: dict[str, str] = {}
    errors = []
    for kind, ids in kinds:
        for index, identifier in enumerate(ids):
            pointer = f"/{kind}/{index}/id"
            if identifier in first:
                errors.append(
                    field_error(
                        pointer,
                        f"duplicate id, already used by {first[identifier]}",
                        "duplicate_id",
                    )
                )
            else:
                first[identifier] = pointer
    return errors


# -- shipments and loads -------------------------------------------------------------------
#
# The core sees a shipment as two ordinary task nodes: the request's tasks 0..T-1 first, then
# shipment s as its pickup node T + 2s and its delivery node T + 2s + 1 (``core.Constraints``
# pairs them). Geometry, skills, priorities and windows of those nodes are built by the same
# code as the tasks', from the node view of the request (``node_request``); pointers into it
# are translated back to the shipment's own (``shipment_pointer``).

StepType = Literal["task", "pickup", "delivery"]
STOP_NAMES: tuple[StepType, StepType] = ("pickup", "delivery")
#: Node fields that belong to the shipment, not to one of its stops.
_SHIPMENT_LEVEL_FIELDS = frozenset({"id", "skills", "priority"})
_NODE_POINTER = re.compile(r"^/tasks/(\d+)(/.*)?$")


def has_deliveries(request: AllocateRequest) -> bool:
    """The request has shipments, capacities or task amounts: its answer has ``steps`` and
    ``start_load`` per route and ``kind`` per unassigned entry; any other request is answered
    exactly as before those fields existed."""
    return bool(
        request.shipments
        or any(r.capacity is not None for r in request.robots)
        or any(t.delivery is not None or t.pickup is not None for t in request.tasks)
    )


def _stop_task(shipment: Shipment, stop: ShipmentStop) -> Task:
    # Built without validation: every value comes from validated request models.
    return Task.model_construct(
        id=shipment.id,
        location=stop.location,
        location_index=stop.location_index,
        service_time=stop.service_time,
        skills=shipment.skills,
        priority=shipment.priority,
        time_windows=stop.time_windows,
    )


def carriers(request: AllocateRequest) -> dict[int, int]:
    """Shipment index -> the robot whose ``carrying`` names it (the first, where two do:
    ``committed_tasks`` refuses that)."""
    index = {shipment.id: s for s, shipment in enumerate(request.shipments)}
    found: dict[int, int] = {}
    for j, robot in enumerate(request.robots):
        for shipment_id in robot.carrying:
            s = index.get(shipment_id)
            if s is not None:
                found.setdefault(s, j)
    return found


def _picked_at_start(request: AllocateRequest, robot: int) -> ShipmentStop:
    """A carried shipment's pickup as the core sees it: done at the robot's start, with no
    service time and no window (the core commits it first on that robot; ``_steps`` does
    not list it, ``start_load`` counts its amount)."""
    owner = request.robots[robot]
    start = owner.start if owner.start is not None else owner.depot
    index = owner.start_index if owner.start_index is not None else owner.depot_index
    return ShipmentStop.model_construct(
        location=start,
        location_index=index if request.matrices is not None else None,
        service_time=0.0,
        time_windows=None,
    )


def node_request(request: AllocateRequest) -> AllocateRequest:
    """The request as the core sees it: its tasks followed by each shipment's pickup and
    delivery as tasks (the shipment's skills and priority on both; a carried shipment's pickup
    at its robot's start). Itself without shipments."""
    if not request.shipments:
        return request
    carried = carriers(request)
    nodes = list(request.tasks)
    for s, shipment in enumerate(request.shipments):
        pickup = shipment.pickup if s not in carried else _picked_at_start(request, carried[s])
        nodes.extend(_stop_task(shipment, stop) for stop in (pickup, shipment.delivery))
    return request.model_copy(update={"tasks": nodes, "shipments": []})


def shipment_pointer(pointer: str, num_tasks: int) -> str:
    """A pointer into the node view (``/tasks/{node}/...``) as a pointer into the request: a
    shipment's node names the shipment's stop, or the shipment for its skills and priority."""
    match = _NODE_POINTER.match(pointer)
    if match is None or int(match.group(1)) < num_tasks:
        return pointer
    shipment, stop = divmod(int(match.group(1)) - num_tasks, 2)
    rest = match.group(2) or ""
    field = rest.split("/")[1] if rest else ""
    if field in _SHIPMENT_LEVEL_FIELDS:
        return f"/shipments/{shipment}{rest}"
    return f"/shipments/{shipment}/{STOP_NAMES[stop]}{rest}"


def _with_shipment_pointers(error: ApiError, num_tasks: int) -> ApiError:
    if not error.errors:
        return error
    errors = [
        {**entry, "pointer": shipment_pointer(entry["pointer"], num_tasks)}
        for entry in error.errors
    ]
    return invalid_input(errors, total=len(errors) + (error.errors_truncated or 0))


def _load_fields(request: AllocateRequest) -> list[tuple[str, list[int]]]:
    """Every quantity list of the request with its pointer: capacities, then task deliveries
    and pickups, then shipment amounts."""
    given = [
        (f"/robots/{j}/capacity", r.capacity)
        for j, r in enumerate(request.robots)
        if r.capacity is not None
    ]
    for i, task in enumerate(request.tasks):
        for name in ("delivery", "pickup"):
            values = getattr(task, name)
            if values is not None:
                given.append((f"/tasks/{i}/{name}", values))
    given += [
        (f"/shipments/{s}/amount", shipment.amount)
        for s, shipment in enumerate(request.shipments)
        if shipment.amount is not None
    ]
    return given


def load_dimensions(request: AllocateRequest) -> int:
    """D: the length of the request's quantity lists (0 when it gives none)."""
    given = _load_fields(request)
    return len(given[0][1]) if given else 0


def check_loads(request: AllocateRequest) -> list[dict[str, str]]:
    """Every capacity, delivery, pickup and amount has as many dimensions as the first one
    given (a robot's capacity, when one is)."""
    given = _load_fields(request)
    if not given:
        return []
    reference, first = given[0]
    return [
        field_error(
            pointer,
            f"{len(values)} load dimensions where {reference} has {len(first)}: every "
            "capacity, delivery, pickup and amount lists the same dimensions",
            "dimension_mismatch",
        )
        for pointer, values in given[1:]
        if len(values) != len(first)
    ]


def _load_arrays(request: AllocateRequest, dimensions: int) -> dict[str, np.ndarray]:
    """``capacity`` (m, D; inf: unlimited), ``delivery``, ``pickup`` and ``amount`` (n, D) and
    ``pair`` (n,) for ``core.Constraints``; empty when the request has neither loads nor
    shipments."""
    tasks, shipments = request.tasks, request.shipments
    num_tasks = len(tasks)
    n = num_tasks + 2 * len(shipments)
    arrays: dict[str, np.ndarray] = {}
    if dimensions:
        capacity = np.full((len(request.robots), dimensions), np.inf)
        for j, robot in enumerate(request.robots):
            if robot.capacity is not None:
                capacity[j] = robot.capacity
        delivery = np.zeros((n, dimensions))
        pickup = np.zeros((n, dimensions))
        amount = np.zeros((n, dimensions))
        for i, task in enumerate(tasks):
            if task.delivery is not None:
                delivery[i] = task.delivery
            if task.pickup is not None:
                pickup[i] = task.pickup
        for s, shipment in enumerate(shipments):
            if shipment.amount is not None:
                amount[num_tasks + 2 * s : num_tasks + 2 * s + 2] = shipment.amount
        arrays.update(capacity=capacity, delivery=delivery, pickup=pickup, amount=amount)
    if shipments:
        pair = np.full(n, -1, dtype=np.int64)
        pickups = num_tasks + 2 * np.arange(len(shipments))
        pair[pickups], pair[pickups + 1] = pickups + 1, pickups
        arrays["pair"] = pair
    return arrays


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
    "capacity": ("robots", "capacity"),
    "delivery": ("tasks", "delivery"),
    "pickup": ("tasks", "pickup"),
}


# Core fields one level deeper: (core name, request list, request field).
_NESTED_FIELD = re.compile(r"^/(time_windows|committed)/(\d+)(/\d+)?$")
_NESTED = {"time_windows": ("tasks", "time_windows"), "committed": ("robots", "committed")}


def _request_pointer(core_field: str, request: AllocateRequest | None = None) -> str:
    nested = _NESTED_FIELD.match(core_field)
    if nested is not None:
        kind, field = _NESTED[nested.group(1)]
        position = nested.group(3)
        if nested.group(1) == "committed" and request is not None and position is not None:
            # a core chain holds the robot's carried pickups first, then its committed items
            carried = len(request.robots[int(nested.group(2))].carrying)
            place = int(position[1:])
            if place < carried:
                return f"/robots/{nested.group(2)}/carrying/{place}"
            position = f"/{place - carried}"
        return f"/{kind}/{nested.group(2)}/{field}{position or ''}"
    shift = re.match(r"^/shift/(\d+)$", core_field)
    if shift is not None:
        return f"/robots/{shift.group(1)}/time_window"
    if core_field == "/committed" and request is not None:
        # a rule on committed work as a whole: the first robot that has some
        robot = next((j for j, r in enumerate(request.robots) if r.committed), 0)
        return f"/robots/{robot}/committed"
    pair = re.match(r"^/(amount|pair)/(\d+)", core_field)
    if pair is not None and request is not None:
        # only shipment nodes carry an amount or a pair
        node, num_tasks = int(pair.group(2)), len(request.tasks)
        if node >= num_tasks:
            field = "/amount" if pair.group(1) == "amount" else ""
            return f"/shipments/{(node - num_tasks) // 2}{field}"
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
    """Speeds, limits, service times, skills, priorities, capacities, amounts and shipment
    pairs, over the nodes of ``node_request`` (None: every value at its default, the paper's
    problem). Skills become bool columns over the skill names the tasks need (a robot's other
    skills cannot matter)."""
    loads = _load_arrays(request, load_dimensions(request))
    previous_robot, _ = previous_plan(request)
    request = node_request(request)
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
    replanned = request.options.reassignment_cost > 0 and bool((previous_robot >= 0).any())
    if not (vocabulary or loads) and plain_robots and plain_tasks and untimed and not replanned:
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
        **loads,
    )


def committed_tasks(request: AllocateRequest) -> tuple[tuple[int, ...], ...]:
    """Each robot's committed nodes, in order: the pickups of the shipments it carries first
    (done at its start), then its ``committed`` items (a task id, or a shipment's pickup or
    delivery step). Unknown ids, an item committed twice, a shipment carried twice or
    carried and its pickup committed are 422s at their pointer (a robot lacking the skills,
    a delivery without its pickup, a chain over capacity: the core's checks)."""
    index = {task.id: k for k, task in enumerate(request.tasks)}
    shipment_index = {shipment.id: s for s, shipment in enumerate(request.shipments)}
    num_tasks = len(request.tasks)
    errors = []
    owner: dict[str, str] = {}
    nodes: dict[int, str] = {}  # shipment node -> where it is committed (or carried)
    carried_at: dict[int, str] = {}
    chains: list[tuple[int, ...]] = []
    for j, robot in enumerate(request.robots):
        chain = []
        for k, shipment_id in enumerate(robot.carrying):
            pointer = f"/robots/{j}/carrying/{k}"
            s = shipment_index.get(shipment_id)
            if s is None:
                what = " (it is a task)" if shipment_id in index else ""
                errors.append(
                    field_error(
                        pointer, f"no shipment has id {shipment_id!r}{what}", "unknown_shipment"
                    )
                )
                continue
            if s in carried_at:
                errors.append(
                    field_error(
                        pointer,
                        f"shipment {shipment_id!r} is already carried at {carried_at[s]}",
                        "carried_twice",
                    )
                )
                continue
            carried_at[s] = nodes[num_tasks + 2 * s] = pointer
            chain.append(num_tasks + 2 * s)
        for k, item in enumerate(robot.committed):
            pointer = f"/robots/{j}/committed/{k}"
            if isinstance(item, StepRef) and item.type != "task":
                node = _committed_stop(item, shipment_index, index, carried_at, num_tasks)
                if isinstance(node, dict):
                    errors.append({**node, "pointer": pointer})
                    continue
                if node in nodes:
                    errors.append(
                        field_error(
                            pointer,
                            f"the {item.type} of shipment {item.id!r} is already committed at "
                            f"{nodes[node]}",
                            "committed_twice",
                        )
                    )
                    continue
                nodes[node] = pointer
                chain.append(node)
                continue
            task_id = item if isinstance(item, str) else item.id
            if task_id not in index and task_id in shipment_index:
                errors.append(
                    field_error(
                        pointer,
                        f"{task_id!r} is a shipment: commit its steps, "
                        f'{{"type": "pickup" | "delivery", "id": {json.dumps(task_id)}}}',
                        "committed_shipment",
                    )
                )
                continue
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


def _committed_stop(
    item: StepRef,
    shipment_index: dict[str, int],
    task_index: dict[str, int],
    carried_at: dict[int, str],
    num_tasks: int,
) -> int | dict[str, str]:
    """The node of a committed pickup or delivery step, or the error (without its pointer)."""
    s = shipment_index.get(item.id)
    if s is None:
        what = " (it is a task: commit it by its id)" if item.id in task_index else ""
        return field_error("", f"no shipment has id {item.id!r}{what}", "unknown_shipment")
    if item.type == "pickup" and s in carried_at:
        return field_error(
            "",
            f"shipment {item.id!r} is carried ({carried_at[s]}): its pickup is done",
            "carried_pickup_committed",
        )
    return num_tasks + 2 * s + (1 if item.type == "delivery" else 0)


def _stop_nodes(request: AllocateRequest, item: str | StepRef) -> tuple[list[int] | None, str]:
    """The nodes a ``previous_routes`` entry names (None: not in the request) and the warning
    code for an unknown one: a task, a whole shipment (pickup then delivery), or one stop."""
    num_tasks = len(request.tasks)
    if isinstance(item, StepRef) and item.type != "task":
        for s, shipment in enumerate(request.shipments):
            if shipment.id == item.id:
                return [num_tasks + 2 * s + (1 if item.type == "delivery" else 0)], ""
        return None, "unknown_shipment"
    identifier = item if isinstance(item, str) else item.id
    for k, task in enumerate(request.tasks):
        if task.id == identifier:
            return [k], ""
    for s, shipment in enumerate(request.shipments):
        if shipment.id == identifier and not (isinstance(item, StepRef)):
            return [num_tasks + 2 * s, num_tasks + 2 * s + 1], ""
    return None, "unknown_task"


def _previous_nodes(
    request: AllocateRequest,
) -> tuple[list[tuple[int, list[int]]], list[dict[str, str]]]:
    """``([(robot, nodes in order)], warnings)`` of ``previous_routes``: ids no longer in the
    request are skipped with a warning; a node in two previous routes keeps the first; a
    shipment named by one stop gets its other stop beside it (pickup first)."""
    robots = {robot.id: j for j, robot in enumerate(request.robots)}
    num_tasks = len(request.tasks)
    taken: set[int] = set()
    routes: list[tuple[int, list[int]]] = []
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
        sequence: list[int] = []
        for k, item in enumerate(route.task_ids):
            found, code = _stop_nodes(request, item)
            if found is None:
                identifier = item if isinstance(item, str) else item.id
                what = "task" if code == "unknown_task" else "shipment"
                warnings.append(
                    {
                        "code": code,
                        "pointer": f"/previous_routes/{r}/task_ids/{k}",
                        "detail": f"no {what} has id {identifier!r} (finished?): skipped",
                    }
                )
                continue
            sequence.extend(node for node in found if node not in taken)
            taken.update(found)
        for node in list(sequence):  # the other stop of a shipment named by one
            if node >= num_tasks:
                other = node + 1 if (node - num_tasks) % 2 == 0 else node - 1
                if other not in taken:
                    taken.add(other)
                    place = sequence.index(node)
                    sequence.insert(place + 1 if other > node else place, other)
        routes.append((robots[route.robot_id], sequence))
    return routes, warnings


def previous_plan(request: AllocateRequest) -> tuple[np.ndarray, list[dict[str, str]]]:
    """``(previous robot per node (-1: none), warnings)`` from ``previous_routes`` over the
    nodes of ``node_request`` (a shipment's robot on its pickup node only, so that moving it
    counts once): ids no longer in the request are skipped with a warning; a task or shipment
    in two previous routes keeps the first."""
    num_tasks = len(request.tasks)
    previous = np.full(num_tasks + 2 * len(request.shipments), -1, dtype=np.int64)
    routes, warnings = _previous_nodes(request)
    for robot, sequence in routes:
        for node in sequence:
            if node < num_tasks or (node - num_tasks) % 2 == 0:
                previous[node] = robot
    return previous, warnings


def previous_routes(request: AllocateRequest) -> tuple[tuple[int, ...], ...]:
    """Per robot, its previous route's nodes still in the request, in order (() for none)."""
    if not request.previous_routes:
        return ()
    routes: list[list[int]] = [[] for _ in request.robots]
    for robot, sequence in _previous_nodes(request)[0]:
        routes[robot].extend(sequence)
    return tuple(tuple(r) for r in routes) if any(routes) else ()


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
    """The core problem of a request (shipments as node pairs after the tasks), or a 422
    listing what is wrong, each at its pointer into the request."""
    num_tasks = len(request.tasks)
    try:
        return _to_problem(request)
    except ApiError as exc:
        if request.shipments and exc.status == 422:
            raise _with_shipment_pointers(exc, num_tasks) from exc
        raise


def _to_problem(request: AllocateRequest) -> Problem:
    nodes = node_request(request)
    errors = _duplicates(("robots", [r.id for r in request.robots]))
    errors += _duplicates(
        ("tasks", [t.id for t in request.tasks]), ("shipments", [s.id for s in request.shipments])
    )
    if request.matrices is None:
        errors += check_no_indices(nodes)
    errors += check_fleet_fields(nodes)
    errors += check_loads(request)
    if errors:
        raise invalid_input(errors)
    try:
        constraints = to_constraints(request)
        # The geometry first: the limits are checked against each robot's own start -> end
        # leg (every offending robot reported) before the core gets them.
        if nodes.matrices is not None:
            parsed = validate_matrix_request(nodes)
            problem = to_matrix_problem(nodes, parsed)
        else:
            problem = _point_problem(nodes)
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
    """``task_id``, ``code`` and ``detail`` of each left-out task or shipment
    (``core.feasibility.Unassigned`` entries over the nodes, in node order); ``kind`` too when
    the request has shipments or loads. A shipment is left out whole: its two nodes share one
    reason and make one entry."""
    robot_ids = [robot.id for robot in request.robots]
    num_tasks = len(request.tasks)
    with_kind = has_deliveries(request)

    def robot_named(match: re.Match[str]) -> str:
        index = int(match.group(1))
        return json.dumps(robot_ids[index]) if index < len(robot_ids) else match.group(0)

    entries = []
    listed: set[int] = set()
    for entry in unassigned:
        assert isinstance(entry, Unassigned)
        if entry.task < num_tasks:
            identifier, kind = request.tasks[entry.task].id, "task"
        else:
            shipment = (entry.task - num_tasks) // 2
            if shipment in listed:
                continue
            listed.add(shipment)
            identifier, kind = request.shipments[shipment].id, "shipment"
        item = {
            "task_id": identifier,
            "code": str(entry.code),
            "detail": _ROBOT_INDEX.sub(robot_named, entry.detail),
        }
        if with_kind:
            item["kind"] = kind
        entries.append(item)
    return entries


def served_items(request: AllocateRequest) -> int:
    """What the request asks to serve: its tasks and its shipments (each counted once)."""
    return len(request.tasks) + len(request.shipments)


def _reassigned(request: AllocateRequest, result: SolveResult) -> int:
    """Tasks and shipments the answer gives to another robot than ``previous_routes`` did."""
    if not request.previous_routes:
        return 0
    previous, _ = previous_plan(request)
    now = result.solution.assignment(len(previous))
    return int(((previous >= 0) & (now >= 0) & (now != previous)).sum())


def _plus(load: list[int], amounts: list[int] | None, sign: int) -> list[int]:
    return load if amounts is None else [a + sign * b for a, b in zip(load, amounts)]


def _steps(
    request: AllocateRequest,
    route: Sequence[int],
    arrivals: Sequence[float],
    starts: Sequence[float] | np.ndarray | None,
    robot: int,
    left_on_board: frozenset[int] = frozenset(),
) -> tuple[list[int], list[Step]]:
    """``(load at the start, steps)`` of one route over the nodes: every stop with its times
    and the load after it, recomputed from the request's integers. The pickups of the
    shipments the robot carries (first on its route, done at its start) are not steps:
    their amounts are in the start load. A shipment served in part (unless it is in
    ``left_on_board``: carried or picked up, its delivery unassigned), out of order or over
    the robot's capacity is a bug of the solver: ``InvalidSolutionError`` (a 500 through
    ``errors``), never an answer."""
    tasks, shipments = request.tasks, request.shipments
    num_tasks = len(tasks)
    dimensions = load_dimensions(request)
    load = [0] * dimensions
    for node in route:
        if node < num_tasks:
            load = _plus(load, tasks[node].delivery, 1)
    carried = len(request.robots[robot].carrying)
    capacity = request.robots[robot].capacity
    on_board: set[int] = set()
    for node in route[:carried]:  # ``committed_tasks`` put them first
        index = (node - num_tasks) // 2
        on_board.add(index)
        load = _plus(load, shipments[index].amount, 1)
    start_load = list(load)
    steps = []
    kind: StepType
    for position, node in enumerate(route):
        if position < carried:
            continue
        if node < num_tasks:
            task = tasks[node]
            kind, identifier = "task", task.id
            load = _plus(_plus(load, task.delivery, -1), task.pickup, 1)
        else:
            index, stop = divmod(node - num_tasks, 2)
            shipment = shipments[index]
            kind, identifier = STOP_NAMES[stop], shipment.id
            if stop == 0:
                on_board.add(index)
                load = _plus(load, shipment.amount, 1)
            else:
                if index not in on_board:
                    raise InvalidSolutionError(
                        f"shipment {shipment.id!r} is delivered before it is picked up"
                    )
                on_board.remove(index)
                load = _plus(load, shipment.amount, -1)
        arrival = float(arrivals[position])
        steps.append(
            Step(
                type=kind,
                id=identifier,
                arrival=arrival,
                service_start=arrival if starts is None else float(starts[position]),
                load=load,
            )
        )
    if on_board - left_on_board:
        first = shipments[min(on_board - left_on_board)].id
        raise InvalidSolutionError(f"shipment {first!r} is picked up but never delivered")
    limits = capacity if capacity is not None else [None] * dimensions
    for point in [start_load] + [step.load for step in steps]:
        if any(v < 0 or (c is not None and v > c) for v, c in zip(point, limits)):
            raise InvalidSolutionError(
                f"the load {point} of robot {request.robots[robot].id!r} leaves 0..capacity "
                f"{capacity}"
            )
    return start_load, steps


def to_response(
    request: AllocateRequest, result: SolveResult, model: ModelInfo, queue_ms: float
) -> AllocateResponse:
    task_ids = [task.id for task in request.tasks]
    num_tasks = len(task_ids)
    lengths = result.lengths  # on distances when given (also beside durations)
    durations = result.durations
    live = live_fleet(request)
    deliveries = has_deliveries(request)
    # shipments whose delivery is unassigned while their pickup is done (carried, committed)
    left_on_board = frozenset(
        (u.task - num_tasks) // 2
        for u in result.unassigned
        if isinstance(u, Unassigned) and u.task >= num_tasks
    )
    routes = []
    for index, robot in enumerate(request.robots):
        nodes = result.solution.routes[index]
        arrivals = [float(t) for t in result.arrival_times[index]]
        starts = result.service_starts[index] if result.service_starts else None
        # task_ids and arrival_times list the tasks only: shipment nodes are in steps
        is_task = [node < num_tasks for node in nodes]
        route = Route(
            robot_id=robot.id,
            task_ids=[task_ids[t] for t, kept in zip(nodes, is_task) if kept],
            length=float(lengths[index]),
            duration=float(durations[index]),
            arrival_times=[t for t, kept in zip(arrivals, is_task) if kept],
        )
        if live:  # set only here: a request without the new fields gets none of them
            route.start_time = _at(result.start_times, index, 0.0)
            route.end_time = _at(result.end_times, index, float(durations[index]))
            route.service_starts = (
                list(route.arrival_times)
                if starts is None
                else [float(t) for t, kept in zip(starts, is_task) if kept]
            )
            route.waiting_time = _at(result.waiting, index, 0.0)
        if deliveries:  # likewise: only a request with shipments or loads gets these
            route.start_load, route.steps = _steps(
                request, nodes, arrivals, starts, index, left_on_board
            )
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
        or any(r.time_window is not None or r.committed or r.carrying for r in request.robots)
        or any(t.time_windows is not None for t in request.tasks)
    )


def _at(values: np.ndarray, index: int, default: float) -> float:
    return float(values[index]) if len(values) > index else default
