"""A Python client generated from the committed spec talks to a real server."""

from __future__ import annotations

import importlib
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .helpers import REPO

PACKAGE = "gnpn_generated_client"


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """openapi-python-client's package for openapi/openapi.json, importable for this module."""
    generator = Path(sys.executable).with_name("openapi-python-client")
    if not generator.exists():
        generator = shutil.which("openapi-python-client")
    assert generator, "openapi-python-client is a dev dependency"
    root = tmp_path_factory.mktemp("client")
    config = root / "config.yml"
    # No post hooks: formatting the generated code is not what this test is about.
    config.write_text(f"post_hooks: []\npackage_name_override: {PACKAGE}\n")
    subprocess.run(
        [
            str(generator),
            "generate",
            "--path",
            str(REPO / "openapi" / "openapi.json"),
            "--config",
            str(config),
            "--meta",
            "none",
            "--output-path",
            str(root / PACKAGE),
        ],
        check=True,
        capture_output=True,
        text=True,
        timeout=600,  # a hang guard: a loaded machine is slow
    )
    sys.path.insert(0, str(root))
    try:
        yield importlib.import_module(PACKAGE)
    finally:
        sys.path.remove(str(root))
        for name in [m for m in sys.modules if m.split(".")[0] == PACKAGE]:
            del sys.modules[name]


def test_allocate_through_the_generated_client(generated, server):
    """allocate() returns a typed AllocateResponse with the contract's fields."""
    allocate = importlib.import_module(f"{PACKAGE}.api.allocation.allocate")
    models = importlib.import_module(f"{PACKAGE}.models")
    client = generated.Client(base_url=server.url, raise_on_unexpected_status=True)
    request = models.AllocateRequest(
        robots=[models.Robot(id="r1", depot=[0.5, 0.5]), models.Robot(id="r2", depot=[0.5, 0.5])],
        tasks=[models.Task(id=f"t{i}", location=[i / 10, 1 - i / 10]) for i in range(1, 6)],
        options=models.AllocateOptions(time_limit_ms=0, seed=0),
    )
    response = allocate.sync_detailed(client=client, body=request)
    assert response.status_code == 200
    answer = response.parsed
    assert isinstance(answer, models.AllocateResponse)
    assert [r.robot_id for r in answer.routes] == ["r1", "r2"]
    assert sorted(t for r in answer.routes for t in r.task_ids) == [f"t{i}" for i in range(1, 6)]
    assert answer.summary.makespan == max(r.length for r in answer.routes)
    assert answer.model.name == "gnpn" and len(answer.model.sha256) == 64
    assert answer.computing_times.total_ms > 0


def test_a_422_through_the_generated_clients_error_path(generated, server):
    """An invalid request parses into the typed ProblemDetails with its field pointers."""
    allocate = importlib.import_module(f"{PACKAGE}.api.allocation.allocate")
    models = importlib.import_module(f"{PACKAGE}.models")
    client = generated.Client(base_url=server.url, raise_on_unexpected_status=True)
    request = models.AllocateRequest(
        robots=[models.Robot(id="r1", depot=[0.0, 0.0])],
        tasks=[models.Task(id="t1", location=[1.0, 2.0]), models.Task(id="t1", location=[2, 1])],
    )
    response = allocate.sync_detailed(client=client, body=request)
    assert response.status_code == 422
    problem = response.parsed
    assert isinstance(problem, models.ProblemDetails)
    assert problem.code == "invalid_input"
    assert [(e.pointer, e.code) for e in problem.errors] == [("/tasks/1/id", "duplicate_id")]


def test_readiness_and_models_through_the_generated_client(generated, server):
    """The operational endpoints are typed too."""
    readiness = importlib.import_module(f"{PACKAGE}.api.operations.readiness")
    list_models = importlib.import_module(f"{PACKAGE}.api.operations.list_models")
    client = generated.Client(base_url=server.url)
    ready = readiness.sync(client=client)
    served = list_models.sync(client=client)
    assert ready.status == "ready" and ready.model.sha256 == served.models[0].sha256
    assert served.models[0].card.additional_properties["format"] == "gnpn-checkpoint"


