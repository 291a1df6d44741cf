"""POST /allocate re-planning a delivery fleet: carried shipments, committed pickups and
deliveries, previous routes naming shipments; every bad combination a 422 with its code."""

from __future__ import annotations

import copy
from collections.abc import Callable

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.api import create_app
from service.api.settings import ApiSettings

from .helpers import TestClient, assert_problem


@pytest.fixture(scope="module")
def replan_client(model_dir):
    settings = ApiSettings(
        model_path=model_dir, isolate_routing=False, max_time_limit_ms=300_000, search_workers=0
    )
    with TestClient(create_app(settings), raise_server_exceptions=False) as client:
        yield client


def _body() -> dict:
    """Two tote robots (2 totes, 6 kg), a plain task delivering a tote loaded at the start,
    four one-tote shipments; robot a carries s0 and has committed its drop and the pickup of
    s1; robot b has committed t0."""
    shipments = [
        {
            "id": f"s{k}",
            "amount": [1, k + 1],
            "pickup": {"location": [float(k), 1.0], "service_time": 0.5},
            "delivery": {"location": [float(k), 6.0], "service_time": 0.5},
        }
        for k in range(4)
    ]
    return {
        "robots": [
            {
                "id": "a",
                "depot": [0.0, 0.0],
                "capacity": [2, 6],
                "carrying": ["s0"],
                "committed": [{"type": "delivery", "id": "s0"}, {"type": "pickup", "id": "s1"}],
            },
            {"id": "b", "depot": [0.0, 0.0], "capacity": [2, 6], "committed": ["t0"]},
        ],
        "tasks": [
            {"id": "t0", "location": [2.0, 2.0], "delivery": [1, 1]},
            {"id": "t1", "location": [4.0, 3.0]},
        ],
        "shipments": shipments,
    }


def _recomputed(request: dict, answer: dict) -> None:
    """Loads from the request's integers: the route's task deliveries and the carried amounts
    on board at the start, every step's load, 0..capacity; each shipment delivered once by
    the robot that picked it up (or carries it), or listed unassigned with its goods on board."""
    tasks = {t["id"]: t for t in request["tasks"]}
    shipments = {s["id"]: s for s in request["shipments"]}
    unassigned = {u["task_id"] for u in answer["unassigned"]}
    delivered: list[str] = []
    for robot, route in zip(request["robots"], answer["routes"], strict=True):
        load = [0, 0]
        for step in route["steps"]:
            if step["type"] == "task":
                load = [a + b for a, b in zip(load, tasks[step["id"]].get("delivery", [0, 0]))]
        on_board = list(robot.get("carrying", []))
        for shipment_id in on_board:
            load = [a + b for a, b in zip(load, shipments[shipment_id]["amount"])]
        assert route["start_load"] == load
        for step in route["steps"]:
            if step["type"] == "task":
                task = tasks[step["id"]]
                load = [a - b for a, b in zip(load, task.get("delivery", [0, 0]))]
                load = [a + b for a, b in zip(load, task.get("pickup", [0, 0]))]
            elif step["type"] == "pickup":
                on_board.append(step["id"])
                load = [a + b for a, b in zip(load, shipments[step["id"]]["amount"])]
            else:
                assert step["id"] in on_board, step
                on_board.remove(step["id"])
                delivered.append(step["id"])
                load = [a - b for a, b in zip(load, shipments[step["id"]]["amount"])]
            assert step["load"] == load
            assert all(0 <= v <= c for v, c in zip(load, robot["capacity"])), (robot["id"], load)
        assert set(on_board) <= unassigned, on_board
    assert sorted(delivered + sorted(unassigned & set(shipments))) == sorted(shipments)


@pytest.mark.parametrize("time_limit_ms", [0, 300_000])
def test_carried_and_committed_stops_come_first_and_the_rest_is_planned(
    replan_client, time_limit_ms
):
    """Robot a's answer starts with the committed drop of the carried s0 and the pickup of
    s1, s1's delivery comes later on a, start_load counts the carried tote, every load is
    recomputed from the request; fast path and search alike."""
    body = _body()
    body["options"] = {"time_limit_ms": time_limit_ms, "max_iterations": 20}
    answer = replan_client.post("/allocate", json=body).json()
    a, b = answer["routes"]
    assert [(s["type"], s["id"]) for s in a["steps"][:2]] == [("delivery", "s0"), ("pickup", "s1")]
    assert ("delivery", "s1") in [(s["type"], s["id"]) for s in a["steps"][2:]]
    assert [(s["type"], s["id"]) for s in b["steps"][:1]] == [("task", "t0")]
    assert a["start_load"][0] >= 1
    assert answer["unassigned"] == [] and answer["warnings"] == []
    _recomputed(body, answer)


