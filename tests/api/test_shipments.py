"""POST /allocate with deliveries: shipments (pickup then delivery on one route), capacities
and task amounts; every bad input a 422 at its pointer; answers with steps and loads."""

from __future__ import annotations

import copy
from collections.abc import Callable

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.api import create_app
from service.api.mapping import shipment_pointer
from service.api.settings import ApiSettings

from .helpers import TestClient, assert_problem, assert_valid_delivery_answer, has_deliveries


@pytest.fixture(scope="module")
def deliveries_client(model_dir):
    settings = ApiSettings(
        model_path=model_dir,
        isolate_routing=False,
        # room for limits that are never reached (max_iterations ends those searches)
        max_time_limit_ms=300_000,
        search_workers=0,
    )
    with TestClient(create_app(settings), raise_server_exceptions=False) as client:
        yield client


def _shipment(k: int, amount: list[int] | None = None) -> dict:
    shipment: dict = {
        "id": f"s{k}",
        "pickup": {"location": [float(k), 1.0], "service_time": 0.5},
        "delivery": {"location": [float(k), 6.0], "service_time": 0.5},
    }
    if amount is not None:
        shipment["amount"] = amount
    return shipment


def _body(shipments: int = 6, capacity: list[int] | None = None) -> dict:
    """Two robots at the origin, two plain tasks, ``shipments`` shipments of one tote each."""
    robots = [{"id": "a", "depot": [0.0, 0.0]}, {"id": "b", "depot": [0.0, 0.0]}]
    if capacity is not None:
        for robot in robots:
            robot["capacity"] = capacity
    return {
        "robots": robots,
        "tasks": [{"id": "t0", "location": [2.0, 2.0]}, {"id": "t1", "location": [4.0, 3.0]}],
        "shipments": [_shipment(k, [1, 2]) for k in range(shipments)],
    }


def _matrix_body() -> dict:
    """One robot at location 0 of a four-location matrix, one shipment from 1 to 2."""
    rows = [[0.0, 1.0, 2.0, 3.0], [1.0, 0.0, 1.0, 2.0], [2.0, 1.0, 0.0, 1.0], [3.0, 2.0, 1.0, 0.0]]
    return {
        "robots": [{"id": "r", "depot_index": 0, "capacity": [1]}],
        "tasks": [{"id": "t", "location_index": 3}],
        "shipments": [
            {
                "id": "s",
                "amount": [1],
                "pickup": {"location_index": 1},
                "delivery": {"location_index": 2},
            }
        ],
        "matrices": {"distances": rows},
    }


def _mutated(body: dict, mutate: Callable[[dict], object]) -> dict:
    body = copy.deepcopy(body)
    mutate(body)
    return body


BAD_INPUTS = [
    # a dimension count differing from the robots' capacities
    (
        lambda b: b["shipments"][4].update(amount=[1]),
        "/shipments/4/amount",
        "dimension_mismatch",
    ),
    (
        lambda b: b["robots"][1].update(capacity=[3, 3, 3]),
        "/robots/1/capacity",
        "dimension_mismatch",
    ),
    (lambda b: b["tasks"][1].update(delivery=[1]), "/tasks/1/delivery", "dimension_mismatch"),
    (lambda b: b["tasks"][0].update(pickup=[1, 1, 1]), "/tasks/0/pickup", "dimension_mismatch"),
    # negative amounts and capacities
    (
        lambda b: b["shipments"][0].update(amount=[1, -2]),
        "/shipments/0/amount/1",
        "greater_than_equal",
    ),
    (
        lambda b: b["robots"][0].update(capacity=[-1, 3]),
        "/robots/0/capacity/0",
        "greater_than_equal",
    ),
    (
        lambda b: b["tasks"][0].update(delivery=[0, -1]),
        "/tasks/0/delivery/1",
        "greater_than_equal",
    ),
    # not integers
    (lambda b: b["shipments"][2].update(amount=[1, 1.5]), "/shipments/2/amount/1", "int_type"),
    # duplicate ids: across tasks and shipments, and between shipments
    (lambda b: b["shipments"][1].update(id="t0"), "/shipments/1/id", "duplicate_id"),
    (lambda b: b["shipments"][3].update(id="s0"), "/shipments/3/id", "duplicate_id"),
    # a stop without a location
    (
        lambda b: b["shipments"][2]["delivery"].pop("location"),
        "/shipments/2/delivery/location",
        "missing",
    ),
    (lambda b: b["shipments"][0].pop("pickup"), "/shipments/0/pickup", "missing"),
    (
        lambda b: b["shipments"][5]["pickup"].update(location_index=3),
        "/shipments/5/pickup/location_index",
        "index_without_matrices",
    ),
    # stop fields: an unknown one, a negative service time
    (
        lambda b: b["shipments"][0]["pickup"].update(amount=[1, 1]),
        "/shipments/0/pickup/amount",
        "extra_forbidden",
    ),
    (
        lambda b: b["shipments"][1]["delivery"].update(service_time=-1.0),
        "/shipments/1/delivery/service_time",
        "greater_than_equal",
    ),
    # a stop's windows out of order: the core's check, at the stop's own pointer
    (
        lambda b: b["shipments"][1]["pickup"].update(time_windows=[[5.0, 6.0], [1.0, 2.0]]),
        "/shipments/1/pickup/time_windows/1",
        "invalid_problem",
    ),
    # a shipment cannot be committed (only tasks are)
    (lambda b: b["robots"][0].update(committed=["s2"]), "/robots/0/committed/0", None),
]


