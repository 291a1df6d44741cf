"""The committed OpenAPI spec: no drift from the app, every status declared, problem+json."""

from __future__ import annotations

import json

import pytest

from service.api import create_app
from service.api.cli import spec_json

from .helpers import REPO, TestClient

SPEC_PATH = REPO / "openapi" / "openapi.json"


@pytest.fixture(scope="module")
def spec() -> dict:
    return json.loads(SPEC_PATH.read_text())


def test_committed_spec_matches_the_app(spec):
    """openapi/openapi.json is exactly what the app serves (regenerate with `make openapi`)."""
    assert spec == create_app().openapi(), "openapi/openapi.json drifted: run `make openapi`"
    assert SPEC_PATH.read_text() == spec_json(), "run `make openapi` (formatting differs)"


def _caps(spec: dict) -> dict:
    schemas = spec["components"]["schemas"]
    request, options = schemas["AllocateRequest"], schemas["AllocateOptions"]
    return {
        "tasks": request["properties"]["tasks"].get("maxItems"),
        "robots": request["properties"]["robots"].get("maxItems"),
        "time_limit_ms": options["properties"]["time_limit_ms"]["maximum"],
        "samples": options["properties"]["samples"]["maximum"],
    }


def test_the_served_spec_carries_the_deployments_caps(make_settings, spec):
    """/openapi.json states the configured caps; the committed spec states the defaults, and
    the API key setting does not change the spec."""
    settings = make_settings(
        max_tasks=3, max_robots=2, max_time_limit_ms=1, max_samples=4, api_key="k"
    )
    with TestClient(create_app(settings)) as client:
        served = client.get("/openapi.json").json()
    assert _caps(served) == {"tasks": 3, "robots": 2, "time_limit_ms": 1, "samples": 4}
    assert _caps(spec) == {"tasks": 5000, "robots": 500, "time_limit_ms": 30000, "samples": 16}
    unkeyed = create_app(
        make_settings(max_tasks=3, max_robots=2, max_time_limit_ms=1, max_samples=4)
    )
    assert unkeyed.openapi() == served


EXPECTED_STATUSES = {
    ("/allocate", "post"): ("allocate", {"200", "400", "401", "413", "415", "422", "500", "503"}),
    ("/healthz", "get"): ("health", {"200"}),
    ("/readyz", "get"): ("readiness", {"200", "503"}),
    ("/models", "get"): ("listModels", {"200", "401", "503"}),
    ("/metrics", "get"): ("metrics", {"200"}),
    ("/jobs", "post"): (
        "submitJob",
        {"200", "202", "400", "401", "409", "413", "415", "422", "503"},
    ),
    ("/jobs", "get"): ("listJobs", {"200", "401", "422", "503"}),
    ("/jobs/{job_id}", "get"): ("getJob", {"200", "401", "404", "422", "503"}),
    ("/jobs/{job_id}", "delete"): ("cancelJob", {"200", "401", "404", "422", "503"}),
}


def test_every_operation_and_status_is_declared(spec):
    """Explicit operationIds, and every status each route can answer is in the spec."""
    found = {
        (path, method): (operation["operationId"], set(operation["responses"]))
        for path, operations in spec["paths"].items()
        for method, operation in operations.items()
    }
    assert found == EXPECTED_STATUSES


def test_errors_are_declared_as_problem_json(spec):
    """Every 4xx/5xx response is application/problem+json with the ProblemDetails schema."""
    for operations in spec["paths"].values():
        for operation in operations.values():
            for status, response in operation["responses"].items():
                if int(status) >= 400:
                    assert set(response["content"]) == {"application/problem+json"}
                    schema = response["content"]["application/problem+json"]["schema"]
                    assert schema == {"$ref": "#/components/schemas/ProblemDetails"}
                    assert response["description"]
    problem = spec["components"]["schemas"]["ProblemDetails"]
    assert {"type", "title", "status", "detail", "code"} <= set(problem["required"]) | {"type"}
    assert "errors" in problem["properties"]