def test_previous_routes_name_shipments_and_feed_the_reassignment_cost(replan_client):
    """previous_routes may name a shipment by id or by its steps: no warning, and with a high
    reassignment cost the shipments stay on their previous robot (summary.reassigned 0)."""
    body = _body()
    body["previous_routes"] = [
        {"robot_id": "a", "task_ids": ["s2"]},
        {"robot_id": "b", "task_ids": [{"type": "pickup", "id": "s3"}, "t1"]},
    ]
    body["options"] = {"reassignment_cost": 1000.0}
    answer = replan_client.post("/allocate", json=body).json()
    assert answer["warnings"] == []
    a, b = answer["routes"]
    assert {"s2"} <= {s["id"] for s in a["steps"]}
    assert {"s3", "t1"} <= {s["id"] for s in b["steps"]}
    assert answer["summary"]["reassigned"] == 0
    _recomputed(body, answer)
    # moved against the previous plan: counted once per shipment
    body["previous_routes"] = [{"robot_id": "b", "task_ids": ["s2"]}]
    body["options"] = {"reassignment_cost": 0.0}
    answer = replan_client.post("/allocate", json=body).json()
    on_a = "s2" in {s["id"] for s in answer["routes"][0]["steps"]}
    assert answer["summary"]["reassigned"] == (1 if on_a else 0)


def test_an_unknown_shipment_step_in_previous_routes_is_a_warning(replan_client):
    """A step naming a shipment no longer in the request (delivered): skipped with the
    warning code unknown_shipment at its pointer."""
    body = _body()
    body["previous_routes"] = [{"robot_id": "a", "task_ids": [{"type": "delivery", "id": "old"}]}]
    answer = replan_client.post("/allocate", json=body).json()
    assert [(w["code"], w["pointer"]) for w in answer["warnings"]] == [
        ("unknown_shipment", "/previous_routes/0/task_ids/0")
    ]


def test_a_carried_shipment_that_cannot_be_delivered_stays_on_board(replan_client):
    """A carried shipment whose delivery window has closed: unassigned (kind shipment, code
    time_window), its tote on board from start_load to the route's end."""
    body = _body()
    body["robots"][0]["committed"] = []
    body["shipments"][0]["delivery"]["time_windows"] = [[0.0, 1.0]]
    answer = replan_client.post("/allocate", json=body).json()
    assert [(u["task_id"], u["kind"], u["code"]) for u in answer["unassigned"]] == [
        ("s0", "shipment", "time_window")
    ]
    a = answer["routes"][0]
    assert all(step["load"][0] >= 1 for step in a["steps"])
    _recomputed(body, answer)


def _set(path: str, value: object) -> Callable[[dict], None]:
    def mutate(body: dict) -> None:
        robot, field = path.split(".")
        body["robots"][int(robot)][field] = value

    return mutate


BAD_COMBINATIONS = [
    (_set("1.carrying", ["nope"]), "/robots/1/carrying/0", "unknown_shipment"),
    (_set("1.carrying", ["t1"]), "/robots/1/carrying/0", "unknown_shipment"),
    (_set("1.carrying", ["s0"]), "/robots/1/carrying/0", "carried_twice"),
    (
        _set("1.committed", [{"type": "pickup", "id": "s9"}]),
        "/robots/1/committed/0",
        "unknown_shipment",
    ),
    (
        _set("1.committed", [{"type": "pickup", "id": "s0"}]),
        "/robots/1/committed/0",
        "carried_pickup_committed",
    ),
    (
        _set("1.committed", [{"type": "pickup", "id": "s1"}]),
        "/robots/1/committed/0",
        "committed_twice",
    ),
    (_set("1.committed", ["s2"]), "/robots/1/committed/0", "committed_shipment"),
    (
        _set("1.committed", [{"type": "delivery", "id": "s2"}]),
        "/robots/1/committed/0",
        "delivery_without_pickup",
    ),
    (
        _set("1.committed", [{"type": "delivery", "id": "s2"}, {"type": "pickup", "id": "s2"}]),
        "/robots/1/committed/0",
        "delivery_before_pickup",
    ),
    (
        _set("1.committed", [{"type": "delivery", "id": "s1"}]),
        "/robots/1/committed/0",
        "shipment_split",
    ),
    (  # s0 is carried by robot a, its delivery committed to robot b
        lambda b: (
            b["robots"][0].update(committed=[]),
            b["robots"][1].update(committed=[{"type": "delivery", "id": "s0"}]),
        ),
        "/robots/1/committed/0",
        "shipment_split",
    ),
    # two carried totes and a third picked up: 3 totes on a 2-tote robot
    (
        lambda b: b["robots"][0].update(
            carrying=["s0", "s2"], committed=[{"type": "pickup", "id": "s1"}]
        ),
        "/robots/0/committed",
        "committed_over_capacity",
    ),
]


