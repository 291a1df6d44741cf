"""POST /allocate for a live fleet: task windows, robot shifts, committed tasks and
previous routes honoured (times recomputed by the independent validator); every bad input a
422 at its pointer; unservable tasks with codes time_window / shift_ended."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from service.api import create_app
from service.api.mapping import to_problem
from service.api.schemas import AllocateRequest
from service.api.settings import ApiSettings
from service.bench.validator import check
from service.core import Solution

from .helpers import TestClient, assert_problem


@pytest.fixture(scope="module")
def windows_client(model_dir):
    settings = ApiSettings(
        model_path=model_dir,
        isolate_routing=False,
        # room for limits that are never reached (max_iterations ends those searches)
        max_time_limit_ms=300_000,
        search_workers=0,
    )
    with TestClient(create_app(settings), raise_server_exceptions=False) as client:
        yield client


def _body(count: int = 14, seed: int = 0) -> dict:
    """Two robots; every third task has a window, one task two windows; robot a works from 2
    to 200 and has task t1 committed."""
    rng = np.random.default_rng(seed)
    tasks = [
        {"id": f"t{i}", "location": (rng.random(2) * 10).round(3).tolist(), "service_time": 0.5}
        for i in range(count)
    ]
    for i, task in enumerate(tasks):
        if i % 3 == 0:
            task["time_windows"] = [[5.0 + i, 14.0 + i]]
    tasks[4]["time_windows"] = [[1.0, 2.0], [30.0, 40.0]]
    robots = [
        {"id": "a", "depot": [5.0, 5.0], "time_window": [2.0, 200.0], "committed": ["t1"]},
        {"id": "b", "depot": [0.0, 0.0]},
    ]
    return {"robots": robots, "tasks": tasks}


def _validated(body: dict, answer: dict) -> None:
    """The answer's routes and times, rechecked from the raw request by the validator."""
    problem = to_problem(AllocateRequest.model_validate(copy.deepcopy(body)))
    index = {t["id"]: k for k, t in enumerate(body["tasks"])}
    routes = answer["routes"]
    solution = Solution.from_lists([[index[t] for t in r["task_ids"]] for r in routes])
    verdict = check(
        problem,
        solution,
        lengths=[r["length"] for r in routes],
        durations=[r["duration"] for r in routes],
        arrival_times=[r["arrival_times"] for r in routes],
        start_times=[r["start_time"] for r in routes],
        end_times=[r["end_time"] for r in routes],
        service_starts=[r["service_starts"] for r in routes],
    )
    assert verdict.passed, verdict.violations
    assert answer["summary"]["makespan"] == pytest.approx(max(r["end_time"] for r in routes))
    for route in routes:
        assert route["duration"] == pytest.approx(route["end_time"] - route["start_time"])


@pytest.mark.parametrize("options", [{}, {"time_limit_ms": 300_000, "max_iterations": 20}])
def test_windows_shifts_and_committed_are_kept(windows_client, options):
    """Fast path and search: every window and shift kept (validator), the committed task
    first on its robot, every task served."""
    body = _body()
    body["options"] = options
    response = windows_client.post("/allocate", json=body)
    assert response.status_code == 200, response.text
    answer = response.json()
    _validated(body, answer)
    assert answer["routes"][0]["task_ids"][0] == "t1"
    assert answer["routes"][0]["start_time"] >= 2.0
    served = sum(len(r["task_ids"]) for r in answer["routes"])
    assert served + len(answer["unassigned"]) == len(body["tasks"])
    assert answer["warnings"] == []


def test_a_request_without_the_new_fields_is_answered_as_before(windows_client):
    """No windows, shifts, committed tasks or previous routes: none of the new answer fields
    appear (the answer is the one from before they existed)."""
    body = _body()
    for task in body["tasks"]:
        task.pop("time_windows", None)
    for robot in body["robots"]:
        robot.pop("time_window", None)
        robot.pop("committed", None)
    answer = windows_client.post("/allocate", json=body).json()
    assert "warnings" not in answer and "reassigned" not in answer["summary"]
    for route in answer["routes"]:
        assert set(route) == {"robot_id", "task_ids", "length", "duration", "arrival_times"}