@pytest.mark.parametrize("mutate, pointer, code", BAD_INPUTS)
def test_bad_inputs_are_422s_at_their_pointer(deliveries_client, mutate, pointer, code):
    """Dimension counts that differ, negative or fractional amounts and capacities, duplicate
    ids over tasks and shipments, a stop without a location (or with an index but no
    matrices), unknown stop fields, a committed shipment: each a 422 naming the field."""
    body = _mutated(_body(capacity=[2, 4]), mutate)
    response = deliveries_client.post("/allocate", json=body)
    problem = assert_problem(response, 422, "invalid_input")
    found = {e["pointer"]: e["code"] for e in problem["errors"]}
    assert pointer in found, problem["errors"]
    if code is not None:
        assert found[pointer] == code
    assert problem["detail"].startswith(problem["errors"][0]["pointer"])


MATRIX_BAD_INPUTS = [
    (
        lambda b: b["shipments"][0]["pickup"].pop("location_index"),
        "/shipments/0/pickup/location_index",
        "missing",
    ),
    (
        lambda b: b["shipments"][0]["delivery"].update(location_index=4),
        "/shipments/0/delivery/location_index",
        "out_of_range",
    ),
    (
        lambda b: b["shipments"][0].update(amount=[1, 0]),
        "/shipments/0/amount",
        "dimension_mismatch",
    ),
]


@pytest.mark.parametrize("mutate, pointer, code", MATRIX_BAD_INPUTS)
def test_bad_matrix_stops_are_422s_at_their_pointer(deliveries_client, mutate, pointer, code):
    """With matrices: a stop without location_index, one outside the matrices, an amount
    with another dimension count than the capacity: 422 at the shipment's own pointer."""
    response = deliveries_client.post("/allocate", json=_mutated(_matrix_body(), mutate))
    problem = assert_problem(response, 422, "invalid_input")
    assert {e["pointer"]: e["code"] for e in problem["errors"]}.get(pointer) == code, problem


def test_the_stop_count_is_held_against_the_task_limit(make_client):
    """A shipment counts as two tasks against the server's max_tasks: 413 too_many_tasks."""
    with make_client(max_tasks=13) as client:
        response = client.post("/allocate", json=_body(shipments=6))
        problem = assert_problem(response, 413, "too_many_tasks")
        assert problem["limit"] == 13 and "14 tasks and shipment stops" in problem["detail"]