@pytest.mark.parametrize("mutate, pointer, code", BAD_COMBINATIONS)
def test_bad_combinations_are_422s_with_a_pointer_and_a_code(replan_client, mutate, pointer, code):
    """An unknown or task id in carrying, a shipment carried twice, an unknown shipment step,
    a carried shipment's pickup committed, a step committed twice, a shipment id committed as
    a task, a delivery without its pickup, before it, or on another robot than its pickup or
    carrier, a chain over capacity: each a 422 with its code at its pointer."""
    body = copy.deepcopy(_body())
    mutate(body)
    problem = assert_problem(replan_client.post("/allocate", json=body), 422, "invalid_input")
    found = {e["pointer"]: e["code"] for e in problem["errors"]}
    assert found.get(pointer) == code, problem["errors"]


def test_a_carried_shipment_the_robot_lacks_the_skills_for_is_refused(replan_client):
    """A shipment needing a skill its carrier lacks: 422 at the carrying entry."""
    body = _body()
    body["shipments"][0]["skills"] = ["cold"]
    problem = assert_problem(replan_client.post("/allocate", json=body), 422, "invalid_input")
    assert [e["pointer"] for e in problem["errors"]] == ["/robots/0/carrying/0"]


def test_a_carried_shipment_on_a_matrix_is_dropped_from_the_robots_start(replan_client):
    """With matrices: the carried shipment's pickup is at the robot's start_index (no travel),
    so the route's length is the matrix walk start -> its steps -> depot."""
    rows = [[0.0, 1.0, 2.0, 3.0], [1.0, 0.0, 1.0, 2.0], [2.0, 1.0, 0.0, 1.0], [3.0, 2.0, 1.0, 0.0]]
    body = {
        "robots": [
            {"id": "r", "depot_index": 0, "start_index": 1, "capacity": [1], "carrying": ["s"]}
        ],
        "tasks": [{"id": "t", "location_index": 3}],
        "shipments": [
            {
                "id": "s",
                "amount": [1],
                "pickup": {"location_index": 3},
                "delivery": {"location_index": 2},
            }
        ],
        "matrices": {"distances": rows},
    }
    answer = replan_client.post("/allocate", json=body).json()
    route = answer["routes"][0]
    assert route["start_load"] == [1]
    assert sorted((s["type"], s["id"]) for s in route["steps"]) == [
        ("delivery", "s"),
        ("task", "t"),
    ]
    place = {("delivery", "s"): 2, ("task", "t"): 3}
    walk = [1] + [place[(s["type"], s["id"])] for s in route["steps"]] + [0]
    assert route["length"] == pytest.approx(sum(rows[a][b] for a, b in zip(walk, walk[1:])))
    assert answer["unassigned"] == []


@pytest.mark.parametrize(
    ("drop_committed", "code"), [(True, "over_capacity"), (False, "capacity_exhausted")]
)
def test_a_delivery_that_cannot_ride_beside_the_carried_goods_is_left_out(
    replan_client, drop_committed, code
):
    """One-tote robots that each carry a tote: a task delivering a tote (loaded at the start,
    beside the carried one) fits no robot. With the drops committed the carried tote rides
    in the chain, so the task is over_capacity, saying why; with the drops to plan, each
    robot could take the task alone but its carried tote's drop goes first:
    capacity_exhausted."""
    robots = []
    for k in range(2):
        robot = {"id": f"r{k}", "depot": [float(k), 0.0], "capacity": [1], "carrying": [f"s{k}"]}
        if drop_committed:
            robot["committed"] = [{"type": "delivery", "id": f"s{k}"}]
        robots.append(robot)
    body = {
        "robots": robots,
        "tasks": [{"id": "restock", "location": [2.0, 2.0], "delivery": [1]}],
        "shipments": [
            {
                "id": f"s{k}",
                "amount": [1],
                "pickup": {"location": [0.0, 1.0]},
                "delivery": {"location": [float(k), 3.0]},
            }
            for k in range(2)
        ],
    }
    answer = replan_client.post("/allocate", json=body).json()
    assert [(u["task_id"], u["code"]) for u in answer["unassigned"]] == [("restock", code)]
    if drop_committed:
        assert "carried goods" in answer["unassigned"][0]["detail"]
    assert [r["start_load"] for r in answer["routes"]] == [[1], [1]]
    _recomputed_one_dimension(body, answer)


