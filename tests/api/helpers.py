"""Helpers of the API tests (the fixtures are in conftest.py)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import pytest

from service.core.solution import tour_length

with warnings.catch_warnings():
    # Starlette suggests httpx2 for its TestClient; httpx is what this project pins.
    warnings.simplefilter("ignore")
    from fastapi.testclient import TestClient  # noqa: F401 (re-exported to the tests)

REPO = Path(__file__).resolve().parents[2]


def allocate_body(num_tasks=12, num_robots=3, seed=0, scale=1.0, multi_depot=False, **options):
    rng = np.random.default_rng(seed)
    depots = rng.random((num_robots, 2))
    if not multi_depot:
        depots[:] = depots[0]
    tasks = rng.random((num_tasks, 2))
    return {
        "robots": [{"id": f"r{j}", "depot": (p * scale).tolist()} for j, p in enumerate(depots)],
        "tasks": [{"id": f"t{i}", "location": (p * scale).tolist()} for i, p in enumerate(tasks)],
        "objective": {"makespan_weight": 0.9},
        "options": {"time_limit_ms": 0, "seed": 0, **options},
    }


def assert_valid_answer(request: dict, answer: dict) -> None:
    """Every robot has a route in request order, every task is visited exactly once, and the
    lengths and summary follow from the request's coordinates."""
    robots, tasks = request["robots"], request["tasks"]
    assert [r["robot_id"] for r in answer["routes"]] == [r["id"] for r in robots]
    visited = [t for route in answer["routes"] for t in route["task_ids"]]
    assert sorted(visited) == sorted(t["id"] for t in tasks)
    location = {t["id"]: t["location"] for t in tasks}
    lengths = []
    for robot, route in zip(robots, answer["routes"], strict=True):
        stops = np.array([location[t] for t in route["task_ids"]], dtype=float).reshape(-1, 2)
        expected = tour_length(np.array(robot["depot"], dtype=float), stops)
        assert route["length"] == pytest.approx(expected, rel=1e-9, abs=1e-300)
        lengths.append(expected)
    weight = request.get("objective", {}).get("makespan_weight", 0.9)
    summary, mean = answer["summary"], sum(lengths) / len(lengths)
    close = lambda value: pytest.approx(value, rel=1e-9, abs=1e-300)  # noqa: E731
    assert summary["makespan"] == close(max(lengths))
    assert summary["total_length"] == close(sum(lengths))
    assert summary["mean_length"] == close(mean)
    assert summary["objective"] == close(weight * max(lengths) + (1 - weight) * mean)
    times = answer["computing_times"]
    for key in ("inference_ms", "routing_ms", "search_ms", "total_ms", "queue_ms"):
        assert times[key] >= 0.0


def assert_problem(response: httpx.Response, status: int, code: str) -> dict:
    """A problem+json response of ``status`` with ``code``; returns its body."""
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    body = response.json()
    assert body["status"] == status and body["code"] == code
    assert body["title"] and body["detail"] and body["type"] == "about:blank"
    return body


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class ServerProcess:
    process: subprocess.Popen
    url: str
    log_path: Path

    def log_lines(self) -> list[dict]:
        lines = []
        for line in self.log_path.read_text().splitlines():
            with contextlib.suppress(ValueError):
                lines.append(json.loads(line))
        return lines


#: Starts of a server whose port another process took between ``free_port()`` and its bind
#: (an outgoing connection may be given that port meanwhile): each try takes a new port.
PORT_TRIES = 3


