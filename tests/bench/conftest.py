"""Fixtures of the HTTP driver tests: a stand-in service that speaks the API contract, and a
real ``gnpn serve`` process with a small random-weight checkpoint."""

from __future__ import annotations

import json
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from service.core import Problem
from service.factory import build_solver
from service.policy.checkpoint import random_checkpoint
from tests.api.helpers import ServerProcess, running_server

REPO = Path(__file__).resolve().parents[2]


def sweep_service(body: dict, drop_a_task: bool = False) -> dict:
    """The contract's answer, computed with the sweep allocator and LKH."""
    problem = Problem([r["depot"] for r in body["robots"]], [t["location"] for t in body["tasks"]])
    result = build_solver("baseline", refine=False).solve(problem)
    routes = [
        {
            "robot_id": robot["id"],
            "task_ids": [body["tasks"][t]["id"] for t in route],
            "length": float(length),
        }
        for robot, route, length in zip(
            body["robots"], result.solution.routes, result.lengths, strict=True
        )
    ]
    if drop_a_task:
        routes[0]["task_ids"] = routes[0]["task_ids"][1:]
    return {
        "routes": routes,
        "summary": {"makespan": result.makespan, "total_length": result.total_length},
        "computing_times": dict(result.timings_ms),
    }


@dataclass
class StandIn:
    url: str
    headers: list[dict[str, str]]  # the headers of every POST it received


@pytest.fixture
def stand_in() -> Iterator[Callable[..., StandIn]]:
    """``stand_in()``: a loopback server whose POST /allocate answers like the service, with
    the sweep allocator (``drop_a_task=True``: minus one task; 404 on any other path); shut
    down after the test."""
    servers: list[ThreadingHTTPServer] = []

    def start(drop_a_task: bool = False) -> StandIn:
        seen: list[dict[str, str]] = []

        def answer(body: dict) -> dict:
            return sweep_service(body, drop_a_task)

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"  # keep-alive, like a real client-server pair

            def do_POST(self) -> None:  # noqa: N802 (the http.server naming)
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                seen.append(dict(self.headers))
                found = self.path == "/allocate"
                data = json.dumps(answer(body) if found else {"detail": "no"}).encode()
                self.send_response(200 if found else 404)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args: object) -> None:
                pass

        server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        servers.append(server)
        return StandIn(f"http://127.0.0.1:{server.server_address[1]}", seen)

    yield start
    for server in servers:
        server.shutdown()


@pytest.fixture(scope="module")
def real_server(tmp_path_factory) -> Iterator[ServerProcess]:
    """``gnpn serve`` on a free loopback port (production settings: LKH in isolated worker
    processes, a random-weight checkpoint), ready when yielded, stopped with SIGTERM."""
    model = tmp_path_factory.mktemp("model")
    random_checkpoint(model, seed=3)
    with running_server(model, tmp_path_factory.mktemp("logs"), solve_concurrency=2) as server:
        yield server
