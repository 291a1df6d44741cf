"""Against a real ``gnpn serve`` (uvicorn) process on loopback."""

from __future__ import annotations

import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from .helpers import allocate_body, assert_problem, assert_valid_answer, running_server

#: Waits that only catch a hang (a log line, a state, a shutdown): a loaded machine is slower
#: and must still pass.
HANG_S = 120.0


def _until(condition) -> bool:
    """Polls ``condition`` until it holds (or a hang is caught)."""
    deadline = time.monotonic() + HANG_S
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.05)
    return condition()


def _refused(url: str) -> bool:
    """A new request is not served: refused, or (when it raced the listener's close) accepted
    and reset or closed unanswered. No answer within the probe's timeout (a loaded machine)
    proves nothing either way: False, so the caller probes again."""
    try:
        httpx.get(url + "/healthz", timeout=5)
    except (httpx.ConnectError, httpx.ReadError, httpx.WriteError, httpx.RemoteProtocolError):
        return True
    except httpx.TimeoutException:
        return False
    return False


def test_a_real_server_allocates_and_explains_errors(server):
    """Over real HTTP: a valid answer, a problem+json 422, request ids and JSON access lines."""
    body = allocate_body(num_tasks=25, num_robots=3, seed=8, multi_depot=True)
    response = httpx.post(
        server.url + "/allocate", json=body, headers={"X-Request-ID": "real-1"}, timeout=300
    )
    assert response.status_code == 200 and response.headers["x-request-id"] == "real-1"
    assert_valid_answer(body, response.json())
    bad = httpx.post(server.url + "/allocate", json={**body, "robots": []}, timeout=300)
    problem = assert_problem(bad, 422, "invalid_input")
    assert problem["errors"][0]["pointer"] == "/robots"

    def logged():  # the log line is written after the response
        return [e for e in server.log_lines() if e.get("request_id") == "real-1"]

    assert _until(logged)
    (line,) = logged()
    assert line["event"] == "request" and line["status"] == 200 and line["num_tasks"] == 25
    assert line["timings_ms"]["total_ms"] > 0


@pytest.mark.parametrize(
    "options",
    # the refine's limit is never reached (its iterations end it, queued or not): every answer
    # is the lone one on a loaded machine too
    [{"time_limit_ms": 0}, {"time_limit_ms": 300_000, "max_iterations": 25, "seed": 3}],
    ids=["fast path", "refine with fixed iterations"],
)
def test_concurrent_identical_requests_get_the_lone_answer(server, options):
    """Sixteen identical requests, eight at a time, all get exactly the answer sent alone."""
    body = allocate_body(num_tasks=80, num_robots=4, seed=11, multi_depot=True)
    body["options"].update(options)
    with httpx.Client(base_url=server.url, timeout=HANG_S) as client:
        alone = client.post("/allocate", json=body).json()

        def one(_):
            with httpx.Client(base_url=server.url, timeout=HANG_S) as own:
                return own.post("/allocate", json=body).json()

        with ThreadPoolExecutor(8) as pool:
            answers = list(pool.map(one, range(16)))
    assert_valid_answer(body, alone)
    for answer in answers:
        assert answer["routes"] == alone["routes"]
        assert answer["summary"] == alone["summary"]


def test_sigterm_finishes_in_flight_requests_then_exits_0(model_dir, tmp_path):
    """SIGTERM: the running request completes with 200, new connections are refused, the
    process exits with status 0."""
    with running_server(model_dir, tmp_path) as server:
        body = allocate_body(num_tasks=150, num_robots=4, seed=2, time_limit_ms=5000)
        result = {}

        def in_flight():
            result["response"] = httpx.post(server.url + "/allocate", json=body, timeout=HANG_S)
            result["finished"] = time.monotonic()

        def admitted():
            metrics = httpx.get(server.url + "/metrics", timeout=HANG_S).text
            return "gnpn_solves_admitted 1.0" in metrics

        thread = threading.Thread(target=in_flight)
        thread.start()
        assert _until(admitted)  # the request is being solved (it refines for 5 s)
        sent = time.monotonic()
        server.process.send_signal(signal.SIGTERM)
        assert _until(lambda: _refused(server.url))  # no new connections
        thread.join(HANG_S)
        assert server.process.wait(timeout=HANG_S) == 0
        response = result["response"]
        assert response.status_code == 200
        assert_valid_answer(body, response.json())
        assert result["finished"] > sent  # it was in flight when the signal came
        messages = [e.get("message") for e in server.log_lines()]
        assert "Application shutdown complete." in messages