@pytest.mark.parametrize(
    "node_pointer, request_pointer",
    [
        ("/tasks/1/location", "/tasks/1/location"),
        ("/tasks/2/location", "/shipments/0/pickup/location"),
        ("/tasks/5/location_index", "/shipments/1/delivery/location_index"),
        ("/tasks/4/time_windows/0/1", "/shipments/1/pickup/time_windows/0/1"),
        ("/tasks/3/skills/2", "/shipments/0/skills/2"),
        ("/tasks/3/priority", "/shipments/0/priority"),
        ("/tasks/3", "/shipments/0/delivery"),
        ("/robots/0/depot", "/robots/0/depot"),
    ],
)
def test_node_pointers_name_the_shipments_own_fields(node_pointer, request_pointer):
    """With two tasks, node 2 is shipment 0's pickup and node 5 shipment 1's delivery; skills
    and priority are the shipment's, not a stop's."""
    assert shipment_pointer(node_pointer, 2) == request_pointer


# ---------------------------------------------------------------- answers


NEVER_REACHED_MS = 300_000
SOLVES = [{}, {"time_limit_ms": NEVER_REACHED_MS, "max_iterations": 20}]


@pytest.mark.parametrize("options", SOLVES)
def test_shipments_and_capacities_are_kept(deliveries_client, options):
    """Fast path and search (fixed iterations): with room for two shipments at a time, every
    shipment is served whole, pickup first, and the load never leaves the capacity."""
    body = _body(shipments=8, capacity=[2, 4])
    body["tasks"][0]["delivery"] = [1, 0]
    body["tasks"][1]["pickup"] = [0, 1]
    body["options"] = {"seed": 0, **options}
    response = deliveries_client.post("/allocate", json=body)
    assert response.status_code == 200, response.text
    answer = response.json()
    assert_valid_delivery_answer(body, answer)
    assert answer["unassigned"] == []
    assert answer["summary"]["makespan"] == pytest.approx(
        max(r["duration"] for r in answer["routes"])
    )


def test_one_tote_at_a_time_alternates_pickups_and_deliveries(deliveries_client):
    """Capacity 1 with three one-tote shipments on one robot: each pickup is followed by its
    own delivery before the next pickup."""
    body = _body(shipments=3, capacity=[1])
    body["robots"] = body["robots"][:1]
    for shipment in body["shipments"]:
        shipment["amount"] = [1]
    answer = deliveries_client.post("/allocate", json=body).json()
    assert_valid_delivery_answer(body, answer)
    steps = [(s["type"], s["id"]) for s in answer["routes"][0]["steps"] if s["type"] != "task"]
    assert len(steps) == 6
    for k in range(0, 6, 2):
        assert steps[k][0] == "pickup" and steps[k + 1] == ("delivery", steps[k][1])
    assert max(max(s["load"]) for s in answer["routes"][0]["steps"]) == 1


def test_shipments_with_windows_skills_priorities_on_matrices(deliveries_client):
    """A matrix request: a shipment with a delivery window and a skill only robot r has, and
    a priority; it is served by r, inside its window, and the route's length is the matrix's."""
    body = _matrix_body()
    body["robots"].append({"id": "q", "depot_index": 3, "capacity": [1]})
    body["robots"][0]["skills"] = ["cold"]
    body["shipments"][0].update(skills=["cold"], priority=5)
    body["shipments"][0]["delivery"]["time_windows"] = [[0.0, 50.0]]
    answer = deliveries_client.post("/allocate", json=body).json()
    assert_valid_delivery_answer(body, answer)
    route = next(r for r in answer["routes"] if r["robot_id"] == "r")
    steps = route["steps"]
    assert [s["type"] for s in steps if s["id"] == "s"] == ["pickup", "delivery"]
    delivery = next(s for s in steps if s["type"] == "delivery")
    assert delivery["service_start"] <= 50.0
    rows = body["matrices"]["distances"]
    where = {"t": 3}
    stops = [
        where.get(s["id"]) if s["type"] == "task" else 1 if s["type"] == "pickup" else 2
        for s in steps
    ]
    path = [0, *stops, 0]
    assert route["length"] == pytest.approx(sum(rows[a][b] for a, b in zip(path, path[1:])))