def test_a_matrix_request_through_the_generated_client(generated, server):
    """A one-way (asymmetric) matrix request built with the generated models: lengths are the
    matrix sums along each route in its direction of travel."""
    allocate = importlib.import_module(f"{PACKAGE}.api.allocation.allocate")
    models = importlib.import_module(f"{PACKAGE}.models")
    client = generated.Client(base_url=server.url, raise_on_unexpected_status=True)
    size = 8
    # a ring: cheap clockwise (1), dear the other way (5); location 0 is the depot
    distances = [
        [0.0 if i == j else 1.0 if j == (i + 1) % size else 5.0 for j in range(size)]
        for i in range(size)
    ]
    request = models.AllocateRequest(
        robots=[models.Robot(id="r1", depot_index=0), models.Robot(id="r2", depot_index=0)],
        tasks=[models.Task(id=f"t{i}", location_index=i) for i in range(1, size)],
        matrices=models.Matrices(distances=distances),
        options=models.AllocateOptions(time_limit_ms=0, seed=0),
    )
    response = allocate.sync_detailed(client=client, body=request)
    assert response.status_code == 200, response.content
    answer = response.parsed
    assert sorted(t for r in answer.routes for t in r.task_ids) == [f"t{i}" for i in range(1, size)]
    for route in answer.routes:
        path = [0, *(int(t[1:]) for t in route.task_ids), 0] if route.task_ids else []
        expected = sum(distances[a][b] for a, b in zip(path[:-1], path[1:]))
        assert route.length == expected
        assert route.duration == expected


def test_a_fleet_request_through_the_generated_client(generated, server):
    """A constrained request built with the generated models (start, charger end, open tour,
    speed, range, service times, skills, priority): the typed answer carries durations,
    arrival times and the unassigned tasks with their codes; with allow_unassigned false the
    same request is the typed 422 infeasible."""
    allocate = importlib.import_module(f"{PACKAGE}.api.allocation.allocate")
    models = importlib.import_module(f"{PACKAGE}.models")
    client = generated.Client(base_url=server.url, raise_on_unexpected_status=True)

    def request(allow_unassigned: bool):
        return models.AllocateRequest(
            robots=[
                models.Robot(
                    id="picker",
                    start=[0.0, 0.0],
                    end=[10.0, 0.0],
                    speed=2.0,
                    max_distance=14.5,
                    skills=["pick"],
                ),
                models.Robot(id="tugger", depot=[0.0, 0.0], open_tour=True, skills=["tow"]),
            ],
            tasks=[
                models.Task(id="shelf", location=[5.0, 1.0], service_time=3.0, skills=["pick"]),
                models.Task(id="cart", location=[0.0, 4.0], skills=["tow"], priority=5),
                models.Task(id="far", location=[5.0, 30.0], skills=["pick"]),
                models.Task(id="drum", location=[1.0, 1.0], skills=["hazmat"]),
            ],
            options=models.AllocateOptions(allow_unassigned=allow_unassigned),
        )

    response = allocate.sync_detailed(client=client, body=request(True))
    assert response.status_code == 200, response.content
    answer = response.parsed
    picker, tugger = answer.routes
    assert (picker.task_ids, tugger.task_ids) == (["shelf"], ["cart"])
    leg = (5.0**2 + 1.0) ** 0.5
    assert picker.length == pytest.approx(2 * leg)
    assert picker.duration == pytest.approx(2 * leg / 2.0 + 3.0)
    assert picker.arrival_times == pytest.approx([leg / 2.0])
    assert tugger.length == pytest.approx(4.0) and tugger.arrival_times == pytest.approx([4.0])
    assert [(u.task_id, str(u.code.value)) for u in answer.unassigned] == [
        ("far", "unreachable"),
        ("drum", "no_skilled_robot"),
    ]
    refused = allocate.sync_detailed(client=client, body=request(False))
    assert refused.status_code == 422
    problem = refused.parsed
    assert isinstance(problem, models.ProblemDetails) and problem.code == "infeasible"
    assert [u.task_id for u in problem.unassigned] == ["far", "drum"]


def test_submit_poll_and_cancel_a_job_through_the_generated_client(generated, server):
    """submit_job answers 202 with the job's id; get_job shows it running with progress;
    cancel_job stops it and the typed result is the best plan so far."""
    submit_job = importlib.import_module(f"{PACKAGE}.api.jobs.submit_job")
    get_job = importlib.import_module(f"{PACKAGE}.api.jobs.get_job")
    cancel_job = importlib.import_module(f"{PACKAGE}.api.jobs.cancel_job")
    models = importlib.import_module(f"{PACKAGE}.models")
    client = generated.Client(base_url=server.url, raise_on_unexpected_status=True)
    request = models.JobRequest(
        robots=[models.Robot(id=f"r{j}", depot=[0.5, 0.5]) for j in range(3)],
        tasks=[models.Task(id=f"t{i}", location=[(i * 37 % 100) / 100, i / 60]) for i in range(60)],
        options=models.JobOptions(time_limit_ms=600_000, seed=0),
    )
    submitted = submit_job.sync_detailed(client=client, body=request)
    assert submitted.status_code == 202
    created = submitted.parsed
    assert isinstance(created, models.JobCreated) and created.status == "queued"
    assert submitted.headers["location"] == f"/jobs/{created.id}"
    deadline = time.monotonic() + 300  # only catches a hang: a loaded machine is slow
    while True:
        job = get_job.sync(created.id, client=client)
        assert isinstance(job, models.Job)
        if job.status == "running" and isinstance(job.progress.best_objective, float):
            break
        assert time.monotonic() < deadline, f"not running: {job.status}"
        time.sleep(0.1)
    cancel_job.sync(created.id, client=client)
    while (job := get_job.sync(created.id, client=client)).status != "cancelled":
        assert time.monotonic() < deadline, f"not cancelled: {job.status}"
        time.sleep(0.1)
    assert isinstance(job.result, models.AllocateResponse)
    served = sorted(t for route in job.result.routes for t in route.task_ids)
    assert served == sorted(f"t{i}" for i in range(60))


