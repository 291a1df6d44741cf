"""POST /allocate for real fleets: starts, ends and open tours, speeds, service times, limits,
skills and priorities honoured in the answer; tasks left out with a justified reason; the
new fields' invalid values refused with pointers; requests without them answered as before."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from service.api import create_app
from service.api.settings import ApiSettings

from .helpers import REPO, TestClient, assert_problem, assert_valid_fleet_answer

EXAMPLES = REPO / "examples"


@pytest.fixture(scope="module")
def fleet_client(model_dir):
    # room for limits that are never reached (max_iterations ends those searches)
    settings = ApiSettings(model_path=model_dir, isolate_routing=False, max_time_limit_ms=300_000)
    with TestClient(create_app(settings), raise_server_exceptions=False) as client:
        yield client


def _answer(client, body) -> dict:
    """The 200 answer, checked against the request (``assert_valid_fleet_answer``; on these
    small requests a capacity_exhausted task also fits nowhere in the answered routes)."""
    response = client.post("/allocate", json=body)
    assert response.status_code == 200, response.text
    answer = response.json()
    assert_valid_fleet_answer(body, answer, maximal=True)
    return answer


def _distance(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _path_length(points) -> float:
    return sum(_distance(a, b) for a, b in zip(points[:-1], points[1:]))


def _grid_tasks(count: int, seed: int = 0, scale: float = 10.0, **fields) -> list[dict]:
    rng = np.random.default_rng(seed)
    return [
        {"id": f"t{i}", "location": (rng.random(2) * scale).round(3).tolist(), **fields}
        for i in range(count)
    ]


# -- each field honoured ----------------------------------------------------------------------


def test_max_distance_bounds_every_route_length(fleet_client):
    """Each route's length, recomputed from the coordinates, stays within its robot's
    max_distance; what does not fit is left out instead."""
    body = {
        "robots": [
            {"id": "short", "depot": [5.0, 5.0], "max_distance": 12.0},
            {"id": "long", "depot": [5.0, 5.0], "max_distance": 25.0},
        ],
        "tasks": _grid_tasks(30, seed=1),
    }
    answer = _answer(fleet_client, body)
    location = {t["id"]: t["location"] for t in body["tasks"]}
    for robot, route in zip(body["robots"], answer["routes"]):
        points = [robot["depot"], *(location[t] for t in route["task_ids"]), robot["depot"]]
        length = _path_length(points) if route["task_ids"] else 0.0
        assert route["length"] == pytest.approx(length, rel=1e-9, abs=1e-12)
        assert length <= robot["max_distance"] * (1 + 1e-9)
    assert answer["unassigned"], "30 tasks on a 10 x 10 map do not fit in 37 length units"
    assert {entry["code"] for entry in answer["unassigned"]} == {"capacity_exhausted"}


def test_a_robot_without_the_skill_never_gets_the_task(fleet_client):
    """Tasks needing "lift" all go to the one robot that has it, the others anywhere."""
    tasks = _grid_tasks(16, seed=2)
    for task in tasks[::2]:
        task["skills"] = ["lift"]
    body = {
        "robots": [
            {"id": "plain-1", "depot": [0.0, 0.0]},
            {"id": "lifter", "depot": [10.0, 10.0], "skills": ["lift", "scan"]},
            {"id": "plain-2", "depot": [10.0, 0.0], "skills": ["scan"]},
        ],
        "tasks": tasks,
    }
    answer = _answer(fleet_client, body)
    lifting = {t["id"] for t in tasks[::2]}
    routes = {route["robot_id"]: set(route["task_ids"]) for route in answer["routes"]}
    assert routes["lifter"] >= lifting
    assert not (routes["plain-1"] | routes["plain-2"]) & lifting
    assert answer["unassigned"] == []


def test_speeds_divide_travel_in_durations_and_arrival_times(fleet_client):
    """The same request at speed 2 and speed 0.5: the same route, lengths unchanged, durations
    and arrival times halved and doubled."""
    base = {"robots": [{"id": "r", "depot": [0.0, 0.0]}], "tasks": _grid_tasks(6, seed=3)}
    fast, slow = copy.deepcopy(base), copy.deepcopy(base)
    fast["robots"][0]["speed"] = 2.0
    slow["robots"][0]["speed"] = 0.5
    plain, quick, sluggish = (_answer(fleet_client, b)["routes"][0] for b in (base, fast, slow))
    assert plain["task_ids"] == quick["task_ids"] == sluggish["task_ids"]
    assert plain["length"] == quick["length"] == sluggish["length"]
    assert quick["duration"] == pytest.approx(plain["length"] / 2)
    assert sluggish["duration"] == pytest.approx(plain["length"] * 2)
    assert quick["arrival_times"] == pytest.approx([t / 2 for t in plain["arrival_times"]])
    assert sluggish["arrival_times"] == pytest.approx([t * 2 for t in plain["arrival_times"]])


def test_service_times_show_in_arrival_times_and_the_duration(fleet_client):
    """Three tasks on a line from the depot: each is reached after the legs before it plus the
    service times of the tasks before it; the duration adds every service time."""
    body = {
        "robots": [{"id": "r", "depot": [0.0, 0.0], "speed": 2.0}],
        "tasks": [
            {"id": "a", "location": [2.0, 0.0], "service_time": 5.0},
            {"id": "b", "location": [4.0, 0.0], "service_time": 1.5},
            {"id": "c", "location": [6.0, 0.0]},
        ],
    }
    route = _answer(fleet_client, body)["routes"][0]
    assert route["task_ids"] in (["a", "b", "c"], ["c", "b", "a"])
    if route["task_ids"] == ["a", "b", "c"]:
        expected = [1.0, 1.0 + 5.0 + 1.0, 1.0 + 5.0 + 1.0 + 1.5 + 1.0]
    else:
        expected = [3.0, 3.0 + 1.0, 3.0 + 1.0 + 1.5 + 1.0]
    assert route["arrival_times"] == pytest.approx(expected)
    assert route["length"] == pytest.approx(12.0)
    assert route["duration"] == pytest.approx(12.0 / 2 + 6.5)


def test_an_open_tour_has_no_return_leg(fleet_client):
    """open_tour: the route ends at its last task; its length is depot -> tasks only."""
    body = {
        "robots": [{"id": "r", "depot": [0.0, 0.0], "open_tour": True}],
        "tasks": [{"id": "near", "location": [3.0, 0.0]}, {"id": "far", "location": [3.0, 4.0]}],
    }
    route = _answer(fleet_client, body)["routes"][0]
    assert route["task_ids"] == ["near", "far"]  # 3 + 4 = 7, against 5 + 4 = 9 the other way
    assert route["length"] == pytest.approx(7.0)
    assert route["duration"] == pytest.approx(7.0)
    assert route["arrival_times"] == pytest.approx([3.0, 7.0])


def test_a_route_runs_from_start_to_a_different_end(fleet_client):
    """start and end (a charger): length = start -> tasks -> end; an idle robot still drives
    its start -> end leg."""
    body = {
        "robots": [
            {"id": "worker", "start": [0.0, 0.0], "end": [10.0, 0.0]},
            {"id": "idle", "start": [0.0, 50.0], "end": [6.0, 58.0], "max_distance": 10.5},
        ],
        "tasks": [{"id": "a", "location": [3.0, 4.0]}, {"id": "b", "location": [7.0, 4.0]}],
    }
    answer = _answer(fleet_client, body)
    worker, idle = answer["routes"]
    assert worker["task_ids"] == ["a", "b"]
    assert worker["length"] == pytest.approx(5.0 + 4.0 + 5.0)
    assert idle["task_ids"] == [] and idle["length"] == pytest.approx(10.0)
    assert idle["arrival_times"] == []


def test_start_without_depot_returns_to_start_and_start_beside_depot_ends_at_the_depot(
    fleet_client,
):
    """A robot with only start comes back to it; one with start and depot starts at start and
    ends at its depot."""
    task = {"id": "t", "location": [0.0, 4.0]}
    only_start = {"robots": [{"id": "r", "start": [0.0, 0.0]}], "tasks": [task]}
    assert _answer(fleet_client, only_start)["routes"][0]["length"] == pytest.approx(8.0)
    beside = {"robots": [{"id": "r", "depot": [3.0, 0.0], "start": [0.0, 0.0]}], "tasks": [task]}
    route = _answer(fleet_client, beside)["routes"][0]
    assert route["length"] == pytest.approx(4.0 + 5.0)
    assert route["arrival_times"] == pytest.approx([4.0])


def test_max_duration_counts_service_time_at_the_robot_speed(fleet_client):
    """Two tasks that fit the distance but not the duration together: one is left out as
    capacity_exhausted, the higher-priority one kept."""
    body = {
        "robots": [{"id": "r", "depot": [0.0, 0.0], "speed": 0.5, "max_duration": 30.0}],
        "tasks": [
            {"id": "low", "location": [2.0, 0.0], "service_time": 10.0, "priority": 1},
            {"id": "high", "location": [0.0, 2.0], "service_time": 10.0, "priority": 7},
        ],
    }
    # alone: 4 / 0.5 + 10 = 18 each; together: (2 + 2.83 + 2) / 0.5 + 20 = 33.7 > 30
    answer = _answer(fleet_client, body)
    assert answer["routes"][0]["task_ids"] == ["high"]
    assert answer["routes"][0]["duration"] == pytest.approx(18.0)
    assert [(e["task_id"], e["code"]) for e in answer["unassigned"]] == [
        ("low", "capacity_exhausted")
    ]


def test_matrix_starts_ends_and_open_tours(fleet_client):
    """With a matrix: start_index, end_index and open_tour pick the rows and columns of each
    route's first and last legs; speed divides a durations matrix's entries."""
    size = 6
    ring = [[0.0 if i == j else float((j - i) % size) for j in range(size)] for i in range(size)]
    body = {
        "robots": [
            {"id": "a", "start_index": 0, "end_index": 3, "speed": 2.0},
            {"id": "b", "depot_index": 5, "open_tour": True},
        ],
        "tasks": [{"id": f"t{i}", "location_index": i} for i in (1, 2, 4)],
        "matrices": {"durations": ring},
        "options": {"time_limit_ms": 200, "max_iterations": 50},
    }
    answer = _answer(fleet_client, body)
    a, b = answer["routes"]
    if a["task_ids"]:
        assert a["duration"] == pytest.approx(a["length"] / 2)
    assert answer["summary"]["makespan"] == pytest.approx(max(a["duration"], b["duration"]))


def test_both_matrices_limit_distances_and_report_them_along_start_and_end(fleet_client):
    """Distances and durations: lengths and max_distance on distances from start to end,
    durations on the durations matrix; a task whose distance is too long is unreachable even
    though its duration is short."""
    distances = [[0, 1, 9, 2], [1, 0, 9, 2], [9, 9, 0, 9], [2, 2, 9, 0]]
    durations = [[0, 3, 1, 3], [3, 0, 1, 3], [1, 1, 0, 1], [3, 3, 1, 0]]
    body = {
        "robots": [{"id": "r", "depot_index": 0, "end_index": 3, "max_distance": 6.0}],
        "tasks": [{"id": "near", "location_index": 1}, {"id": "detour", "location_index": 2}],
        "matrices": {"distances": distances, "durations": durations},
    }
    answer = _answer(fleet_client, body)
    route = answer["routes"][0]
    assert route["task_ids"] == ["near"]
    assert route["length"] == pytest.approx(1 + 2)
    assert route["duration"] == pytest.approx(3 + 3)
    assert [(e["task_id"], e["code"]) for e in answer["unassigned"]] == [("detour", "unreachable")]


# -- why a task is left out ------------------------------------------------------------------


def _codes(answer) -> dict[str, str]:
    return {entry["task_id"]: entry["code"] for entry in answer["unassigned"]}


def test_each_unassigned_code_from_a_request_made_to_produce_it(fleet_client):
    """A skill nobody has: no_skilled_robot; a task beyond every range: unreachable; two tasks
    that fit alone but not together: capacity_exhausted for the lower priority. Each detail
    names the reason, robots by id."""
    body = {
        "robots": [{"id": "amr-7", "depot": [0.0, 0.0], "max_distance": 10.0, "skills": ["a"]}],
        "tasks": [
            {"id": "needs-b", "location": [1.0, 0.0], "skills": ["b"]},
            {"id": "too-far", "location": [20.0, 0.0]},
            {"id": "east", "location": [4.0, 0.0], "priority": 3},
            {"id": "north", "location": [0.0, 4.0], "priority": 9},
        ],
    }
    answer = _answer(fleet_client, body)
    assert answer["routes"][0]["task_ids"] == ["north"]
    assert _codes(answer) == {
        "needs-b": "no_skilled_robot",
        "too-far": "unreachable",
        "east": "capacity_exhausted",
    }
    details = {entry["task_id"]: entry["detail"] for entry in answer["unassigned"]}
    assert '"amr-7"' in details["too-far"] and "index" not in details["too-far"]
    assert "skill" in details["needs-b"]


def test_every_task_served_gives_an_empty_unassigned_list(fleet_client):
    """unassigned is always present: [] when every task is served."""
    body = {"robots": [{"id": "r", "depot": [0.0, 0.0]}], "tasks": _grid_tasks(4)}
    assert _answer(fleet_client, body)["unassigned"] == []


def test_allow_unassigned_false_makes_a_left_out_task_a_422(fleet_client):
    """options.allow_unassigned false: 422 infeasible listing every left-out task with its code
    and detail; the same request with every task servable is answered."""
    body = {
        "robots": [{"id": "r", "depot": [0.0, 0.0], "max_distance": 10.0}],
        "tasks": [
            {"id": "ok", "location": [1.0, 1.0]},
            {"id": "far", "location": [30.0, 0.0]},
            {"id": "odd", "location": [1.0, 0.0], "skills": ["weld"]},
        ],
        "options": {"allow_unassigned": False},
    }
    problem = assert_problem(fleet_client.post("/allocate", json=body), 422, "infeasible")
    assert [(e["task_id"], e["code"]) for e in problem["unassigned"]] == [
        ("far", "unreachable"),
        ("odd", "no_skilled_robot"),
    ]
    assert all(entry["detail"] for entry in problem["unassigned"])
    assert problem["detail"].startswith("2 of 3 tasks cannot be served")
    assert "far (unreachable)" in problem["detail"]
    servable = copy.deepcopy(body)
    servable["tasks"] = servable["tasks"][:1]
    assert _answer(fleet_client, servable)["routes"][0]["task_ids"] == ["ok"]


def test_the_warehouse_fleet_example_leaves_out_one_task_of_each_kind(fleet_client):
    """examples/warehouse_fleet.json: chargers as ends, mixed speeds, service times and skills;
    the hazmat drum has no skilled robot, the yard trailer is out of range, a low-priority
    pallet does not fit the forklift's range next to the urgent one."""
    body = json.loads((EXAMPLES / "warehouse_fleet.json").read_text())
    answer = _answer(fleet_client, body)
    assert _codes(answer) == {
        "hazmat-drum": "no_skilled_robot",
        "yard-trailer": "unreachable",
        "pallet-2": "capacity_exhausted",
    }
    forklift = next(r for r in answer["routes"] if r["robot_id"] == "forklift-1")
    assert sorted(forklift["task_ids"]) == ["pallet-1", "pallet-3"]