def test_a_live_request_with_no_waiting_has_neutral_times(windows_client):
    """Shifts that start at 0 and never end: start 0, end = duration, service starts =
    arrivals, no wait, nothing reassigned, no warning."""
    body = _body()
    for task in body["tasks"]:
        task.pop("time_windows", None)
    for robot in body["robots"]:
        robot["time_window"] = [0.0, 1e9]
        robot.pop("committed", None)
    answer = windows_client.post("/allocate", json=body).json()
    for route in answer["routes"]:
        assert route["start_time"] == 0.0 and route["waiting_time"] == 0.0
        assert route["end_time"] == pytest.approx(route["duration"])
        assert route["service_starts"] == route["arrival_times"]
    assert answer["summary"]["reassigned"] == 0 and answer["warnings"] == []
    assert answer["summary"]["makespan"] == pytest.approx(
        max(r["duration"] for r in answer["routes"])
    )


def test_previous_routes_warn_about_unknown_ids_and_count_moves(windows_client):
    """Unknown previous ids are skipped with warnings at their pointers; the plan being
    executed, kept with a high reassignment cost, moves nothing; the robots' plans swapped
    and no cost: tasks are counted as moved."""
    body = _body()
    first = windows_client.post("/allocate", json=body).json()
    plans = [r["task_ids"] for r in first["routes"]]
    body["previous_routes"] = [
        {"robot_id": "a", "task_ids": plans[0] + ["gone"]},
        {"robot_id": "b", "task_ids": plans[1]},
        {"robot_id": "retired", "task_ids": ["t2"]},
    ]
    body["options"] = {"reassignment_cost": 1000.0}
    answer = windows_client.post("/allocate", json=body).json()
    _validated(body, answer)
    codes = {(w["code"], w["pointer"]) for w in answer["warnings"]}
    assert codes == {
        ("unknown_task", f"/previous_routes/0/task_ids/{len(plans[0])}"),
        ("unknown_robot", "/previous_routes/2/robot_id"),
    }
    assert answer["summary"]["reassigned"] == 0
    swapped = copy.deepcopy(body)
    swapped["previous_routes"] = [
        {"robot_id": "a", "task_ids": plans[1]},
        {"robot_id": "b", "task_ids": plans[0][1:]},
    ]
    swapped["options"] = {"reassignment_cost": 0.0}
    moved = windows_client.post("/allocate", json=swapped).json()
    _validated(swapped, moved)
    assert moved["summary"]["reassigned"] > 0


def _bad(mutate) -> dict:
    body = _body()
    mutate(body)
    return body


BAD_INPUTS = [
    (lambda b: b["tasks"][0].update(time_windows=[[5.0, 4.0]]), "/tasks/0/time_windows/0"),
    (
        lambda b: b["tasks"][0].update(time_windows=[[5.0, 8.0], [1.0, 2.0]]),
        "/tasks/0/time_windows/1",
    ),
    (
        lambda b: b["tasks"][0].update(time_windows=[[5.0, 8.0], [7.0, 9.0]]),
        "/tasks/0/time_windows/1",
    ),
    (lambda b: b["tasks"][0].update(time_windows=[[-1.0, 8.0]]), "/tasks/0/time_windows/0/0"),
    (lambda b: b["tasks"][0].update(time_windows=[[0.0, 1.0]] * 33), "/tasks/0/time_windows"),
    (lambda b: b["robots"][0].update(time_window=[5.0, 4.0]), "/robots/0/time_window"),
    (lambda b: b["robots"][1].update(time_window=[-2.0, 4.0]), "/robots/1/time_window/0"),
    (lambda b: b["robots"][1].update(committed=["t1"]), "/robots/1/committed/0"),
    (lambda b: b["robots"][1].update(committed=["nope"]), "/robots/1/committed/0"),
    (
        lambda b: (b["tasks"][1].update(skills=["weld"]), b["robots"][1].update(skills=["weld"])),
        "/robots/0/committed/0",
    ),
    (lambda b: b["options"].update(reassignment_cost=-1.0), "/options/reassignment_cost"),
]