def test_a_request_without_the_new_fields_is_answered_as_before(deliveries_client):
    """No shipments, capacities or amounts: no steps, no start_load, no kind (answers as
    before those fields existed)."""
    body = _body(shipments=0)
    del body["shipments"]
    body["tasks"].append({"id": "far", "location": [1.0, 1.0], "skills": ["weld"]})
    answer = deliveries_client.post("/allocate", json=body).json()
    for route in answer["routes"]:
        assert set(route) == {"robot_id", "task_ids", "length", "duration", "arrival_times"}
    assert answer["unassigned"] and all(
        set(u) == {"task_id", "code", "detail"} for u in answer["unassigned"]
    )


UNASSIGNED_CASES = [
    # larger than every robot's capacity in one dimension
    (lambda b: b["shipments"][0].update(amount=[3, 1]), "s0", "shipment", "over_capacity"),
    (lambda b: b["tasks"][0].update(delivery=[0, 5]), "t0", "task", "over_capacity"),
    # no robot has the shipment's skill
    (lambda b: b["shipments"][1].update(skills=["cold"]), "s1", "shipment", "no_skilled_robot"),
    # the delivery's window closes before any robot can get there through the pickup
    (
        lambda b: b["shipments"][2]["delivery"].update(time_windows=[[0.0, 1.0]]),
        "s2",
        "shipment",
        "time_window",
    ),
    # out of every robot's range
    (
        lambda b: b["shipments"].append(
            {
                "id": "far",
                "pickup": {"location": [900.0, 0.0]},
                "delivery": {"location": [0.0, 900.0]},
            }
        ),
        "far",
        "shipment",
        "unreachable",
    ),
]


@pytest.mark.parametrize("mutate, identifier, kind, code", UNASSIGNED_CASES)
def test_unservable_shipments_and_tasks_get_their_code(
    deliveries_client, mutate, identifier, kind, code
):
    """Each code produced by a request made for it: over_capacity, no_skilled_robot,
    time_window, unreachable; a shipment is listed once (kind shipment) and neither of its
    stops is in any route; with allow_unassigned false the same entry is the 422's."""
    body = _mutated(_body(shipments=3, capacity=[2, 4]), mutate)
    for robot in body["robots"]:
        robot["max_distance"] = 100.0
    answer = deliveries_client.post("/allocate", json=body).json()
    assert_valid_delivery_answer(body, answer)
    entries = [u for u in answer["unassigned"] if u["task_id"] == identifier]
    assert [(u["kind"], u["code"]) for u in entries] == [(kind, code)], answer["unassigned"]
    served = {s["id"] for r in answer["routes"] for s in r["steps"]}
    assert identifier not in served
    body["options"] = {"allow_unassigned": False}
    problem = assert_problem(deliveries_client.post("/allocate", json=body), 422, "infeasible")
    assert {"task_id": identifier, "kind": kind, "code": code} in [
        {k: u[k] for k in ("task_id", "kind", "code")} for u in problem["unassigned"]
    ]


def test_no_room_left_is_capacity_exhausted(deliveries_client):
    """Three tasks each dropping one tote loaded at the start, one robot carrying two: two
    are served, the third fits alone but not with them: capacity_exhausted."""
    body = {
        "robots": [{"id": "r", "depot": [0.0, 0.0], "capacity": [2]}],
        "tasks": [
            {"id": f"t{k}", "location": [float(k + 1), 0.0], "delivery": [1], "priority": k}
            for k in range(3)
        ],
    }
    answer = deliveries_client.post("/allocate", json=body).json()
    assert_valid_delivery_answer(body, answer)
    assert [(u["task_id"], u["kind"], u["code"]) for u in answer["unassigned"]] == [
        ("t0", "task", "capacity_exhausted")
    ]
    assert answer["routes"][0]["start_load"] == [2]


def test_a_job_carries_shipments_through(make_client):
    """POST /jobs with shipments: the stored request keeps them and the result has the
    steps /allocate gives for the same body (fixed iterations)."""
    import time

    body = _body(shipments=4, capacity=[2, 4])
    body["options"] = {"time_limit_ms": NEVER_REACHED_MS, "max_iterations": 10, "seed": 1}
    with make_client(max_time_limit_ms=NEVER_REACHED_MS, job_poll_s=0.2) as client:
        created = client.post("/jobs", json=body)
        assert created.status_code == 202, created.text
        deadline = time.monotonic() + 300  # a hang guard only
        while (job := client.get(f"/jobs/{created.json()['id']}").json())["status"] not in (
            "succeeded",
            "failed",
        ):
            assert time.monotonic() < deadline, job
            time.sleep(0.05)
        assert job["status"] == "succeeded", job["error"]
        assert_valid_delivery_answer(body, job["result"])
        direct = client.post("/allocate", json=body).json()
        assert job["result"]["routes"] == direct["routes"]


