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


LocationIndex = Annotated[int, Field(ge=0, le=ABSOLUTE_MAX_LOCATIONS - 1)]
#: A travel cost: finite and non-negative (checked in numpy, with the offending entry's pointer,
#: so that millions of entries validate in milliseconds).
Cost = Annotated[float, Field(json_schema_extra={"minimum": 0})]


class Robot(_Request):
    id: ClientId = Field(description="the client's id, echoed back as robot_id")
    depot: Point | None = Field(
        default=None,
        description=(
            "where the robot starts and ends its tour; required unless the request has "
            "matrices (then optional: it places the location for the policy)"
        ),
    )
    depot_index: LocationIndex | None = Field(
        default=None, description="with matrices: the depot's row/column in them (required there)"
    )


class Task(_Request):
    id: ClientId = Field(description="the client's id, echoed back in task_ids")
    location: Point | None = Field(
        default=None, description="[x, y]; required unless the request has matrices (then optional)"
    )
    location_index: LocationIndex | None = Field(
        default=None, description="with matrices: the task's row/column in them (required there)"
    )


class Matrices(_Request):
    """Travel costs between locations 0..L-1 (row = from, column = to; may be asymmetric,
    e.g. one-way aisles). Square, finite, non-negative; the diagonal is taken as 0."""

    distances: list[list[Cost]] | None = Field(
        default=None, description="route lengths come from this matrix"
    )
    durations: list[list[Cost]] | None = Field(
        default=None,
        description=(
            "travel times; when given, the objective (makespan) is on durations and route "
            "durations come from it"
        ),
    )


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
    #: Set by ``mapping.to_problem`` on a request with both matrices: the distances array, for
    #: the lengths reported while the objective runs on durations.
    _report_distances: Any = PrivateAttr(default=None)
    matrices: Matrices | None = Field(
        default=None,
        description=(
            "travel costs that are not straight lines; robots then give depot_index and tasks "
            "location_index (coordinates become optional)"
        ),
    )


class Route(BaseModel):
    robot_id: str
    task_ids: list[str] = Field(
        description="visited in this order, starting and ending at the robot's depot"
    )
    length: float = Field(
        description=(
            "closed tour length, in the request's unit (from the distances matrix when given, "
            "else the durations matrix)"
        )
    )
    duration: float = Field(
        description=(
            "travel time of the tour: from the durations matrix when given, else equal to "
            "length (speed 1)"
        )
    )


class Summary(BaseModel):
    makespan: float = Field(
        description="the longest route: its duration (equal to its length without durations)"
    )
    total_length: float
    mean_length: float = Field(description="total_length / number of robots")
    total_duration: float = Field(description="sum of the routes' durations")
    objective: float = Field(
        description=(
            "makespan_weight * makespan + (1 - w) * mean route duration (= mean_length without "
            "durations)"
        )
    )


class ModelInfo(BaseModel):
    model_config = ConfigDict(protected_namespaces=())

    name: str
    version: str
    sha256: str = Field(description="sha256 of the served weights")


class ComputingTimes(BaseModel):
    inference_ms: float = Field(description="allocation by the policy")
    routing_ms: float = Field(description="one TSP per robot")
    search_ms: float = Field(description="refinement (0 on the fast path)")
    total_ms: float = Field(description="the solve, from allocation to validated solution")
    queue_ms: float = Field(0.0, description="waiting for a free solver before the solve began")


class AllocateResponse(BaseModel):
    model_config = ConfigDict(
        protected_namespaces=(),
        json_schema_extra={
            "examples": [
                {
                    "routes": [
                        {"robot_id": "r1", "task_ids": ["t1"], "length": 0.894, "duration": 0.894},
                        {
                            "robot_id": "r2",
                            "task_ids": ["t2", "t3"],
                            "length": 1.335,
                            "duration": 1.335,
                        },
                    ],
                    "summary": {
                        "makespan": 1.335,
                        "total_length": 2.229,
                        "mean_length": 1.115,
                        "total_duration": 2.229,
                        "objective": 1.313,
                    },
                    "model": {"name": "gnpn", "version": "1", "sha256": "5f1c..."},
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
    summary: Summary
    model: ModelInfo
    computing_times: ComputingTimes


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
