"""Tests of ``gnpn bench --http URL --load``: the bounded load test of a running service."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from service.api.schemas import AllocateRequest
from service.bench.http_driver import LoadReport, format_load, load_calls, rss_kib, run_load
from service.cli import main

REPO = Path(__file__).resolve().parents[2]
#: Bounds that only catch a hang: a loaded machine is slower and must still pass.
HANG_S = 600


def _bench(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "service.cli", "bench", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=HANG_S,
    )


def test_load_reports_latency_throughput_errors_and_memory(real_server):
    """N requests at concurrency C against gnpn serve: all succeed, p50 <= p99, and the server's
    RSS counts its isolated LKH worker processes."""
    completed = _bench(
        "--http", real_server.url, "--load", "--requests", "40", "--concurrency", "4",
        "--load-tasks", "30", "--load-robots", "3", "--warmup", "2",
        "--server-pid", str(real_server.process.pid), "--json",
    )  # fmt: skip
    assert completed.returncode == 0, completed.stdout + completed.stderr
    report = json.loads(completed.stdout)
    assert report["requests"] == 40 and report["ok"] == 40 and report["errors"] == 0
    assert report["errors_by_kind"] == {} and report["first_error"] is None
    assert 0 < report["latency_ms"]["p50"] <= report["latency_ms"]["p99"]
    assert report["latency_ms"]["p99"] <= report["latency_ms"]["max"]
    assert report["throughput_rps"] == pytest.approx(40 / report["duration_s"])
    assert (report["num_tasks"], report["num_robots"], report["distinct_problems"]) == (30, 3, 16)
    assert report["rss_before"]["process_kib"] > 10_000
    after, peak = report["rss_after"], report["rss_peak"]
    assert after["with_children_kib"] > after["process_kib"]  # the LKH workers are children
    assert peak["with_children_kib"] >= after["with_children_kib"]
    assert report["command"].startswith("gnpn bench --http")


def test_text_report_keeps_the_load_test_format(real_server):
    """Without --json: the command, then the requests / latency / server RSS lines as before."""
    completed = _bench(
        "--http", real_server.url, "--load", "--requests", "12", "--concurrency", "2",
        "--load-tasks", "20", "--load-robots", "2", "--warmup", "0",
        "--server-pid", str(real_server.process.pid),
    )  # fmt: skip
    assert completed.returncode == 0, completed.stdout + completed.stderr
    lines = completed.stdout.splitlines()
    assert lines[0].startswith("`gnpn bench --http ") and lines[0].endswith("`")
    assert lines[1].startswith("12 requests at concurrency 2 in ") and "12 ok, 0 errors" in lines[1]
    assert lines[2].startswith("latency ms: p50 ")
    assert lines[3].startswith("server RSS MiB: before ") and "(with children: " in lines[3]
    assert lines[4].startswith("workload: 16 distinct problems of 20 tasks and 2 robots")


def test_errors_are_counted_by_kind_and_fail_the_run(real_server):
    """Every non-200 counts as an error, by kind, and the exit status says so."""
    completed = _bench(
        "--http", real_server.url + "/nowhere", "--load", "--requests", "5",
        "--concurrency", "2", "--warmup", "0", "--json",
    )  # fmt: skip
    assert completed.returncode == 1
    report = json.loads(completed.stdout)
    assert report["requests"] == 5 and report["ok"] == 0
    assert report["errors"] == 5 and report["errors_by_kind"] == {"http_404": 5}
    assert report["latency_ms"] == {} and report["first_error"].startswith("HTTP 404")


def test_invalid_answers_are_errors_not_latencies(stand_in):
    """A 200 whose routes lose a task counts as invalid_answer; the load goes on."""
    service = stand_in(drop_a_task=True)
    report = run_load(service.url, load_calls(4, 12, 3, 0, 0), concurrency=2, requests=6)
    assert (report.requests, report.ok, report.errors) == (6, 0, 6)
    assert report.errors_by_kind == {"invalid_answer": 6}
    assert report.first_error is not None and "exactly once" in report.first_error


def test_a_duration_bounds_the_run(stand_in):
    """With --duration alone the run stops after that long (requests in flight still finish;
    the bound only catches a run that does not stop), every request answered."""
    service = stand_in()
    began = time.perf_counter()
    report = run_load(service.url, load_calls(3, 8, 2, 0, 0), concurrency=2, duration_s=2.0)
    assert 2.0 <= report.duration_s <= time.perf_counter() - began < HANG_S
    assert report.requests == report.ok > 0 and report.errors == 0
    assert report.rss_before is None and report.rss_peak is None  # no pid given


def test_the_load_refuses_to_run_unbounded():
    """--load without --requests or --duration (or without --http) is a usage error, exit 2."""
    for argv in (["--http", "http://127.0.0.1:9", "--load"], ["--load", "--duration", "1"]):
        with pytest.raises(SystemExit) as caught:
            main(["bench", *argv])
        assert caught.value.code == 2
    with pytest.raises(ValueError, match="stop by itself"):
        run_load("http://127.0.0.1:9", load_calls(1, 2, 1, 0, 0), concurrency=1)


def test_load_pool_is_seeded_cycles_fleets_and_follows_the_contract():
    """The pool is the same for the same seed; bodies parse as AllocateRequest with seed = k;
    problems cycle single depot, one depot per robot and mixed fleets."""
    first, again = load_calls(3, 10, 4, 7, 0), load_calls(3, 10, 4, 7, 0)
    assert [c.body for c in first] == [c.body for c in again]
    assert first[0].body != load_calls(3, 10, 4, 8, 0)[0].body
    for index, call in enumerate(first):
        request = AllocateRequest.model_validate_json(call.body)
        assert len(request.robots) == 4 and len(request.tasks) == 10
        assert json.loads(call.body)["options"] == {"time_limit_ms": 0, "seed": index}
    distinct_depots = [len(np.unique(c.problem.depots, axis=0)) for c in first]
    assert distinct_depots[0] == 1 and distinct_depots[1] == 4 and 1 < distinct_depots[2] < 4


def test_format_load_writes_the_historical_lines():
    """The text report's first three lines are exactly the load test's committed format."""
    report = LoadReport(
        url="u", concurrency=8, requests=10670, ok=10670, errors=0, errors_by_kind={},
        duration_s=120.06, throughput_rps=88.87,
        latency_ms={"p50": 85.0, "p90": 110.2, "p99": 200.2, "max": 320.6, "mean": 90.0},
        num_tasks=100, num_robots=5, distinct_problems=16, warmup=10,
        rss_before={"process_kib": 368_947, "with_children_kib": 458_854},
        rss_after={"process_kib": 371_814, "with_children_kib": 494_899},
        rss_peak={"process_kib": 371_917, "with_children_kib": 494_899},
    )  # fmt: skip
    assert format_load(report).splitlines()[:3] == [
        "10670 requests at concurrency 8 in 120.1 s: 88.9 req/s, 10670 ok, 0 errors",
        "latency ms: p50 85.0  p90 110.2  p99 200.2  max 320.6  mean 90.0",
        "server RSS MiB: before 360.3, after 363.1, peak 363.2 (with children: 448.1 -> 483.3)",
    ]


def test_rss_includes_children():
    """rss_kib counts a process and its descendants."""
    # it sleeps far longer than a loaded machine needs to measure it; it is killed after
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    try:
        memory = rss_kib(os.getpid())
        assert memory["with_children_kib"] > memory["process_kib"] > 0
    finally:
        child.kill()
        child.wait()