def test_contract_field_names_are_in_the_spec(spec):
    """The field names clients code against (docs/architecture.md) are all there."""
    schemas = spec["components"]["schemas"]
    props = {name: set(schema.get("properties", {})) for name, schema in schemas.items()}
    assert {"robots", "tasks", "objective", "options"} <= props["AllocateRequest"]
    assert {"id", "depot"} <= props["Robot"] and {"id", "location"} <= props["Task"]
    assert {"start", "end", "open_tour", "speed", "max_distance", "max_duration", "skills"} <= (
        props["Robot"]
    )
    assert {"start_index", "end_index"} <= props["Robot"]
    assert {"service_time", "skills", "priority"} <= props["Task"]
    assert {"time_limit_ms", "seed", "allow_unassigned"} <= props["AllocateOptions"]
    assert props["ObjectiveSpec"] == {"makespan_weight"}
    assert {"routes", "unassigned", "summary", "model", "computing_times"} <= (
        props["AllocateResponse"]
    )
    assert {"robot_id", "task_ids", "length", "duration", "arrival_times"} <= props["Route"]
    assert props["UnassignedTask"] == {"task_id", "code", "detail", "kind"}
    assert {"capacity"} <= props["Robot"] and {"delivery", "pickup"} <= props["Task"]
    assert "shipments" in props["AllocateRequest"]
    assert {"id", "amount", "pickup", "delivery", "skills", "priority"} == props["Shipment"]
    assert {"location", "location_index", "service_time", "time_windows"} == (props["ShipmentStop"])
    assert {"steps", "start_load"} <= props["Route"]
    assert props["Step"] == {"type", "id", "arrival", "service_start", "load"}
    assert "unassigned" in props["ProblemDetails"]
    assert {"makespan", "total_length", "mean_length", "objective"} <= props["Summary"]
    assert {"name", "version", "sha256"} <= props["ModelInfo"]
    assert {"inference_ms", "routing_ms", "search_ms", "total_ms"} <= props["ComputingTimes"]


def test_allocate_has_an_example_and_bearer_auth(spec):
    """The request body carries the contract's example; protected routes declare Bearer auth."""
    operation = spec["paths"]["/allocate"]["post"]
    examples = operation["requestBody"]["content"]["application/json"]["examples"]
    assert examples["two robots, one depot"]["value"]["robots"][0] == {
        "id": "r1",
        "depot": [0.5, 0.5],
    }
    # {}: a deployment without GNPN_API_KEY needs no auth at all.
    assert operation["security"] == [{"HTTPBearer": []}, {}]
    assert spec["paths"]["/models"]["get"]["security"] == [{"HTTPBearer": []}, {}]
    assert "security" not in spec["paths"]["/healthz"]["get"]
    assert spec["components"]["securitySchemes"]["HTTPBearer"]["scheme"] == "bearer"


def test_fleet_fields_state_their_bounds_and_defaults(spec):
    """The new fields' ranges and defaults are in the spec, so a generated client knows them:
    speed in [1e-9, 1e9] (default 1), limits > 0, service_time >= 0, priority 0..100, skill
    names of 1..64 characters, at most 64 per item; every unassigned code is enumerated."""
    schemas = spec["components"]["schemas"]
    robot, task = schemas["Robot"]["properties"], schemas["Task"]["properties"]
    assert (robot["speed"]["minimum"], robot["speed"]["maximum"], robot["speed"]["default"]) == (
        1e-9,
        1e9,
        1.0,
    )
    assert robot["max_distance"]["anyOf"][0]["exclusiveMinimum"] == 0.0
    assert robot["open_tour"]["default"] is False
    assert (task["service_time"]["minimum"], task["service_time"]["default"]) == (0.0, 0.0)
    assert (task["priority"]["minimum"], task["priority"]["maximum"]) == (0, 100)
    assert task["skills"]["maxItems"] == 64
    assert task["skills"]["items"] == {"type": "string", "minLength": 1, "maxLength": 64}
    codes = schemas["UnassignedTask"]["properties"]["code"]["enum"]
    assert sorted(codes) == [
        "capacity_exhausted",
        "no_skilled_robot",
        "over_capacity",
        "shift_ended",
        "time_window",
        "unreachable",
    ]
    assert set(schemas["AllocateResponse"]["required"]) >= {"routes", "unassigned", "summary"}
    assert set(schemas["Route"]["required"]) >= {"duration", "arrival_times"}
    # loads are non-negative integers, at most 16 dimensions; a step's type is enumerated
    capacity = robot["capacity"]["anyOf"][0]
    assert capacity["maxItems"] == 16 and capacity["items"]["type"] == "integer"
    assert capacity["items"]["minimum"] == 0
    amount = schemas["Shipment"]["properties"]["amount"]["anyOf"][0]
    assert amount["items"]["minimum"] == 0
    assert schemas["Step"]["properties"]["type"]["enum"] == ["task", "pickup", "delivery"]
    assert schemas["UnassignedTask"]["properties"]["kind"]["enum"] == ["task", "shipment"]