# -- invalid values -----------------------------------------------------------------------------

VALID = {
    "robots": [{"id": "r0", "depot": [0.0, 0.0]}, {"id": "r1", "depot": [1.0, 1.0]}],
    "tasks": [{"id": "t0", "location": [0.5, 0.5]}, {"id": "t1", "location": [0.2, 0.8]}],
}
MATRIX = {
    "robots": [{"id": "r0", "depot_index": 0}],
    "tasks": [{"id": "t0", "location_index": 1}],
    "matrices": {"distances": [[0, 1, 2], [1, 0, 1], [2, 1, 0]]},
}


def _with(base: dict, path: str, value) -> dict:
    body = copy.deepcopy(base)
    *parents, last = [int(p) if p.isdigit() else p for p in path.strip("/").split("/")]
    target = body
    for part in parents:
        target = target[part]
    target[last] = value
    return body


def _durations_only(body: dict) -> dict:
    body = copy.deepcopy(body)
    body["matrices"] = {"durations": body["matrices"]["distances"]}
    return body


INVALID = {
    "speed 0": (_with(VALID, "robots/1/speed", 0.0), "/robots/1/speed", "greater_than_equal"),
    "negative speed": (
        _with(VALID, "robots/0/speed", -2.0),
        "/robots/0/speed",
        "greater_than_equal",
    ),
    "string speed": (_with(VALID, "robots/0/speed", "fast"), "/robots/0/speed", "float_type"),
    "max_distance 0": (
        _with(VALID, "robots/0/max_distance", 0.0),
        "/robots/0/max_distance",
        "greater_than",
    ),
    "negative max_duration": (
        _with(VALID, "robots/1/max_duration", -1.0),
        "/robots/1/max_duration",
        "greater_than",
    ),
    "negative service time": (
        _with(VALID, "tasks/1/service_time", -0.5),
        "/tasks/1/service_time",
        "greater_than_equal",
    ),
    "priority 101": (_with(VALID, "tasks/0/priority", 101), "/tasks/0/priority", "less_than_equal"),
    "fractional priority": (_with(VALID, "tasks/0/priority", 1.5), "/tasks/0/priority", "int_type"),
    "empty skill": (
        _with(VALID, "tasks/1/skills", ["a", ""]),
        "/tasks/1/skills/1",
        "string_too_short",
    ),
    "skill of 65 characters": (
        _with(VALID, "robots/0/skills", ["x" * 65]),
        "/robots/0/skills/0",
        "string_too_long",
    ),
    "65 skills on a robot": (
        _with(VALID, "robots/0/skills", [f"s{k}" for k in range(65)]),
        "/robots/0/skills",
        "too_long",
    ),
    "unknown robot field": (
        _with(VALID, "robots/0/battery", 3),
        "/robots/0/battery",
        "extra_forbidden",
    ),
    "open tour string": (
        _with(VALID, "robots/0/open_tour", "yes"),
        "/robots/0/open_tour",
        "bool_type",
    ),
    "allow_unassigned 0": (
        {**VALID, "options": {"allow_unassigned": 0}},
        "/options/allow_unassigned",
        "bool_type",
    ),
    "end with an open tour": (
        _with(_with(VALID, "robots/1/open_tour", True), "robots/1/end", [2.0, 2.0]),
        "/robots/1/end",
        "end_with_open_tour",
    ),
    "end_index with an open tour": (
        _with(_with(MATRIX, "robots/0/open_tour", True), "robots/0/end_index", 2),
        "/robots/0/end_index",
        "end_with_open_tour",
    ),
    "start_index without matrices": (
        _with(VALID, "robots/0/start_index", 1),
        "/robots/0/start_index",
        "index_without_matrices",
    ),
    "neither depot nor start": (
        {**VALID, "robots": [{"id": "r0", "end": [1.0, 1.0]}]},
        "/robots/0/depot",
        "missing",
    ),
    "matrix start without start_index": (
        _with(MATRIX, "robots/0/start", [0.0, 0.0]),
        "/robots/0/start_index",
        "missing",
    ),
    "end_index outside the matrix": (
        _with(MATRIX, "robots/0/end_index", 3),
        "/robots/0/end_index",
        "out_of_range",
    ),
    "max_distance with only durations": (
        _durations_only(_with(MATRIX, "robots/0/max_distance", 5.0)),
        "/robots/0/max_distance",
        "no_distance_metric",
    ),
    "max_distance below the start-end leg": (
        _with(_with(VALID, "robots/1/end", [4.0, 5.0]), "robots/1/max_distance", 4.9),
        "/robots/1/max_distance",
        "below_start_end_leg",
    ),
    "max_duration below the slow start-end leg": (
        _with(
            _with(_with(MATRIX, "robots/0/end_index", 2), "robots/0/speed", 0.5),
            "robots/0/max_duration",
            3.9,
        ),
        "/robots/0/max_duration",
        "below_start_end_leg",
    ),
    "257 different task skills": (
        {
            "robots": VALID["robots"],
            "tasks": [
                {"id": f"t{i}", "location": [0.0, 0.0], "skills": [f"a{i}", f"b{i}"]}
                for i in range(129)
            ],
        },
        "/tasks/128/skills/0",
        "too_many_skills",
    ),
}


