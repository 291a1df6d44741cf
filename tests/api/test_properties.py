"""Property: any valid request gets a valid answer (hypothesis, bounded examples), also with
every real-fleet field."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from service.api import create_app
from service.api.settings import ApiSettings

from .helpers import TestClient, assert_valid_answer, assert_valid_fleet_answer


@pytest.fixture(scope="module")
def module_client(model_dir):
    settings_ = ApiSettings(model_path=model_dir, isolate_routing=False, max_time_limit_ms=50)
    with TestClient(create_app(settings_)) as client:
        yield client


def coordinates(scale):
    return st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False).map(lambda v: v * scale)


@st.composite
def valid_requests(draw):
    scale = draw(st.sampled_from([1e-6, 1.0, 1e3, 1e9]))
    point = st.lists(coordinates(scale), min_size=2, max_size=2)
    # Few distinct points, so coincident tasks and depots are common.
    pool = draw(st.lists(point, min_size=1, max_size=12))
    pick = st.one_of(st.sampled_from(pool), point)
    num_robots = draw(st.integers(1, 6))
    num_tasks = draw(st.integers(0, 40))
    ids = draw(
        st.lists(
            st.text(min_size=1, max_size=20), min_size=num_tasks, max_size=num_tasks, unique=True
        )
    )
    return {
        "robots": [{"id": f"robot-{j}", "depot": draw(pick)} for j in range(num_robots)],
        "tasks": [{"id": ids[i], "location": draw(pick)} for i in range(num_tasks)],
        "objective": {"makespan_weight": draw(st.floats(0.0, 1.0))},
        "options": {
            "time_limit_ms": draw(st.sampled_from([0, 0, 20])),
            "seed": draw(st.integers(0, 2**32 - 1)),
            "samples": draw(st.integers(0, 3)),
            "max_iterations": draw(st.one_of(st.none(), st.integers(0, 20))),
        },
    }


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(body=valid_requests())
def test_any_valid_request_gets_a_valid_answer(module_client, body):
    """Every task exactly once, routes in request order, lengths and summary consistent."""
    response = module_client.post("/allocate", json=body)
    assert response.status_code == 200, response.text
    assert_valid_answer(body, response.json())


# -- real fleets -------------------------------------------------------------------------------

SKILLS = ["pick", "lift", "cold", "tow"]


def _leg(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


@st.composite
def fleet_requests(draw):
    """Valid requests with every real-fleet field: starts apart from depots, ends, open tours,
    speeds, limits above each robot's own start -> end leg, service times, skills (some that
    no robot has), priorities; on coordinates, or on a distances matrix (with or without
    durations) over the same points."""
    scale = draw(st.sampled_from([1.0, 1e3]))
    point = st.lists(coordinates(scale), min_size=2, max_size=2)
    pool = draw(st.lists(point, min_size=2, max_size=10))
    pick = st.one_of(st.sampled_from(pool), point)
    robots = []
    for j in range(draw(st.integers(1, 5))):
        robot: dict = {"id": f"robot-{j}"}
        depot = draw(pick)
        start = draw(st.one_of(st.none(), pick))
        if start is None or draw(st.booleans()):
            robot["depot"] = depot
        if start is not None:
            robot["start"] = start
        first = start if start is not None else depot
        end_kind = draw(st.sampled_from(["home", "home", "end", "open"]))
        if end_kind == "end":
            robot["end"] = draw(pick)
        elif end_kind == "open":
            robot["open_tour"] = True
        last = robot.get("end", robot.get("depot", first))
        leg = 0.0 if end_kind == "open" else _leg(first, last)
        robot["speed"] = draw(st.sampled_from([1.0, 0.5, 2.0, 3.7]))
        if draw(st.booleans()):
            robot["max_distance"] = leg + draw(st.floats(0.05, 4.0)) * scale
        if draw(st.booleans()):
            extra = draw(st.floats(0.05, 4.0)) * scale
            robot["max_duration"] = leg / robot["speed"] + extra
        robot["skills"] = draw(st.lists(st.sampled_from(SKILLS), max_size=4, unique=True))
        robots.append(robot)
    tasks = []
    for i in range(draw(st.integers(0, 30))):
        task: dict = {"id": f"task-{i}", "location": draw(pick)}
        if draw(st.booleans()):
            task["service_time"] = draw(st.floats(0.0, 0.5)) * scale
        some = st.lists(st.sampled_from([*SKILLS, "hazmat"]), min_size=1, max_size=2, unique=True)
        task["skills"] = draw(st.one_of(st.just([]), st.just([]), some))
        task["priority"] = draw(st.integers(0, 3))
        tasks.append(task)
    body = {
        "robots": robots,
        "tasks": tasks,
        "objective": {"makespan_weight": draw(st.floats(0.0, 1.0))},
        "options": {
            "time_limit_ms": draw(st.sampled_from([0, 0, 20])),
            "seed": draw(st.integers(0, 2**32 - 1)),
            "max_iterations": draw(st.one_of(st.none(), st.integers(0, 20))),
        },
    }
    metric = draw(st.sampled_from(["points", "points", "distances", "both"]))
    if metric != "points":
        body = _as_matrices(body, durations=metric == "both", slow=draw(st.floats(0.4, 2.5)))
    return body


def _as_matrices(body: dict, *, durations: bool, slow: float) -> dict:
    """The same request on a Euclidean distances matrix over its points (coordinates kept for
    the policy); with ``durations``, travel times ``slow`` times the distances on every other
    row (asymmetric; shorter or longer than the distances), and duration limits as much longer
    as the times are (so still above each robot's own start -> end leg)."""
    places: dict[tuple, int] = {}

    def index(p) -> int:
        return places.setdefault(tuple(p), len(places))

    for robot in body["robots"]:
        for field in ("depot", "start", "end"):
            if field in robot:
                robot[f"{field}_index"] = index(robot[field])
    for task in body["tasks"]:
        task["location_index"] = index(task["location"])
    points = list(places)
    distances = [[_leg(a, b) for b in points] for a in points]
    body["matrices"] = {"distances": distances}
    if durations:
        body["matrices"]["durations"] = [
            [d * (slow if k % 2 else 1.0) for d in row] for k, row in enumerate(distances)
        ]
        for robot in body["robots"]:
            if "max_duration" in robot:
                robot["max_duration"] *= max(slow, 1.0)
    return body


@settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(body=fleet_requests())
def test_any_valid_fleet_request_gets_an_answer_that_keeps_every_rule(module_client, body):
    """200; every route's length, duration, arrival times, limits and skills recomputed from
    the request; every unassigned code justified by the request alone, and no left-out task
    fits anywhere in the routes as answered."""
    response = module_client.post("/allocate", json=body)
    assert response.status_code == 200, response.text
    assert_valid_fleet_answer(body, response.json(), maximal=True)