def test_a_windowed_request_through_the_generated_client(generated, server):
    """Windows, a shift, a committed task and previous routes built with the generated models:
    the typed answer carries start and end times, service starts, waiting and warnings. On a
    line from 0: task a (at 1, window [5, 6]) committed, then b (at 2, windows [1, 2] or
    [7, 9]): the robot leaves at 4.5, serves a at 5.5 and b at 7, and is home at 9.5."""
    allocate = importlib.import_module(f"{PACKAGE}.api.allocation.allocate")
    models = importlib.import_module(f"{PACKAGE}.models")
    client = generated.Client(base_url=server.url, raise_on_unexpected_status=True)
    body = models.AllocateRequest(
        robots=[models.Robot(id="r", depot=[0.0, 0.0], time_window=[0.0, 20.0], committed=["a"])],
        tasks=[
            models.Task(id="a", location=[1.0, 0.0], time_windows=[[5.0, 6.0]], service_time=0.5),
            models.Task(
                id="b",
                location=[2.0, 0.0],
                time_windows=[[1.0, 2.0], [7.0, 9.0]],
                service_time=0.5,
            ),
        ],
        previous_routes=[models.PreviousRoute(robot_id="r", task_ids=["a", "b", "done"])],
    )
    response = allocate.sync_detailed(client=client, body=body)
    assert response.status_code == 200, response.content
    route = response.parsed.routes[0]
    assert route.task_ids == ["a", "b"]
    assert (route.start_time, route.end_time) == pytest.approx((4.5, 9.5))
    assert route.service_starts == pytest.approx([5.5, 7.0])
    assert route.waiting_time == pytest.approx(0.0)
    assert response.parsed.summary.makespan == pytest.approx(9.5)
    assert [(w.code.value, w.pointer) for w in response.parsed.warnings] == [
        ("unknown_task", "/previous_routes/0/task_ids/2")
    ]


def test_a_shipment_request_through_the_generated_client(generated, server):
    """Shipments and capacities built with the generated models: the typed answer's steps
    give each shipment's pickup before its delivery on one route, with the load after each
    stop, and task_ids still list the tasks only."""
    allocate = importlib.import_module(f"{PACKAGE}.api.allocation.allocate")
    models = importlib.import_module(f"{PACKAGE}.models")
    client = generated.Client(base_url=server.url, raise_on_unexpected_status=True)
    body = models.AllocateRequest(
        robots=[models.Robot(id="r", depot=[0.0, 0.0], capacity=[1])],
        tasks=[models.Task(id="t", location=[1.0, 1.0])],
        shipments=[
            models.Shipment(
                id=f"s{k}",
                amount=[1],
                pickup=models.ShipmentStop(location=[float(k), 2.0]),
                delivery=models.ShipmentStop(location=[float(k), 4.0], service_time=1.0),
            )
            for k in range(2)
        ],
    )
    response = allocate.sync_detailed(client=client, body=body)
    assert response.status_code == 200, response.content
    route = response.parsed.routes[0]
    assert route.task_ids == ["t"]
    steps = [(step.type_.value, step.id) for step in route.steps]
    assert sorted(steps) == [
        ("delivery", "s0"),
        ("delivery", "s1"),
        ("pickup", "s0"),
        ("pickup", "s1"),
        ("task", "t"),
    ]
    loads = {(step.type_.value, step.id): step.load for step in route.steps}
    for k in range(2):
        assert (loads[("pickup", f"s{k}")], loads[("delivery", f"s{k}")]) == ([1], [0])
    # one tote at a time: each pickup is followed by its own delivery before the next pickup
    shipments = [stop for stop in steps if stop[0] != "task"]
    assert shipments[1] == ("delivery", shipments[0][1])
    assert [step.arrival for step in route.steps] == sorted(step.arrival for step in route.steps)
    assert route.start_load == [0]