def _recomputed_one_dimension(request: dict, answer: dict) -> None:
    """Each route's loads from its start_load, one dimension: never above the capacity."""
    for robot, route in zip(request["robots"], answer["routes"], strict=True):
        assert all(0 <= step["load"][0] <= robot["capacity"][0] for step in route["steps"])
        delivered = [s["id"] for s in route["steps"] if s["type"] == "delivery"]
        assert delivered == robot["carrying"]


@st.composite
def _live_requests(draw: st.DrawFn) -> dict:
    """A random live delivery fleet: capacities (or none), plain tasks delivering a tote or
    nothing, shipments of 1 or 2 totes (some with a window on their drop), random carried
    shipments and committed steps (valid or not)."""
    robots = draw(st.integers(1, 3))
    shipments = draw(st.integers(1, 5))
    tasks = draw(st.integers(0, 3))
    limited = draw(st.booleans())
    body: dict = {
        "robots": [
            {
                "id": f"r{j}",
                "depot": [float(j), 0.0],
                **({"capacity": [draw(st.integers(1, 3))]} if limited else {}),
            }
            for j in range(robots)
        ],
        "tasks": [
            {"id": f"t{i}", "location": [float(i), 2.0], "delivery": [draw(st.integers(0, 1))]}
            for i in range(tasks)
        ],
        "shipments": [
            {
                "id": f"s{k}",
                "amount": [draw(st.integers(1, 2))],
                "pickup": {"location": [float(k), 1.0]},
                "delivery": {
                    "location": [float(k), 4.0],
                    **({"time_windows": [[0.0, 3.0]]} if draw(st.booleans()) else {}),
                },
            }
            for k in range(shipments)
        ],
        "options": {"seed": 0},
    }
    for k in range(shipments):
        carrier = draw(st.integers(-1, robots - 1))
        if carrier >= 0:
            body["robots"][carrier].setdefault("carrying", []).append(f"s{k}")
    for robot in body["robots"]:
        steps = draw(
            st.lists(
                st.tuples(st.sampled_from(["pickup", "delivery"]), st.integers(0, shipments - 1)),
                max_size=3,
            )
        )
        robot["committed"] = [{"type": kind, "id": f"s{k}"} for kind, k in steps]
    return body


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(body=_live_requests())
def test_random_live_fleets_get_a_valid_answer_or_a_422(replan_client, body):
    """Random carried shipments and committed steps, valid or not: never a 500; a 422 names
    its pointer and code; a 200's loads, recomputed from the request, keep every capacity,
    every shipment delivered by the robot that has it or left unassigned with its goods on
    board."""
    response = replan_client.post("/allocate", json=body)
    assert response.status_code in (200, 422), response.text
    if response.status_code == 422:
        assert all(e["pointer"] and e["code"] for e in response.json()["errors"])
        return
    answer = response.json()
    shipments = {s["id"]: s for s in body["shipments"]}
    tasks = {t["id"]: t for t in body["tasks"]}
    unassigned = {u["task_id"] for u in answer["unassigned"]}
    for robot, route in zip(body["robots"], answer["routes"], strict=True):
        on_board = list(robot.get("carrying", []))
        load = sum(shipments[s]["amount"][0] for s in on_board) + sum(
            tasks[s["id"]]["delivery"][0] for s in route["steps"] if s["type"] == "task"
        )
        assert route["start_load"] == [load]
        steps = [(s["type"], s["id"]) for s in route["steps"]]
        committed = [(c["type"], c["id"]) for c in robot["committed"]]
        assert steps[: len(committed)] == committed
        for step in route["steps"]:
            if step["type"] == "task":
                load -= tasks[step["id"]]["delivery"][0]
            elif step["type"] == "pickup":
                on_board.append(step["id"])
                load += shipments[step["id"]]["amount"][0]
            else:
                on_board.remove(step["id"])
                load -= shipments[step["id"]]["amount"][0]
            assert step["load"] == [load]
            assert 0 <= load <= robot.get("capacity", [load])[0]
        assert set(on_board) <= unassigned