@pytest.mark.parametrize("mutate, pointer", BAD_INPUTS)
def test_bad_inputs_are_422s_at_their_pointer(windows_client, mutate, pointer):
    """Inverted, unsorted, overlapping, negative and too many windows, an inverted shift,
    a task committed twice, to an unknown id or to a robot without its skills, a negative
    reassignment cost: each a 422 naming the field."""
    body = _bad(lambda b: b.setdefault("options", {}))
    mutate(body)
    response = windows_client.post("/allocate", json=body)
    problem = assert_problem(response, 422, "invalid_input")
    assert pointer in [e["pointer"] for e in problem["errors"]], problem["errors"]


def test_non_finite_times_are_422s(windows_client):
    """A window bound of Infinity (JSON extension) is refused at its pointer."""
    import json

    body = _body()
    text = json.dumps(body).replace(
        '"time_windows": [[5.0, 14.0]]', '"time_windows": [[5.0, Infinity]]', 1
    )
    response = windows_client.post(
        "/allocate", content=text, headers={"content-type": "application/json"}
    )
    assert response.status_code in (400, 422)
    if response.status_code == 422:
        pointers = [e["pointer"] for e in response.json()["errors"]]
        assert "/tasks/0/time_windows/0/1" in pointers


def test_unservable_tasks_get_time_window_and_shift_ended(windows_client):
    """A window closing before any robot can arrive: time_window; a task reachable in its
    window but not back before every shift ends: shift_ended; with allow_unassigned false
    both are the 422 infeasible list."""
    body = _body()
    for robot in body["robots"]:
        robot["time_window"] = [0.0, 40.0]
        robot["committed"] = []
    body["tasks"].append({"id": "early", "location": [9.0, 9.0], "time_windows": [[0.0, 0.5]]})
    body["tasks"].append({"id": "late", "location": [9.5, 0.5], "time_windows": [[39.0, 39.5]]})
    answer = windows_client.post("/allocate", json=body).json()
    codes = {u["task_id"]: u["code"] for u in answer["unassigned"]}
    assert codes["early"] == "time_window"
    assert codes["late"] == "shift_ended"
    _validated(body, answer)
    body["options"] = {"allow_unassigned": False}
    problem = assert_problem(windows_client.post("/allocate", json=body), 422, "infeasible")
    listed = {u["task_id"]: u["code"] for u in problem["unassigned"]}
    assert listed["early"] == "time_window" and listed["late"] == "shift_ended"


def test_a_committed_chain_that_misses_its_window_is_a_422(windows_client):
    """The robot cannot reach its committed task inside the window: 422 at the pointer."""
    body = _body()
    body["tasks"][1]["time_windows"] = [[0.0, 0.1]]
    response = windows_client.post("/allocate", json=body)
    problem = assert_problem(response, 422, "invalid_input")
    assert problem["errors"][0]["pointer"] == "/robots/0/committed/0"


@pytest.mark.parametrize("name", ["warehouse_fleet", "warehouse_one_way"])
def test_committed_tasks_and_windows_on_matrices(windows_client, name):
    """The warehouse examples (travel matrices, one-way aisles) with two committed tasks,
    a shift and two-window tasks: the chain stays first, every window is kept."""
    import json

    from .helpers import REPO

    body = json.loads((REPO / "examples" / f"{name}.json").read_text())
    chain = [body["tasks"][0]["id"], body["tasks"][3]["id"]]
    body["robots"][0]["committed"] = chain
    body["robots"][0]["time_window"] = [1.0, 1e6]
    for i, task in enumerate(body["tasks"]):
        if i % 4 == 1:
            task["time_windows"] = [[0.0, 400.0], [600.0, 5000.0]]
    body.setdefault("options", {}).update(time_limit_ms=300_000, max_iterations=10)
    response = windows_client.post("/allocate", json=body)
    assert response.status_code == 200, response.text
    answer = response.json()
    assert answer["routes"][0]["task_ids"][:2] == chain
    _validated(body, answer)