@pytest.mark.parametrize("case", INVALID.values(), ids=INVALID.keys())
def test_invalid_fleet_fields_are_422_with_a_pointer(fleet_client, case):
    """Each invalid new field is named by its JSON pointer and a code; the next request is
    served."""
    body, pointer, code = case
    problem = assert_problem(fleet_client.post("/allocate", json=body), 422, "invalid_input")
    assert {"pointer": pointer, "code": code} in [
        {"pointer": e["pointer"], "code": e["code"]} for e in problem["errors"]
    ], problem
    assert fleet_client.post("/allocate", json=VALID).status_code == 200


def test_every_robot_below_its_leg_is_listed_with_a_detail_that_says_what_to_do(fleet_client):
    """Two robots whose limits are below their own start -> end legs: both reported, each at
    the field that is too small, with the leg's value."""
    body = copy.deepcopy(VALID)
    body["robots"][0].update({"end": [3.0, 4.0], "max_duration": 2.0, "speed": 1.0})
    body["robots"][1].update({"end": [1.0, 3.0], "max_distance": 1.0})
    problem = assert_problem(fleet_client.post("/allocate", json=body), 422, "invalid_input")
    assert [(e["pointer"], e["code"]) for e in problem["errors"]] == [
        ("/robots/0/max_duration", "below_start_end_leg"),
        ("/robots/1/max_distance", "below_start_end_leg"),
    ]
    assert "5 from its start to its end" in problem["errors"][0]["detail"]
    assert "raise the limit" in problem["errors"][1]["detail"]