@pytest.mark.parametrize(
    "routes, message",
    [
        ([[2], [3]], "picked up but never delivered"),  # pickup and delivery on two robots
        ([[3, 2], []], "delivered before it is picked up"),
        ([[2, 4, 3, 5], []], "leaves 0..capacity"),  # two shipments on board, room for one
    ],
)
def test_a_half_shipment_in_an_answer_is_refused_as_an_internal_error(routes, message):
    """An answer the solver got wrong (a shipment split over two robots, delivered first, or
    over the capacity) is never sent: InvalidSolutionError, which errors.py makes a 500."""
    import numpy as np

    from service.api.errors import from_core_error
    from service.api.mapping import to_response
    from service.api.schemas import AllocateRequest, ModelInfo
    from service.core import Solution
    from service.core.errors import InvalidSolutionError
    from service.solver import SolveResult

    body = _body(shipments=2, capacity=[1, 4])
    request = AllocateRequest.model_validate(body)
    result = SolveResult(
        solution=Solution.from_lists(routes),
        lengths=np.ones(2),
        objective=1.0,
        allocator="test",
        durations=np.ones(2),
        arrival_times=tuple(np.arange(len(r), dtype=float) for r in routes),
    )
    with pytest.raises(InvalidSolutionError, match=message) as raised:
        to_response(request, result, ModelInfo(name="m", version="1", sha256="0"), 0.0)
    error = from_core_error(raised.value)
    assert (error.status, error.code) == (500, "invalid_solution")


@st.composite
def delivery_requests(draw):
    """Up to 3 robots with 1-2 load dimensions (some unlimited), up to 6 tasks with amounts and
    up to 6 shipments on a few distinct points, amounts sometimes larger than any capacity."""
    dimensions = draw(st.integers(1, 2))
    amounts = st.lists(st.integers(0, 3), min_size=dimensions, max_size=dimensions)
    pool = draw(st.lists(st.tuples(st.integers(0, 9), st.integers(0, 9)), min_size=1, max_size=8))
    place = st.sampled_from(pool).map(lambda p: [float(p[0]), float(p[1])])
    robots = []
    for j in range(draw(st.integers(1, 3))):
        robot = {"id": f"r{j}", "depot": draw(place)}
        if draw(st.booleans()):
            robot["capacity"] = draw(amounts)
        robots.append(robot)
    tasks = []
    for i in range(draw(st.integers(0, 6))):
        task = {"id": f"t{i}", "location": draw(place)}
        for name in ("delivery", "pickup"):
            if draw(st.booleans()):
                task[name] = draw(amounts)
        tasks.append(task)
    shipments = [
        {
            "id": f"s{k}",
            "amount": draw(amounts),
            "pickup": {"location": draw(place)},
            "delivery": {"location": draw(place)},
        }
        for k in range(draw(st.integers(0, 6)))
    ]
    options = draw(st.sampled_from([{}, {"time_limit_ms": NEVER_REACHED_MS, "max_iterations": 5}]))
    return {"robots": robots, "tasks": tasks, "shipments": shipments, "options": options}


@settings(
    max_examples=30,
    deadline=None,
    derandomize=True,  # the same examples on every run: a failure reproduces
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(body=delivery_requests())
def test_any_valid_delivery_request_gets_an_answer_that_keeps_every_rule(deliveries_client, body):
    """Random shipments, capacities and task amounts, fast path and search: a 200 whose every
    shipment is whole and in order, loads within capacity, recomputed from the request."""
    response = deliveries_client.post("/allocate", json=body)
    assert response.status_code == 200, response.text
    answer = response.json()
    if has_deliveries(body):
        assert_valid_delivery_answer(body, answer)
    else:  # nothing to carry, no shipment: answered as before the new fields
        assert all("steps" not in route for route in answer["routes"])
