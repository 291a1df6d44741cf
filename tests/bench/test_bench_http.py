"""Tests of the HTTP driver against a small stand-in service that speaks the API contract."""

import json
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest

from service.bench.http_driver import http_benchmark, request_body, run_http
from service.bench.runner import BenchmarkFailure
from service.core import Problem, instance_set
from service.factory import build_solver


def serve(answer):
    """A loopback server whose POST /allocate returns ``answer(request_json)``."""

    class Handler(BaseHTTPRequestHandler):
        protocol_version = "HTTP/1.1"  # keep-alive, like a real client-server pair

        def do_POST(self):  # noqa: N802 (the http.server naming)
            body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            data = json.dumps(answer(body)).encode()
            self.send_response(200 if self.path == "/allocate" else 404)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def log_message(self, *args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_address[1]}"


def sweep_service(body, drop_a_task=False):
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


def test_request_body_follows_the_contract():
    """robots [{id, depot}], tasks [{id, location}], objective and options."""
    body = request_body(instance_set(3, 2, 1, seed=1)[0], time_limit_ms=250)
    assert [r["id"] for r in body["robots"]] == ["r0", "r1"]
    assert len(body["robots"][0]["depot"]) == 2 and len(body["tasks"]) == 3
    assert body["options"] == {"time_limit_ms": 250, "seed": 0}
    assert body["objective"] == {"makespan_weight": 0.9}


def test_driver_measures_latency_per_size_and_concurrency():
    """Each (mode, size, concurrency) gets its requests, percentiles and throughput."""
    server, url = serve(sweep_service)
    try:
        results = http_benchmark(
            url,
            sizes=((20, 3), (40, 4)),
            requests=6,
            refine_ms=50,
            refine_requests=3,
            concurrencies=(1, 3),
            warmup=1,
            progress=False,
        )
    finally:
        server.shutdown()
    keys = [(r.mode, r.num_tasks, r.concurrency) for r in results]
    assert keys == [
        ("fast path", 20, 1),
        ("fast path", 20, 3),
        ("fast path", 40, 1),
        ("fast path", 40, 3),
        ("refine", 20, 1),
        ("refine", 20, 3),
        ("refine", 40, 1),
        ("refine", 40, 3),
    ]
    assert [r.requests for r in results] == [6, 6, 6, 6, 3, 3, 3, 3]
    for r in results:
        assert 0 < r.p50_ms <= r.p99_ms
        assert r.requests_per_second > 0 and r.mean_makespan > 0
        assert r.server_total_ms_p50 is not None


def test_an_invalid_answer_fails_the_http_benchmark():
    """A service that loses a task is caught, not timed."""
    server, url = serve(lambda body: sweep_service(body, drop_a_task=True))
    try:
        with pytest.raises(BenchmarkFailure, match="exactly once"):
            http_benchmark(
                url,
                sizes=((10, 2),),
                requests=2,
                refine_ms=0,
                concurrencies=(1,),
                warmup=0,
                progress=False,
            )
    finally:
        server.shutdown()


def test_http_report_states_the_targets(tmp_path):
    """http.md shows each fast-path target with the measured p50 and a verdict."""
    server, url = serve(sweep_service)
    try:
        data = run_http(
            url,
            out_dir=tmp_path,
            model_path=tmp_path / "none",
            command="test",
            progress=False,
            sizes=((50, 5),),
            requests=4,
            refine_ms=0,
            concurrencies=(1,),
            warmup=1,
        )
    finally:
        server.shutdown()
    text = (tmp_path / "http.md").read_text()
    assert "| 50, 5 | ≤ 10 ms |" in text and "| 1000, 10 | ≤ 500 ms | not measured |" in text
    assert data["policy_forward"] == [] and "no checkpoint" in data["policy_forward_skipped"]
    assert json.loads((tmp_path / "http.json").read_text())["load"][0]["requests"] == 4