# -- requests without the new fields answer as before --------------------------------------

#: Every new field at its default value.
ROBOT_DEFAULTS = {"open_tour": False, "speed": 1.0, "skills": []}
TASK_DEFAULTS = {"service_time": 0.0, "skills": [], "priority": 0}


def _spelled_out(body: dict) -> dict:
    """The request with every new field written out at its default, start and end given as the
    depot (or its index)."""
    body = copy.deepcopy(body)
    for robot in body["robots"]:
        robot.update(ROBOT_DEFAULTS)
        if "depot" in robot:
            robot["start"] = robot["end"] = robot["depot"]
        if "depot_index" in robot:
            robot["start_index"] = robot["end_index"] = robot["depot_index"]
    for task in body["tasks"]:
        task.update(TASK_DEFAULTS)
    body.setdefault("options", {})["allow_unassigned"] = False
    return body


def _comparable(answer: dict) -> dict:
    return {key: answer[key] for key in ("routes", "unassigned", "summary", "model")}


@pytest.mark.parametrize(
    "name", ["single_depot", "multi_depot", "mixed_fleet", "warehouse_one_way"]
)
def test_examples_answer_the_same_with_the_new_fields_at_their_defaults(fleet_client, name):
    """Each pre-existing example, plain and with every new field spelled out at its default,
    gets the same routes and the same numbers (bit for bit), also after a bounded search; its
    routes are closed tours over every task, durations equal to lengths."""
    plain = json.loads((EXAMPLES / f"{name}.json").read_text())
    # a limit never reached: the 30 iterations end both searches, bit for bit on any machine
    plain["options"] = {"time_limit_ms": 300_000, "seed": 4, "max_iterations": 30}
    for options in ({}, plain["options"]):
        body = {**plain, "options": options}
        first = fleet_client.post("/allocate", json=body).json()
        second = fleet_client.post("/allocate", json=_spelled_out(body)).json()
        assert _comparable(first) == _comparable(second)
        assert first["unassigned"] == []
        for route in first["routes"]:
            assert route["duration"] == route["length"]
        assert first["summary"]["makespan"] == max(r["length"] for r in first["routes"])
        assert_valid_fleet_answer(body, first)


def test_two_matrices_answer_the_same_with_start_and_end_at_the_depot(fleet_client):
    """Both matrices, with and without start_index / end_index equal to depot_index: the same
    answer, lengths on distances and durations on durations."""
    rng = np.random.default_rng(4)
    points = rng.random((12, 2))
    distances = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    durations = distances * rng.uniform(1.0, 3.0, size=distances.shape)
    body = {
        "robots": [{"id": f"r{j}", "depot_index": j} for j in range(3)],
        "tasks": [{"id": f"t{i}", "location_index": i} for i in range(3, 12)],
        "matrices": {"distances": distances.tolist(), "durations": durations.tolist()},
    }
    first = fleet_client.post("/allocate", json=body).json()
    second = fleet_client.post("/allocate", json=_spelled_out(body)).json()
    assert _comparable(first) == _comparable(second)
    assert_valid_fleet_answer(body, first)
    assert any(
        r["length"] != pytest.approx(r["duration"]) for r in first["routes"] if r["task_ids"]
    )
