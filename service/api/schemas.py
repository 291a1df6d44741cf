"""The HTTP contract as pydantic models (field names are what clients code against: add fields,
never rename them).

Request models are strict (no ``"1.5"`` for a number, no ``true`` for an integer) and forbid
unknown fields, so a typo such as ``time_limit`` is a 422 instead of a silently ignored option.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, StringConstraints

from ..core.objective import DEFAULT_MAKESPAN_WEIGHT
from ..core.problem import MAX_ABS_COORDINATE

#: Bounds no deployment would lift; the deployment's own caps are in ``ApiSettings``.
ABSOLUTE_MAX_TIME_LIMIT_MS = 3_600_000
ABSOLUTE_MAX_SAMPLES = 1024
ABSOLUTE_MAX_ITERATIONS = 1_000_000_000
MAX_SEED = 2**32 - 1
MAX_ID_LENGTH = 256
#: No deployment serves matrices over more locations (the served cap is a setting).
ABSOLUTE_MAX_LOCATIONS = 20_000
#: Skills: names of 1..64 characters, at most 64 per robot or task, and at most
#: ``MAX_DISTINCT_TASK_SKILLS`` different names among the tasks of one request.
MAX_SKILL_LENGTH = 64
MAX_SKILLS_PER_ITEM = 64
MAX_DISTINCT_TASK_SKILLS = 256
#: Speeds outside this range mean nothing in any unit system, and far outside it the
#: durations (travel / speed) would overflow.
MIN_SPEED = 1e-9
MAX_SPEED = 1e9
#: Service times are summed along a route: bounded like a travel cost.
MAX_SERVICE_TIME = 1e15
MAX_PRIORITY = 100
#: Times (windows, shifts) count from the plan's time 0 and are bounded like a travel cost.
MAX_TIME = 1e15
#: Windows per task at most.
MAX_WINDOWS = 32
#: Load dimensions (totes, kilograms, ...) at most, and the largest amount or capacity in one:
#: integers, so that loads add up exactly, bounded far inside float64's exact integers.
MAX_DIMENSIONS = 16
MAX_AMOUNT = 10**12


# pydantic rejects lone surrogates ("\ud800" escapes) itself, so every id can be echoed as UTF-8.
ClientId = Annotated[str, StringConstraints(min_length=1, max_length=MAX_ID_LENGTH)]
Coordinate = Annotated[
    float, Field(allow_inf_nan=False, ge=-MAX_ABS_COORDINATE, le=MAX_ABS_COORDINATE)
]
Point = Annotated[
    list[Coordinate],
    Field(min_length=2, max_length=2, description="planar [x, y], in any unit"),
]


class _Request(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid")


#: An amount or capacity in one load dimension: a non-negative integer.
Quantity = Annotated[int, Field(ge=0, le=MAX_AMOUNT)]
#: One quantity per load dimension (every list of a request has the same length).
Quantities = Annotated[list[Quantity], Field(max_length=MAX_DIMENSIONS)]


LocationIndex = Annotated[int, Field(ge=0, le=ABSOLUTE_MAX_LOCATIONS - 1)]
Skill = Annotated[str, StringConstraints(min_length=1, max_length=MAX_SKILL_LENGTH)]
#: A limit of a route: finite and > 0 (absent: no limit).
Limit = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
#: A travel cost: finite and non-negative (checked in numpy, with the offending entry's pointer,
#: so that millions of entries validate in milliseconds).
Cost = Annotated[float, Field(json_schema_extra={"minimum": 0})]
#: A time from the plan's time 0 ("now"), in the durations' time units.
Time = Annotated[float, Field(ge=0.0, le=MAX_TIME, allow_inf_nan=False)]
TimeWindow = Annotated[
    list[Time],
    Field(min_length=2, max_length=2, description="[earliest, latest], earliest <= latest"),
]


class StepRef(_Request):
    """A stop named as the answer's ``steps[]`` spell it: a task, or a shipment's pickup or
    delivery."""

    type: Literal["task", "pickup", "delivery"] = Field(
        description="a task, or a shipment's pickup or delivery"
    )
    id: ClientId = Field(description="the task's or the shipment's id")


class Robot(_Request):
    id: ClientId = Field(description="the client's id, echoed back as robot_id")
    depot: Point | None = Field(
        default=None,
        description=(
            "the robot's home: where it starts and ends unless start, end or open_tour say "
            "otherwise. Required unless start is given or the request has matrices (then "
            "optional: it places the location for the policy)"
        ),
    )
    depot_index: LocationIndex | None = Field(
        default=None,
        description=(
            "with matrices: the depot's row/column in them (required there unless start_index "
            "is given)"
        ),
    )
    start: Point | None = Field(
        default=None,
        description=(
            "where the robot starts (default: depot), e.g. where it is now; when both are given "
            "the robot starts here, the policy sees this point, and the route still ends at "
            "the depot unless end or open_tour is given"
        ),
    )
    start_index: LocationIndex | None = Field(
        default=None,
        description="with matrices: the start's row/column in them (default: depot_index)",
    )
    end: Point | None = Field(
        default=None,
        description=(
            "where the route must end (default: depot, else start), e.g. a charger; not "
            "together with open_tour"
        ),
    )
    end_index: LocationIndex | None = Field(
        default=None,
        description=(
            "with matrices: the end's row/column in them (default: depot_index, else "
            "start_index); not together with open_tour"
        ),
    )
    open_tour: bool = Field(
        default=False,
        description="the route ends at its last task: no way back is driven or counted",
    )
    speed: float = Field(
        default=1.0,
        ge=MIN_SPEED,
        le=MAX_SPEED,
        allow_inf_nan=False,
        description=(
            "distance units per time unit (> 0): every travel cost is divided by it, also a "
            "durations matrix's entries (times at speed 1)"
        ),
    )
    max_distance: Limit | None = Field(
        default=None,
        description=(
            "the route's length, start to end, may not exceed it (range of a battery); with "
            "matrices it is on distances, so not with a durations matrix alone"
        ),
    )
    max_duration: Limit | None = Field(
        default=None,
        description="the route's duration (travel / speed + service times) may not exceed it",
    )
    skills: list[Skill] = Field(
        default=[],
        max_length=MAX_SKILLS_PER_ITEM,
        description="what the robot can do; it only gets tasks whose skills it all has",
    )
    time_window: TimeWindow | None = Field(
        default=None,
        description=(
            "[earliest_start, latest_end]: the robot leaves its start not before "
            "earliest_start (e.g. when it finishes what it is doing now) and reaches its end "
            "(its last task for an open tour) by latest_end; absent: [0, infinity)"
        ),
    )
    committed: list[ClientId | StepRef] = Field(
        default=[],
        description=(
            "work already given to this robot, in order (the one it is driving to, the next "
            "one promised): task ids, or steps {type: pickup | delivery, id: shipment id}; "
            "they stay first on its route in this order. A committed delivery needs its "
            "pickup committed before it or the shipment in carrying; a committed pickup "
            "without its delivery leaves the delivery to plan on this robot"
        ),
    )
    carrying: list[ClientId] = Field(
        default=[],
        description=(
            "shipment ids this robot picked up earlier and still has on board: their amounts "
            "are on board from its start (in start_load) and their deliveries are planned on "
            "this robot (or committed)"
        ),
    )
    capacity: Quantities | None = Field(
        default=None,
        description=(
            "what the robot can carry at once, one non-negative integer per load dimension "
            "(e.g. [totes, kilograms]); the load stays within it at every point of its route. "
            "Absent: unlimited"
        ),
    )


class Task(_Request):
    id: ClientId = Field(description="the client's id, echoed back in task_ids")
    location: Point | None = Field(
        default=None, description="[x, y]; required unless the request has matrices (then optional)"
    )
    location_index: LocationIndex | None = Field(
        default=None, description="with matrices: the task's row/column in them (required there)"
    )
    service_time: float = Field(
        default=0.0,
        ge=0.0,
        le=MAX_SERVICE_TIME,
        allow_inf_nan=False,
        description="time spent at the task (time units), part of the route's duration",
    )
    skills: list[Skill] = Field(
        default=[],
        max_length=MAX_SKILLS_PER_ITEM,
        description=(
            "the robot serving it must have all of them (at most "
            f"{MAX_DISTINCT_TASK_SKILLS} different names over all tasks)"
        ),
    )
    priority: int = Field(
        default=0,
        ge=0,
        le=MAX_PRIORITY,
        description="when not every task can be served, lower priorities are left out first",
    )
    time_windows: list[TimeWindow] | None = Field(
        default=None,
        max_length=MAX_WINDOWS,
        description=(
            "when service may start: sorted, non-overlapping [earliest, latest] pairs in time "
            "units from the plan's time 0; a robot that arrives early waits; absent: always "
            f"open (at most {MAX_WINDOWS})"
        ),
    )
    delivery: Quantities | None = Field(
        default=None,
        description=(
            "amount per load dimension dropped at the task: on board from the robot's start "
            "until here. Absent: nothing"
        ),
    )
    pickup: Quantities | None = Field(
        default=None,
        description=(
            "amount per load dimension picked up at the task: on board from here to the "
            "route's end. Absent: nothing"
        ),
    )


class ShipmentStop(_Request):
    location: Point | None = Field(
        default=None,
        description="[x, y]; required unless the request has matrices (then optional)",
    )
    location_index: LocationIndex | None = Field(
        default=None, description="with matrices: the stop's row/column in them (required there)"
    )
    service_time: float = Field(
        default=0.0,
        ge=0.0,
        le=MAX_SERVICE_TIME,
        allow_inf_nan=False,
        description="time spent at the stop (loading or unloading), part of the route's duration",
    )
    time_windows: list[TimeWindow] | None = Field(
        default=None,
        max_length=MAX_WINDOWS,
        description=(
            "when service at the stop may start, as a task's time_windows; absent: always open"
        ),
    )


class Shipment(_Request):
    """Two stops served by the same robot, the pickup first: the amount is on board from the
    pickup to the delivery."""

    id: ClientId = Field(
        description="the client's id (unique over tasks and shipments), echoed back in steps"
    )
    amount: Quantities | None = Field(
        default=None,
        description=(
            "what is carried, one non-negative integer per load dimension (as many as the "
            "robots' capacity); absent: nothing in every dimension"
        ),
    )
    pickup: ShipmentStop = Field(description="where the amount is loaded")
    delivery: ShipmentStop = Field(description="where it is unloaded, later on the same route")
    skills: list[Skill] = Field(
        default=[],
        max_length=MAX_SKILLS_PER_ITEM,
        description="the robot serving both stops must have all of them",
    )
    priority: int = Field(
        default=0,
        ge=0,
        le=MAX_PRIORITY,
        description=(
            "when not everything can be served, lower priorities are left out first (a "
            "shipment always as a whole)"
        ),
    )


#: A matrix as JSON rows: at least one location, at most ``ABSOLUTE_MAX_LOCATIONS``; every row as
#: long as the number of rows (JSON Schema cannot say that; the server checks it).
MatrixRows = Annotated[
    list[Annotated[list[Cost], Field(min_length=1, max_length=ABSOLUTE_MAX_LOCATIONS)]],
    Field(min_length=1, max_length=ABSOLUTE_MAX_LOCATIONS),
]
#: Standard base64 (RFC 4648 section 4, padded), as ``matrices.decode_base64_matrix`` accepts it.
BASE64_PATTERN = r"^(?:[A-Za-z0-9+/]{4})*(?:[A-Za-z0-9+/]{2}==|[A-Za-z0-9+/]{3}=)?$"
#: A matrix as bytes: L * L little-endian IEEE 754 float64, row-major, in base64. Decoded with
#: numpy, without a Python float per entry: the compact form for large matrices. The pattern and
#: minimum length (one 8-byte entry) are checked when it is decoded, with the field's pointer.
MatrixBase64 = Annotated[
    str,
    Field(
        json_schema_extra={
            "minLength": 12,
            "pattern": BASE64_PATTERN,
            "contentEncoding": "base64",
            "contentMediaType": "application/octet-stream",
        }
    ),
]


class Matrices(_Request):
    """Travel costs between locations 0..L-1 (row = from, column = to; may be asymmetric,
    e.g. one-way aisles). Square, finite, non-negative; the diagonal is taken as 0. Each matrix
    is given as JSON rows (`distances`) or, more compactly, as base64 of L * L little-endian
    float64 values, row-major (`distances_base64`), not both."""

    distances: MatrixRows | None = Field(
        default=None, description="route lengths (and max_distance) are on this matrix"
    )
    durations: MatrixRows | None = Field(
        default=None,
        description=(
            "travel times at speed 1; when given, the objective (makespan) is on durations and "
            "route durations come from it (divided by each robot's speed)"
        ),
    )
    distances_base64: MatrixBase64 | None = Field(
        default=None,
        description=(
            "distances as base64 of L * L little-endian float64 values, row-major (entry [i][j] "
            "at byte 8 * (i * L + j)); instead of distances"
        ),
    )
    durations_base64: MatrixBase64 | None = Field(
        default=None,
        description=(
            "durations as base64 of L * L little-endian float64 values, row-major; instead of "
            "durations"
        ),
    )
    # The decoded float64 arrays by matrix name ("distances", "durations"), or the errors found
    # while decoding them: filled by ``matrices.decode_matrices`` (in the parse process for a
    # large body, which then drops the JSON rows or base64 text). Never read from the body.
    _decoded: dict[str, Any] = PrivateAttr(default_factory=dict)

    def given(self, name: str) -> bool:
        """Whether the request gives the matrix ``name`` in either form (or it was decoded)."""
        return (
            name in self._decoded
            or getattr(self, name) is not None
            or getattr(self, f"{name}_base64") is not None
        )

    @property
    def decoded(self) -> dict[str, Any]:
        return self._decoded


class ObjectiveSpec(_Request):
    makespan_weight: float = Field(
        DEFAULT_MAKESPAN_WEIGHT,
        ge=0.0,
        le=1.0,
        allow_inf_nan=False,
        description="w1 of the objective w1 * makespan + (1 - w1) * mean tour length",
    )


class AllocateOptions(_Request):
    time_limit_ms: int = Field(
        0,
        ge=0,
        le=ABSOLUTE_MAX_TIME_LIMIT_MS,
        description=(
            "0: fast path (policy + LKH). Positive: the search may refine for this long, counted "
            "from when the request was admitted. The server caps it (422 naming the cap)."
        ),
    )
    seed: int = Field(0, ge=0, le=MAX_SEED, description="seed of sampling and search")
    samples: int = Field(
        0,
        ge=0,
        le=ABSOLUTE_MAX_SAMPLES,
        description="best of this many sampled allocations on top of the greedy one",
    )
    max_iterations: int | None = Field(
        None,
        ge=0,
        le=ABSOLUTE_MAX_ITERATIONS,
        description=(
            "bound on search iterations: with it, a refined answer is reproducible whatever the "
            "load, as long as the iterations end within the time limit"
        ),
    )
    allow_unassigned: bool = Field(
        True,
        description=(
            "true: tasks no robot can serve within its limits and skills are listed in the "
            "response's unassigned; false: such a request is a 422 with code infeasible"
        ),
    )
    reassignment_cost: float = Field(
        0.0,
        ge=0.0,
        le=MAX_TIME,
        allow_inf_nan=False,
        description=(
            "time units added to the objective for every task that ends on another robot than "
            "in previous_routes, so that a re-plan does not shuffle the fleet for a "
            "negligible gain"
        ),
    )


class PreviousRoute(_Request):
    robot_id: ClientId = Field(description="a robot of the plan being executed")
    task_ids: list[ClientId | StepRef] = Field(
        description=(
            "its stops, in order: task ids, shipment ids (the whole shipment), or steps "
            "{type: pickup | delivery, id: shipment id}"
        )
    )


#: The contract's example request (also the spec's example body).
EXAMPLE_REQUEST: dict[str, Any] = {
    "robots": [{"id": "r1", "depot": [0.5, 0.5]}, {"id": "r2", "depot": [0.5, 0.5]}],
    "tasks": [
        {"id": "t1", "location": [0.1, 0.9]},
        {"id": "t2", "location": [0.7, 0.2]},
        {"id": "t3", "location": [0.9, 0.8]},
    ],
    "objective": {"makespan_weight": 0.9},
    "options": {"time_limit_ms": 0, "seed": 0},
}


#: A real fleet in the spec: a start apart from the depot, a charger as end, an open tour, speeds,
#: a range, service times, skills and a priority.
FLEET_EXAMPLE_REQUEST: dict[str, Any] = {
    "robots": [
        {
            "id": "picker",
            "depot": [0.0, 0.0],
            "start": [4.0, 2.0],
            "end": [0.0, 10.0],
            "speed": 1.2,
            "max_distance": 40.0,
            "skills": ["pick"],
        },
        {"id": "tugger", "depot": [10.0, 0.0], "open_tour": True, "skills": ["pick", "tow"]},
    ],
    "tasks": [
        {"id": "shelf-3", "location": [3.0, 7.0], "service_time": 20.0, "skills": ["pick"]},
        {"id": "cart-1", "location": [9.0, 6.0], "service_time": 5.0, "skills": ["tow"]},
        {"id": "shelf-9", "location": [6.0, 4.0], "priority": 10},
    ],
    "options": {"time_limit_ms": 0, "allow_unassigned": True},
}


class AllocateRequest(_Request):
    model_config = ConfigDict(
        strict=True, extra="forbid", json_schema_extra={"examples": [EXAMPLE_REQUEST]}
    )

    robots: list[Robot] = Field(
        min_length=1, description="the fleet; robots sharing a depot repeat its coordinates"
    )
    tasks: list[Task] = Field(description="the tasks to allocate; may be empty")
    objective: ObjectiveSpec = Field(default_factory=lambda: ObjectiveSpec.model_validate({}))
    options: AllocateOptions = Field(default_factory=lambda: AllocateOptions.model_validate({}))
    matrices: Matrices | None = Field(
        default=None,
        description=(
            "travel costs that are not straight lines; robots then give depot_index (or "
            "start_index) and tasks location_index (coordinates become optional)"
        ),
    )
    previous_routes: list[PreviousRoute] = Field(
        default=[],
        description=(
            "the plan the fleet is executing: a start for the search and the reference of "
            "options.reassignment_cost; ids no longer in the request (finished tasks, retired "
            "robots) are skipped and listed in warnings"
        ),
    )
    shipments: list[Shipment] = Field(
        default=[],
        description=(
            "pickup-and-delivery jobs: each is served whole by one robot, pickup before "
            "delivery, or listed in unassigned; may be empty"
        ),
    )


class Step(BaseModel):
    type: Literal["task", "pickup", "delivery"] = Field(
        description="a task, or a shipment's pickup or delivery"
    )
    id: str = Field(description="the task's or the shipment's id")
    arrival: float = Field(description="when the robot reaches the stop")
    service_start: float = Field(
        description="when its service starts (later than arrival when the robot waits)"
    )
    load: list[int] = Field(
        description=(
            "on board after the stop, per load dimension (empty when the request has no amounts)"
        )
    )


class Route(BaseModel):
    robot_id: str
    task_ids: list[str] = Field(
        description=(
            "visited in this order, from the robot's start to its end (both its depot unless "
            "the request gives start, end or open_tour)"
        )
    )
    length: float = Field(
        description=(
            "travel from the start through the tasks to the end (no way back for an open "
            "tour), in the request's unit (from the distances matrix when given, else the "
            "durations matrix)"
        )
    )
    duration: float = Field(
        description=(
            "travel / speed + the tasks' service times (travel from the durations matrix when "
            "given); equal to length with speed 1 and no service time"
        )
    )
    arrival_times: list[float] = Field(
        description=(
            "one per entry of task_ids: when the robot reaches the task, before the task's own "
            "service time (time 0: the plan's start, which is the route's start unless the "
            "request has windows or shifts)"
        )
    )
    start_time: float = Field(
        default=0.0,
        description=(
            "when the robot leaves its start: the latest time that still gives the earliest "
            "end (0 without windows and shifts)"
        ),
    )
    end_time: float = Field(
        default=0.0,
        description="when it reaches its end (leaves its last task for an open tour)",
    )
    service_starts: list[float] = Field(
        default=[],
        description=(
            "parallel to arrival_times: when each task's service starts (inside one of its "
            "windows; later than the arrival when the robot waits)"
        ),
    )
    waiting_time: float = Field(
        default=0.0, description="time spent waiting for windows; duration = end_time - start_time"
    )
    start_load: list[int] = Field(
        default=[],
        description=(
            "on board when the robot leaves its start (the deliveries of its tasks), per load "
            "dimension; set when the request has shipments or loads"
        ),
    )
    steps: list[Step] = Field(
        default=[],
        description=(
            "every stop in order: tasks and shipment pickups and deliveries, with times and "
            "the load after each; set when the request has shipments or loads (task_ids and "
            "arrival_times list the tasks only)"
        ),
    )


class UnassignedTask(BaseModel):
    task_id: str = Field(description="the task's id, or the shipment's (see kind)")
    code: Literal[
        "unreachable",
        "no_skilled_robot",
        "capacity_exhausted",
        "time_window",
        "shift_ended",
        "over_capacity",
    ] = Field(
        description=(
            "no_skilled_robot: no robot has all of its skills; unreachable: no skilled robot "
            "can serve it alone within its limits; time_window: no skilled robot can start it "
            "inside its windows, even leaving at the start of its shift; shift_ended: one "
            "can start it, but none can then reach its end before its shift ends; "
            "over_capacity: its amount (or a task's delivery or pickup) exceeds, in some "
            "dimension, the capacity of every robot that has its skills; "
            "capacity_exhausted: one could serve it alone, but the limits, capacities, "
            "windows and shifts leave no room once what is kept (higher priorities first) "
            "is placed"
        )
    )
    detail: str
    kind: Literal["task", "shipment"] = Field(
        default="task",
        description="what task_id names; set when the request has shipments or loads",
    )


class PlanWarning(BaseModel):
    code: Literal["unknown_task", "unknown_robot", "unknown_shipment"] = Field(
        description=(
            "unknown_task / unknown_robot / unknown_shipment: an id of previous_routes not in "
            "the request"
        )
    )
    pointer: str = Field(description="JSON pointer (RFC 6901) into the request body")
    detail: str


class Summary(BaseModel):
    makespan: float = Field(
        description=(
            "the latest route end_time (the longest route duration when every robot starts "
            "at 0 and nothing waits; equal to its length with speed 1, no service)"
        )
    )
    total_length: float
    mean_length: float = Field(description="total_length / number of robots")
    total_duration: float = Field(description="sum of the routes' durations")
    objective: float = Field(
        description=(
            "makespan_weight * makespan + (1 - w) * mean route duration (= mean_length with "
            "speed 1, no service time and no durations matrix); with windows or shifts on "
            "end times; plus reassignment_cost * reassigned"
        )
    )
    reassigned: int = Field(
        default=0, description="tasks that moved off their robot in previous_routes"
    )


class ModelInfo(BaseModel):
    model_config = ConfigDict(protected_namespaces=())

    name: str
    version: str
    sha256: str = Field(description="sha256 of the served weights")


class AnswerModel(ModelInfo):
    allocated_by: str = Field(
        description=(
            "whose allocation the served answer grew from: the model's name (the policy),"
            " 'baseline' (sweep / nearest depot, the companion on matrices, other ends and"
            " fleet rules), 'insertion' (the constraint-aware construction) or"
            " 'previous_routes'; with a time limit, the search's start that ranked first"
        )
    )


class ComputingTimes(BaseModel):
    inference_ms: float = Field(description="allocation by the policy")
    routing_ms: float = Field(description="one TSP per robot")
    search_ms: float = Field(description="refinement (0 on the fast path)")
    total_ms: float = Field(description="the solve, from allocation to validated solution")
    queue_ms: float = Field(0.0, description="waiting for a free solver before the solve began")


class SearchStatistics(BaseModel):
    iterations: int = Field(description="ruin-and-recreate iterations of the request's search")
    improvements: int = Field(description="new best answers those iterations found")
    search_seconds: float = Field(description="the search's own wall time")
    ms_per_iteration: float | None = Field(
        description="search_seconds / iterations in ms (null with no iteration)"
    )
    lkh_calls: int = Field(description="routes re-ordered by LKH during the search")
    helpers: int = Field(description="helper searches on idle cores that answered in time")
    helper_won: bool = Field(description="the answer is a helper's (its statistics above)")


class AllocateResponse(BaseModel):
    model_config = ConfigDict(
        protected_namespaces=(),
        json_schema_extra={
            "examples": [
                {
                    "routes": [
                        {
                            "robot_id": "r1",
                            "task_ids": ["t1", "t2"],
                            "length": 1.848,
                            "duration": 1.848,
                            "arrival_times": [0.566, 1.488],
                        },
                        {
                            "robot_id": "r2",
                            "task_ids": ["t3"],
                            "length": 1.0,
                            "duration": 1.0,
                            "arrival_times": [0.5],
                        },
                    ],
                    "unassigned": [],
                    "summary": {
                        "makespan": 1.848,
                        "total_length": 2.848,
                        "mean_length": 1.424,
                        "total_duration": 2.848,
                        "objective": 1.806,
                    },
                    "model": {
                        "name": "gnpn",
                        "version": "1",
                        "sha256": "5f1c...",
                        "allocated_by": "gnpn",
                    },
                    "computing_times": {
                        "inference_ms": 0.9,
                        "routing_ms": 0.1,
                        "search_ms": 0.0,
                        "total_ms": 1.1,
                        "queue_ms": 0.0,
                    },
                }
            ]
        },
    )

    routes: list[Route] = Field(description="one per robot, in request order")
    unassigned: list[UnassignedTask] = Field(
        description=(
            "the tasks no route serves, each with its reason (empty when every task is served)"
        )
    )
    summary: Summary
    model: AnswerModel
    computing_times: ComputingTimes
    search_stats: SearchStatistics | None = Field(
        None, description="what the time-limited search did (null on the fast path)"
    )
    warnings: list[PlanWarning] = Field(
        default=[], description="what was skipped without failing the request, with pointers"
    )


class FieldError(BaseModel):
    pointer: str = Field(description="JSON pointer (RFC 6901) into the request body")
    detail: str
    code: str = Field(description="machine-readable reason, e.g. missing, finite_number")


class ProblemDetails(BaseModel):
    """RFC 9457 problem details, with a stable machine-readable ``code``."""

    model_config = ConfigDict(extra="allow")

    type: str = "about:blank"
    title: str
    status: int
    detail: str
    code: str = Field(description="stable machine-readable error code")
    request_id: str | None = None
    errors: list[FieldError] | None = Field(
        None, description="for invalid input: the offending fields (at most 100)"
    )
    errors_truncated: int | None = Field(
        None, ge=1, description="for invalid input: how many more errors were not listed"
    )
    limit: int | None = Field(None, description="for a limit that was exceeded: its value")
    unassigned: list[UnassignedTask] | None = Field(
        None,
        description=(
            "for code infeasible (options.allow_unassigned false): every task that could not "
            "be served, with its reason"
        ),
    )


class Health(BaseModel):
    status: Literal["ok"] = "ok"


class Readiness(BaseModel):
    model_config = ConfigDict(protected_namespaces=())

    status: Literal["ready"] = "ready"
    model: ModelInfo


class ServedModel(BaseModel):
    name: str
    version: str
    sha256: str
    card: dict[str, Any] = Field(
        description="the checkpoint's model card: architecture, training, evaluation"
    )


class ModelsResponse(BaseModel):
    models: list[ServedModel]