@contextlib.contextmanager
def running_server(model_dir: Path, log_dir: Path, **env_settings) -> Iterator[ServerProcess]:
    """``gnpn serve`` on a free loopback port, ready when yielded, stopped with SIGTERM.

    Production settings (isolated routing included) except for ``env_settings``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("GNPN_")}
    env["GNPN_DATA_DIR"] = str(log_dir / "data")  # the job store's file: never the user's own
    env.update({f"GNPN_{k.upper()}": str(v) for k, v in env_settings.items()})
    for _ in range(PORT_TRIES):
        server = _start_server(model_dir, log_dir, env)
        try:
            ready = _wait_ready(server)
        except BaseException:
            _stop_server(server.process)
            raise
        if ready:
            break
    else:
        raise AssertionError(f"no free port in {PORT_TRIES} tries: {server.log_path.read_text()}")
    try:
        yield server
    finally:
        _stop_server(server.process)


def _start_server(model_dir: Path, log_dir: Path, env: dict[str, str]) -> ServerProcess:
    port = free_port()
    log_path = log_dir / f"server-{port}.log"
    with log_path.open("w") as log:
        process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "service.cli",
                "serve",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--model",
                str(model_dir),
            ],
            cwd=REPO,
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    return ServerProcess(process, f"http://127.0.0.1:{port}", log_path)


def _wait_ready(server: ServerProcess) -> bool:
    """True once /readyz is 200; False when the server exited because its port was taken."""
    process, log_path = server.process, server.log_path
    # generous, only catches a hang: under load, loading the model alone took 167 s once
    deadline = time.monotonic() + 600
    while True:
        if process.poll() is not None:
            log = log_path.read_text()
            if "address already in use" in log.lower():
                return False
            raise AssertionError(f"server exited: {log[-2000:]}")
        with contextlib.suppress(httpx.HTTPError):
            if httpx.get(server.url + "/readyz", timeout=2).status_code == 200:
                return True
        assert time.monotonic() < deadline, f"not ready: {log_path.read_text()[-2000:]}"
        time.sleep(0.1)


def _stop_server(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=120)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


class DevelopmentModel:
    """A non-learned allocator dressed as a served model (name, version, sha256, card)."""

    name = "test-heuristic"
    version = "0"
    sha256 = "0" * 64
    card = {"name": "test-heuristic", "training": None}

    def __init__(self, before_propose=None) -> None:
        self.before_propose = before_propose

    def propose(self, problem, samples, seed):
        from service.heuristics.allocators import default_allocation

        if self.before_propose is not None:
            self.before_propose(problem)
        return [default_allocation(problem)]


def heuristic_loader(before_propose=None, tour_solver=None, refine=True):
    """A solver loader for create_app that needs no checkpoint."""
    from service.factory import build_solver

    def load(settings):
        model = DevelopmentModel(before_propose)
        return build_solver(model, tour_solver=tour_solver, refine=refine)

    return load


# -- real fleets: an independent check of an answer, recomputed from the request ------------

#: Limits hold up to this relative slack (sums in another order differ in the last bits).
LIMIT_SLACK = 1e-9


def _fits(value: float, limit: float | None) -> bool:
    return limit is None or value <= limit * (1 + LIMIT_SLACK) + LIMIT_SLACK


@dataclass
class _Fleet:
    """The request's geometry, read without the service's code: where each robot starts and
    ends (``None``: an open tour), where each task is, and the two metrics (the travel that
    durations divide by speed, and the length that max_distance limits: they differ only with
    both matrices)."""

    request: dict

    def __post_init__(self) -> None:
        matrices = self.request.get("matrices")
        self.matrices = matrices
        if matrices is None:
            self.travel_matrix = self.length_matrix = None
        else:
            self.travel_matrix = matrices.get("durations") or matrices.get("distances")
            self.length_matrix = matrices.get("distances") or matrices.get("durations")

    def start(self, robot: dict):
        if self.matrices is None:
            return robot.get("start", robot.get("depot"))
        return robot["start_index"] if "start_index" in robot else robot["depot_index"]

    def end(self, robot: dict):
        if robot.get("open_tour"):
            return None
        if self.matrices is None:
            return robot.get("end", robot.get("depot", self.start(robot)))
        return robot.get("end_index", robot.get("depot_index", self.start(robot)))

    def place(self, task: dict):
        return task["location"] if self.matrices is None else task["location_index"]

    def _cost(self, matrix, a, b) -> float:
        if matrix is None:
            return math.hypot(a[0] - b[0], a[1] - b[1])
        return 0.0 if a == b else float(matrix[a][b])  # the diagonal is taken as 0

    def path(self, robot: dict, places: list) -> list:
        end = self.end(robot)
        return [self.start(robot), *places, *([] if end is None else [end])]

    def travel(self, path: list) -> float:
        return sum(self._cost(self.travel_matrix, a, b) for a, b in zip(path[:-1], path[1:]))

    def length(self, path: list) -> float:
        return sum(self._cost(self.length_matrix, a, b) for a, b in zip(path[:-1], path[1:]))

    def leg(self, a, b) -> float:
        return self._cost(self.travel_matrix, a, b)

    def fits(self, robot: dict, tasks: list[dict]) -> bool:
        """Robot ``robot`` may serve ``tasks`` in this order: skills and both limits."""
        if not all(set(t.get("skills", [])) <= set(robot.get("skills", [])) for t in tasks):
            return False
        path = self.path(robot, [self.place(t) for t in tasks])
        duration = self.travel(path) / robot.get("speed", 1.0) + sum(
            t.get("service_time", 0.0) for t in tasks
        )
        return _fits(self.length(path), robot.get("max_distance")) and _fits(
            duration, robot.get("max_duration")
        )


def assert_valid_fleet_answer(request: dict, answer: dict, *, maximal: bool = False) -> None:
    """An answer to a request with real-fleet fields, checked against the request alone:

    * routes in request order; each task served at most once, the rest listed in unassigned;
    * each route's length (start -> tasks -> end, no way back for an open tour), duration
      (travel / speed + service times) and arrival times recomputed from coordinates or
      matrices; the robot has every skill of its tasks, and the route keeps both limits;
    * the summary follows from the routes (makespan = longest duration);
    * every unassigned code is justified: no_skilled_robot means no robot has the skills,
      unreachable that no skilled robot can serve the task alone, capacity_exhausted that one
      could; with ``maximal``, a capacity_exhausted task also fits nowhere in the routes as
      answered (no robot, no position).
    """
    fleet = _Fleet(request)
    robots, tasks = request["robots"], request["tasks"]
    by_id = {t["id"]: t for t in tasks}
    routes = answer["routes"]
    assert [r["robot_id"] for r in routes] == [r["id"] for r in robots]
    served = [t for route in routes for t in route["task_ids"]]
    left = [entry["task_id"] for entry in answer["unassigned"]]
    assert len(served) == len(set(served)), "a task is served twice"
    assert sorted(served + left) == sorted(by_id), "served + unassigned != the tasks"
    assert left == [t["id"] for t in tasks if t["id"] in set(left)], "unassigned in task order"
    close = lambda value: pytest.approx(value, rel=1e-9, abs=1e-9)  # noqa: E731
    lengths, durations = [], []
    for robot, route in zip(robots, routes, strict=True):
        stops = [by_id[t] for t in route["task_ids"]]
        path = fleet.path(robot, [fleet.place(t) for t in stops])
        speed = robot.get("speed", 1.0)
        travel = fleet.travel(path)
        duration = travel / speed + sum(t.get("service_time", 0.0) for t in stops)
        assert route["length"] == close(fleet.length(path)), route
        assert route["duration"] == close(duration), route
        clock, arrivals = 0.0, []
        for k, task in enumerate(stops):
            clock += fleet.leg(path[k], path[k + 1]) / speed
            arrivals.append(clock)
            clock += task.get("service_time", 0.0)
        assert route["arrival_times"] == [close(a) for a in arrivals], route
        assert fleet.fits(robot, stops), f"{robot['id']} breaks a rule: {route}"
        lengths.append(route["length"])
        durations.append(duration)
    summary = answer["summary"]
    weight = request.get("objective", {}).get("makespan_weight", 0.9)
    mean = sum(durations) / len(durations)
    assert summary["makespan"] == close(max(durations))
    assert summary["total_length"] == close(sum(lengths))
    assert summary["mean_length"] == close(sum(lengths) / len(lengths))
    assert summary["total_duration"] == close(sum(durations))
    assert summary["objective"] == close(weight * max(durations) + (1 - weight) * mean)
    for entry in answer["unassigned"]:
        task = by_id[entry["task_id"]]
        skilled = [r for r in robots if set(task.get("skills", [])) <= set(r.get("skills", []))]
        alone = [r for r in skilled if fleet.fits(r, [task])]
        expected = "no_skilled_robot"
        if skilled:
            expected = "capacity_exhausted" if alone else "unreachable"
        assert entry["code"] == expected, entry
        assert entry["detail"]
        if maximal and expected == "capacity_exhausted":
            for robot, route in zip(robots, routes):
                stops = [by_id[t] for t in route["task_ids"]]
                for k in range(len(stops) + 1):
                    assert not fleet.fits(robot, [*stops[:k], task, *stops[k:]]), (
                        f"{entry['task_id']} fits into {robot['id']}'s route at {k}"
                    )


# -- deliveries: shipments and loads, checked from the request alone --------------------------


def has_deliveries(request: dict) -> bool:
    """The request has shipments, capacities or task amounts (its answer then has steps)."""
    return bool(
        request.get("shipments")
        or any("capacity" in r for r in request["robots"])
        or any("delivery" in t or "pickup" in t for t in request["tasks"])
    )


def assert_valid_delivery_answer(request: dict, answer: dict) -> None:
    """An answer to a request with shipments or loads, recomputed from the request alone:

    * every task served once or listed as unassigned (kind task), every shipment served whole
      by one robot, its pickup before its delivery, or listed once (kind shipment);
    * the load recomputed from the request's integers (start: the deliveries of the route's
      tasks; then - delivery + pickup per task, + amount at a pickup, - amount at a delivery)
      equals ``start_load`` and each step's ``load``, and stays in 0..capacity;
    * ``task_ids`` and ``arrival_times`` are the steps' tasks; the robot has every skill of
      what it serves; without windows or shifts each route's length, duration and arrival
      times follow from the geometry along its steps (stops of shipments included).
    """
    fleet = _Fleet(request)
    tasks = {t["id"]: t for t in request["tasks"]}
    shipments = {s["id"]: s for s in request.get("shipments", [])}
    lists = [r["capacity"] for r in request["robots"] if "capacity" in r]
    lists += [t[k] for t in request["tasks"] for k in ("delivery", "pickup") if k in t]
    lists += [s["amount"] for s in shipments.values() if "amount" in s]
    dimensions = len(lists[0]) if lists else 0
    zero = [0] * dimensions
    timed = any("time_window" in r or r.get("committed") for r in request["robots"]) or any(
        "time_windows" in stop
        for stop in [
            *request["tasks"],
            *(s[k] for s in shipments.values() for k in ("pickup", "delivery")),
        ]
    )
    close = lambda value: pytest.approx(value, rel=1e-9, abs=1e-9)  # noqa: E731
    served_tasks: list[str] = []
    served_shipments: list[str] = []
    assert [r["robot_id"] for r in answer["routes"]] == [r["id"] for r in request["robots"]]
    for robot, route in zip(request["robots"], answer["routes"], strict=True):
        steps = route["steps"]
        assert route["task_ids"] == [s["id"] for s in steps if s["type"] == "task"]
        assert route["arrival_times"] == [s["arrival"] for s in steps if s["type"] == "task"]
        capacity = robot.get("capacity")
        load = list(zero)
        for step in steps:
            if step["type"] == "task":
                load = [a + b for a, b in zip(load, tasks[step["id"]].get("delivery", zero))]
        assert route["start_load"] == load
        picked: list[str] = []
        stops: list[dict] = []
        for step in steps:
            assert step["service_start"] >= step["arrival"] - 1e-9
            if step["type"] == "task":
                task = tasks[step["id"]]
                served_tasks.append(step["id"])
                stops.append({**task})
                load = [a - b for a, b in zip(load, task.get("delivery", zero))]
                load = [a + b for a, b in zip(load, task.get("pickup", zero))]
            else:
                shipment = shipments[step["id"]]
                stops.append({**shipment[step["type"]], "skills": shipment.get("skills", [])})
                amount = shipment.get("amount", zero)
                if step["type"] == "pickup":
                    picked.append(step["id"])
                    load = [a + b for a, b in zip(load, amount)]
                else:
                    assert step["id"] in picked, f"{step['id']} delivered before its pickup"
                    picked.remove(step["id"])
                    served_shipments.append(step["id"])
                    load = [a - b for a, b in zip(load, amount)]
            assert step["load"] == load, (route["robot_id"], step)
            assert all(v >= 0 for v in load)
            if capacity is not None:
                assert all(v <= c for v, c in zip(load, capacity)), (route["robot_id"], load)
        assert picked == [], f"picked up but not delivered on the same route: {picked}"
        for stop in stops:
            assert set(stop.get("skills", [])) <= set(robot.get("skills", [])), stop
        if timed:
            continue
        path = fleet.path(robot, [fleet.place(s) for s in stops])
        speed = robot.get("speed", 1.0)
        assert route["length"] == close(fleet.length(path)), route
        duration = fleet.travel(path) / speed + sum(s.get("service_time", 0.0) for s in stops)
        assert route["duration"] == close(duration), route
        clock = 0.0
        for k, (stop, step) in enumerate(zip(stops, steps, strict=True)):
            clock += fleet.leg(path[k], path[k + 1]) / speed
            assert step["arrival"] == close(clock) and step["service_start"] == close(clock)
            clock += stop.get("service_time", 0.0)
    left = [(u["task_id"], u["kind"]) for u in answer["unassigned"]]
    assert len(left) == len(set(left)), "listed twice in unassigned"
    assert sorted(served_tasks + [i for i, k in left if k == "task"]) == sorted(tasks)
    assert sorted(served_shipments + [i for i, k in left if k == "shipment"]) == sorted(shipments)
