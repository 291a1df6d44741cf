"""Helpers of the API tests (the fixtures are in conftest.py)."""

from __future__ import annotations

import contextlib
import json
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


@contextlib.contextmanager
def running_server(model_dir: Path, log_dir: Path, **env_settings) -> Iterator[ServerProcess]:
    """``gnpn serve`` on a free loopback port, ready when yielded, stopped with SIGTERM.

    Production settings (isolated routing included) except for ``env_settings``."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("GNPN_")}
    env.update({f"GNPN_{k.upper()}": str(v) for k, v in env_settings.items()})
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
    server = ServerProcess(process, f"http://127.0.0.1:{port}", log_path)
    try:
        deadline = time.monotonic() + 60
        while True:
            assert process.poll() is None, f"server exited: {log_path.read_text()[-2000:]}"
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(server.url + "/readyz", timeout=2).status_code == 200:
                    break
            assert time.monotonic() < deadline, f"not ready: {log_path.read_text()[-2000:]}"
            time.sleep(0.1)
        yield server
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(timeout=20)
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
